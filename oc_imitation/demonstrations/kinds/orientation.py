"""The orientation kind: an end effector's rotation vector, one component a signal."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Protocol, cast

import numpy as np
import pinocchio as pin

from .base import AXES, Axes, B, Body, Recording, SignalKind, SignalName, side, split_axis

if TYPE_CHECKING:
    from ..dataset import Signal

#: Follows an end effector's name in its orientation signals (``<ee>_rot_<axis>``).
ROT_TAG = "_rot"


class OrientedBody(Body, Protocol):
    """A robot that stacks frames' rotation vectors after their positions (a ``Robot`` is one)."""

    orientations: tuple[str, ...]

    def orientation_rows(self, frame: str) -> slice:
        """Rows of x and J that the rotation vector of ``frame`` fills."""

    def with_orientations(self, frames: Sequence[str]) -> OrientedBody:
        """Return the same robot stacking the rotation rows of ``frames``."""

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Return the stacked task vector x at ``q``."""

    def rotation_vectors(self, q: np.ndarray) -> np.ndarray:
        """Return every end effector's rotation vector in the base frame, shape (E, 3)."""


class Orientation(SignalKind):
    """An end effector's orientation: one component of its rotation vector [rad].

    Group ``orientation``; named ``<ee>_rot_<axis>`` (e.g. ``panda_hand_tcp_rot_x``). The
    rotation vector r = log3(R) (Pinocchio's ``log3``) of the frame's rotation R in the
    robot's base frame, |r| <= pi. It sets one of the three orientation rows the robot
    stacks after the end effectors' positions (``Robot.orientation_rows``, which
    :meth:`equip` asks for); it is not a description of the hand's position, so Sec. 3's
    choice between absolute and relative descriptions leaves it alone.
    """

    group = "orientation"
    title = "tool orientation"
    unit = "rad"

    def parse(self, name: str) -> SignalName | None:
        """``<ee>_rot_<axis>``."""
        split = split_axis(name)
        if split is None or not split[0].endswith(ROT_TAG) or split[0] == ROT_TAG:
            return None
        return SignalName(end_effector=split[0][:-len(ROT_TAG)], component=split[1])

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Read the frame's rotation vector component."""
        return recording.rotations[str(parts.end_effector)][:, AXES.index(str(parts.component))]

    def task_row(self, parts: SignalName, robot: Body, frames: Mapping[str, str]) -> int | None:
        """Find the end effector's orientation row for the component.

        None: the robot stacks no orientation rows for its frame.
        """
        frame = frames.get(str(parts.end_effector))
        body = cast(OrientedBody, robot)
        if frame is None or frame not in getattr(body, "orientations", ()):
            return None
        return body.orientation_rows(frame).start + AXES.index(str(parts.component))

    @classmethod
    def oriented(cls, signals: Sequence[Signal]) -> set[str]:
        """Name the end effectors whose orientation ``signals`` of this kind describe."""
        return {str(s.end_effector) for s in signals if isinstance(s.kind, cls)}

    def equip(self, robot: B, frames: Mapping[str, str], signals: Sequence[Signal]) -> B:
        """Return ``robot`` stacking the rotation rows of the end effectors ``signals`` orient.

        In the order of ``frames``, in the base frame (``Robot.with_orientations``).
        """
        ends = self.oriented(signals)
        oriented = [frame for ee, frame in frames.items() if ee in ends]
        if not oriented:
            return robot
        return cast(B, cast(OrientedBody, robot).with_orientations(oriented))

    def axes(self, robot: Body, frames: Mapping[str, str], signals: Sequence[Signal],
             postures: np.ndarray, desired_x: np.ndarray) -> dict[str, Axes]:
        """Place the tool's axes, reproduced and desired, for each end effector it orients.

        ``reproduced_<frame>``: the frame at ``postures`` (forward kinematics);
        ``demonstrated_<frame>``: its desired position and rotation exp3(r_d) in
        ``desired_x``; end effectors in the order of their names.
        """
        body = cast(OrientedBody, robot)
        oriented = [frames[ee] for ee in sorted(self.oriented(signals))
                    if ee in frames and frames[ee] in getattr(body, "orientations", ())]
        if not oriented:
            return {}
        reproduced = [(body.forward(q), body.rotation_vectors(q)) for q in postures]
        out = {}
        for frame in oriented:
            e, rows = body.end_effectors.index(frame), body.frame_rows(frame)
            out[f"reproduced_{frame}"] = (np.array([x[rows] for x, _ in reproduced]),
                                          np.array([pin.exp3(r[e]) for _, r in reproduced]))
            out[f"demonstrated_{frame}"] = (
                desired_x[:, rows],
                np.array([pin.exp3(v) for v in desired_x[:, body.orientation_rows(frame)]]))
        return out

    def default_range(self, name: str, body: Body) -> float | None:
        """Give the span of a rotation vector's component, 2 pi [rad]."""
        return 2 * np.pi

    def label(self, name: str, parts: SignalName) -> str:
        """``R rot x``; a hand not named ``r_``/``l_`` by its name (``tool rot x``)."""
        return f"{side(str(parts.end_effector)) or parts.end_effector} rot {parts.component}"
