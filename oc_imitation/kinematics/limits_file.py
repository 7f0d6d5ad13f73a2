"""Joint kinds and the acceleration and jerk limits a dispatched trajectory keeps.

* A joint is *revolute* (rad; continuous joints count as revolute, :mod:`.robot` bounds them)
  or *prismatic* (m): :func:`joint_kinds`.
* Default limits (no ``--limits`` file, no ``--max-acceleration`` / ``--max-jerk``): the
  smallest per-joint limits that Franka documents for the Panda's arm (its joint 2:
  7.5 rad/s^2 and 3750 rad/s^3), which every arm of that class tolerates, for a revolute
  joint; for a prismatic joint :data:`PRISMATIC_ACCELERATION` and :data:`PRISMATIC_JERK`
  (a lifting column's order of magnitude).
* A MoveIt ``joint_limits.yaml`` (:func:`read_joint_limits`): per joint ``max_velocity``,
  ``max_acceleration`` and ``max_jerk``, each used only where its ``has_velocity_limits``,
  ``has_acceleration_limits``, ``has_jerk_limits`` flag is true; the other keys (MoveIt's
  ``default_velocity_scaling_factor``, ``has_position_limits``, ...) are ignored.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..exceptions import InputError
from ..fileio import read_small_text

#: Default acceleration limit of a revolute joint [rad/s^2] (Franka Panda, joint 2).
REVOLUTE_ACCELERATION = 7.5
#: Default jerk limit of a revolute joint [rad/s^3] (Franka Panda, joint 2).
REVOLUTE_JERK = 3750.0
#: Default acceleration limit of a prismatic joint [m/s^2].
PRISMATIC_ACCELERATION = 1.0
#: Default jerk limit of a prismatic joint [m/s^3].
PRISMATIC_JERK = 500.0
#: Largest size of a limits file read [bytes]: a MoveIt file for a whole robot is a few kB.
MAX_FILE_BYTES = 1 << 20


def joint_kinds(model: pin.Model, names: Sequence[str]) -> list[str]:
    """Tell ``"prismatic"`` or ``"revolute"`` for each named joint of a Pinocchio model.

    A continuous joint is revolute.
    """
    return ["prismatic" if model.joints[model.getJointId(n)].shortname().startswith("JointModelP")
            else "revolute" for n in names]


#: The unit of a joint's position, by kind.
UNITS = {"revolute": "rad", "prismatic": "m"}


def default_rates(kinds: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Give the default acceleration and jerk limits by joint kind (module docstring).

    Arrays of shape (n,) [rad/s^2 or m/s^2, rad/s^3 or m/s^3].
    """
    prismatic = np.array([k == "prismatic" for k in kinds], dtype=bool)
    return (np.where(prismatic, PRISMATIC_ACCELERATION, REVOLUTE_ACCELERATION),
            np.where(prismatic, PRISMATIC_JERK, REVOLUTE_JERK))


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits read from a limits file; a joint or a limit it does not give is absent.

    Attributes
    ----------
    velocity, acceleration, jerk : dict of str to float
        Joint name -> limit [rad/s, rad/s^2, rad/s^3; m for a prismatic joint].
    source : str
        The file, for messages.
    """

    velocity: Mapping[str, float] = field(default_factory=dict)
    acceleration: Mapping[str, float] = field(default_factory=dict)
    jerk: Mapping[str, float] = field(default_factory=dict)
    source: str = ""

    def joints(self) -> set[str]:
        """Every joint the file gives some limit for."""
        return set(self.velocity) | set(self.acceleration) | set(self.jerk)


_KEYS = (("velocity", "has_velocity_limits", "max_velocity"),
         ("acceleration", "has_acceleration_limits", "max_acceleration"),
         ("jerk", "has_jerk_limits", "max_jerk"))


def read_joint_limits(path: str | os.PathLike) -> JointLimits:
    """Read a MoveIt ``joint_limits.yaml`` (``joint_limits: {JOINT: {has_*_limits, max_*}}``).

    Raises
    ------
    InputError
        The file is missing, too large, not YAML, has no ``joint_limits`` mapping, or a flagged
        limit that is not a finite number > 0; the message names the file and the entry.
    """
    import yaml  # PyYAML, only when a limits file is given

    source = os.fspath(path)
    text = read_small_text(path, MAX_FILE_BYTES, "joint_limits.yaml")
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InputError(source, f"not YAML ({str(exc).splitlines()[0]})") from None
    table = doc.get("joint_limits") if isinstance(doc, dict) else None
    if not isinstance(table, dict) or not table:
        raise InputError(source, "no 'joint_limits' mapping of joint names to their limits "
                         "(MoveIt's joint_limits.yaml)")
    out: dict[str, dict[str, float]] = {kind: {} for kind, _, _ in _KEYS}
    for joint, entry in table.items():
        if not isinstance(entry, dict):
            raise InputError(source, f"joint_limits.{joint}: expected a mapping of limits")
        for kind, flag, key in _KEYS:
            if entry.get(flag) is not True:
                continue
            value = entry.get(key)
            if (isinstance(value, bool) or not isinstance(value, int | float)
                    or not math.isfinite(value) or value <= 0):
                raise InputError(source, f"joint_limits.{joint}.{key}: {flag} is true, so it "
                                 f"must be a number > 0, got {value!r}")
            out[kind][str(joint)] = float(value)
    return JointLimits(out["velocity"], out["acceleration"], out["jerk"], source)
