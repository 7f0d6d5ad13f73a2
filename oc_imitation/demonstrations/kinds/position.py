"""The position kinds: a hand's path, absolute (Eq. 1) or relative (Sec. 3), and an object's."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .base import AXES, HANDS, REL_TAG, TASK_OBJECT, Body, Recording, SignalKind, SignalName, side, split_axis


class FramePosition(SignalKind):
    """An end effector's absolute position on one axis [m], the path x of Eq. 1.

    Group ``hand``; named ``<ee>_<axis>`` (e.g. ``r_hand_x``).
    """

    group = "hand"
    title = "hand path (absolute)"
    pattern = "<ee>_<axis>"
    hand_path = True
    unit = "m"

    def parse(self, name: str) -> SignalName | None:
        """``<ee>_<axis>``."""
        split = split_axis(name)
        return None if split is None else SignalName(end_effector=split[0], axis=split[1])

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Read the tracked hand's coordinate."""
        return recording.frames[str(parts.end_effector)][:, AXES.index(str(parts.axis))]

    def task_row(self, parts: SignalName, robot: Body, frames: Mapping[str, str]) -> int | None:
        """Find the row for the axis of the frame that plays the end effector."""
        if parts.end_effector not in frames:
            return None
        return robot.frame_rows(frames[str(parts.end_effector)]).start + AXES.index(str(parts.axis))

    def label(self, name: str, parts: SignalName) -> str:
        """``R x``; a hand not named ``r_``/``l_`` by its name (``pen x``)."""
        arm = side(str(parts.end_effector))
        return f"{arm or parts.end_effector} {parts.axis}{self._tag(parts)}"

    def _tag(self, parts: SignalName) -> str:
        return ""


class HandToHand(SignalKind):
    """The second end effector's position minus the first's on one axis [m].

    Group ``relative``; named ``hands_rel_<axis>``. Implied by the two hands' own paths, it
    sets no controller row.
    """

    group = "relative"
    title = "hand path (relative)"
    pattern = "hands_rel_<axis>"
    hand_path = True
    unit = "m"

    def parse(self, name: str) -> SignalName | None:
        """``hands_rel_<axis>``."""
        split = split_axis(name)
        if split is None or split[0] != HANDS + REL_TAG[:-1]:
            return None
        return SignalName(axis=split[1], relative_to=HANDS)

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Second tracked hand minus first."""
        a, b = list(recording.frames)[:2]
        axis = AXES.index(str(parts.axis))
        return recording.frames[b][:, axis] - recording.frames[a][:, axis]

    def label(self, name: str, parts: SignalName) -> str:
        """``L-R xr``."""
        return f"L-R {parts.axis}r"


class RelativePosition(FramePosition):
    """An end effector's position relative to an object on one axis [m] (Sec. 3).

    Group ``relative``; named ``<ee>_rel_<axis>`` (relative to the task's object) or
    ``<ee>_rel_<object>_<axis>`` (relative to a named object). With the object at p, its
    desired hand position is p + o_d(t) + x_rel_d(t).
    """

    group = "relative"
    title = "hand path (relative)"
    pattern = "<ee>_rel_<axis> or <ee>_rel_<object>_<axis>"

    def parse(self, name: str) -> SignalName | None:
        """``<ee>_rel_<axis>`` or ``<ee>_rel_<object>_<axis>``."""
        split = split_axis(name)
        if split is None:
            return None
        ee, sep, target = (split[0] + "_").partition(REL_TAG)
        if not sep or not ee:
            return None
        return SignalName(end_effector=ee, axis=split[1], relative_to=target[:-1] or TASK_OBJECT)

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Read the tracked hand's coordinate minus its object's."""
        obj = recording.task_object if parts.relative_to == TASK_OBJECT else parts.relative_to
        axis = AXES.index(str(parts.axis))
        return (recording.frames[str(parts.end_effector)][:, axis]
                - recording.objects[str(obj)][:, axis])

    def target(self, parts: SignalName, path: np.ndarray, place: np.ndarray | None,
               motion: np.ndarray) -> np.ndarray:
        """Add the object's place p and motion o_d(t) to x_rel_d(t), on the signal's axis."""
        return path + np.asarray(place)[AXES.index(str(parts.axis))] + motion

    def _tag(self, parts: SignalName) -> str:
        """``r``, and the object's name if it is not the task's (``R xr cube``)."""
        return "r" if parts.relative_to == TASK_OBJECT else f"r {parts.relative_to}"


class ObjectPosition(SignalKind):
    """An object's position on one axis [m], group ``object``: ``<object>_<axis>``."""

    group = "object"
    title = "objects"
    pattern = "<object>_<axis>"
    unit = "m"

    def parse(self, name: str) -> SignalName | None:
        """``<object>_<axis>``."""
        split = split_axis(name)
        return None if split is None else SignalName(axis=split[1], object_name=split[0])

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Read the tracked object's coordinate."""
        return recording.objects[str(parts.object_name)][:, AXES.index(str(parts.axis))]

    def label(self, name: str, parts: SignalName) -> str:
        """``cube x``."""
        return f"{parts.object_name} {parts.axis}"
