"""The frame-point kind: the position of any frame of the robot, an elbow's or a wrist's path."""

from __future__ import annotations

from .base import SignalName, side, split_axis
from .position import FramePosition

#: Follows the frame's name in its signals (``<frame>_pos_<axis>``).
POS_TAG = "_pos"


class FramePoint(FramePosition):
    """A frame's position on one axis [m], for a frame that is not a hand (an elbow, a wrist).

    Group ``frame``; named ``<frame>_pos_<axis>`` (e.g. ``panda_link4_pos_z``, the Panda's
    elbow). The frame is a model end effector like a hand (``--end-effector`` maps it to a
    frame of another robot) and its position sets its frame's rows of x (Eq. 1) as a hand's
    does; but it is no description of a hand, so Sec. 3's choice between absolute and
    relative descriptions leaves it alone: its row follows its retrieved path throughout.
    """

    group = "frame"
    title = "frame path"
    pattern = "<frame>_pos_<axis>"
    hand_path = False

    def parse(self, name: str) -> SignalName | None:
        """``<frame>_pos_<axis>``."""
        split = split_axis(name)
        if split is None or not split[0].endswith(POS_TAG) or split[0] == POS_TAG:
            return None
        return SignalName(end_effector=split[0][:-len(POS_TAG)], axis=split[1])

    def label(self, name: str, parts: SignalName) -> str:
        """``R pos x``; a frame not named ``r_``/``l_`` by its name (``panda_link4 pos z``)."""
        return f"{side(str(parts.end_effector)) or parts.end_effector} pos {parts.axis}"
