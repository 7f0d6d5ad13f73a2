"""The joints' position servos: MuJoCo actuators tracking the dispatched trajectory.

Each controlled joint i gets a ``position`` actuator (stiffness k_p) and a ``velocity``
actuator (damping k_v), fed the trajectory's position and velocity, so that its torque is

    tau_i = k_p,i (theta_d,i - theta_i) + k_v,i (theta_dot_d,i - theta_dot_i),

on top of the gravity compensation of :mod:`.robot`. The gains make each joint, alone, a
critically damped second-order system of natural frequency f: with M_ii the joint's own
inertia (the diagonal of MuJoCo's joint-space inertia matrix at the trajectory's first
posture), k_p = M_ii (2 pi f)^2 and k_v = 2 zeta (2 pi f) M_ii. The actuators are not force
limited: ``effort_ratio`` reports what the motion takes against the URDF's effort limits.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class ServoGains:
    """How stiff the joint servos are.

    Attributes
    ----------
    frequency_hz : float
        Natural frequency f of each joint's servo [Hz].
    damping_ratio : float
        zeta (1: critically damped).
    """

    frequency_hz: float = 20.0
    damping_ratio: float = 1.0


def servo_gains(inertia: np.ndarray, gains: ServoGains) -> tuple[np.ndarray, np.ndarray]:
    """Compute k_p [N m/rad] and k_v [N m s/rad], arrays of shape (n,) (module docstring).

    ``inertia`` (n,) is each joint's own inertia M_ii [kg m^2].
    """
    omega = 2 * np.pi * gains.frequency_hz
    inertia = np.asarray(inertia, dtype=float)
    return inertia * omega ** 2, 2 * gains.damping_ratio * omega * inertia


def add_servos(spec: Any, joints: Sequence[str], kp: np.ndarray, kv: np.ndarray) -> None:
    """Add the servos to ``spec``.

    In place (``spec`` is the simulation's own model under construction): a position
    actuator ``JOINT_pos`` and a velocity actuator ``JOINT_vel`` for each of ``joints``; the
    first len(joints) actuators are the position ones, in that order.
    """
    import mujoco

    for kind, gain in (("pos", kp), ("vel", kv)):
        for name, k in zip(joints, gain, strict=True):
            bias = [0.0, -float(k), 0.0] if kind == "pos" else [0.0, 0.0, -float(k)]
            spec.add_actuator(name=f"{name}_{kind}", target=name,
                              trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              gaintype=mujoco.mjtGain.mjGAIN_FIXED,
                              biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                              gainprm=[float(k)] + [0.0] * 9, biasprm=bias + [0.0] * 7)
