"""The joint-angle kind: a joint angle theta_i, a row of Eq. 6's joint term."""

from __future__ import annotations

import numpy as np

from .base import Body, Recording, SignalKind, SignalName


class JointAngle(SignalKind):
    """A joint angle theta_i [rad], group ``joint``: named as the robot's joint (any name)."""

    group = "joint"
    title = "joint angles"
    unit = "rad"

    def parse(self, name: str) -> SignalName | None:
        """Every name: the joint's own."""
        return SignalName()

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Read joint ``name``'s encoder."""
        return recording.joints[name]

    def joint_name(self, name: str) -> str | None:
        """Name the joint ``name`` itself."""
        return name

    def default_range(self, name: str, body: Body) -> float | None:
        """Give the span of the joint's limits [rad]."""
        j = body.joint_index(name)
        return float(body.upper[j] - body.lower[j])
