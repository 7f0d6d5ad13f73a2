"""A gentle dispatched stream: a slow approach, a speed scale, the limits of a real arm.

The hands approach no faster than the demonstrations moved.

* **Approach speed.** The stream's approach (one Ruckig move from the start posture onto the
  controller's path, :func:`~oc_imitation.smoothing.smooth_timed`) is lengthened until no end
  effector moves faster than ``approach_speed`` [m/s] during it, by forward kinematics of
  the dispatched samples; by default the peak hand speed of the model's own retrieved hand
  paths (:func:`demonstrated_peak_speed`), i.e. of the demonstrations' mean.
* **Speed scale.** 0 < S <= 1 plays the whole stream S times as fast (time scaling: every
  duration / S, joint speeds x S).
* **Limits.** Per joint: ``--max-acceleration`` / ``--max-jerk`` for every joint, else the
  limits file's (MoveIt ``joint_limits.yaml``, :mod:`~oc_imitation.kinematics.limits_file`),
  else the defaults of that module; velocity: the file's, never above the URDF's (the
  controller keeps the URDF's), else the URDF's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from ..exceptions import InputError
from ..kinematics import Robot
from ..kinematics.limits_file import JointLimits, default_rates, joint_kinds
from ..smoothing.ruckig_smooth import Rates, Smoothed, Timing, robot_velocity, smooth_timed

#: How many times the approach is lengthened towards the approach speed (each pass scales its
#: duration by the measured excess; the hand's speed scales about inversely with it).
APPROACH_PASSES = 6
#: Margin of each lengthening, so that the next pass lands below the speed.
APPROACH_MARGIN = 1.05


@dataclass(frozen=True)
class Gentle:
    """How gently ``reproduce`` dispatches (module docstring).

    Attributes
    ----------
    approach_speed : float or None
        Peak end-effector speed of the approach [m/s]; None: the model's own peak hand speed.
    speed_scale : float
        0 < S <= 1.
    limits : JointLimits or None
        A limits file's per-joint limits.
    a_max, j_max : float or None
        Acceleration [rad/s^2] and jerk [rad/s^3] limits of every joint, above the file's.
    """

    approach_speed: float | None = None
    speed_scale: float = 1.0
    limits: JointLimits | None = None
    a_max: float | None = None
    j_max: float | None = None

    def check(self) -> None:
        """Raise an :class:`InputError` naming the flag of a value out of its range."""
        if self.approach_speed is not None and not (math.isfinite(self.approach_speed)
                                                    and self.approach_speed > 0):
            raise InputError("--approach-speed", f"must be a positive number of m/s, got "
                             f"{self.approach_speed}")
        if not (math.isfinite(self.speed_scale) and 0 < self.speed_scale <= 1):
            raise InputError("--speed-scale", f"must be in (0, 1], got {self.speed_scale}")
        for flag, value in (("--max-acceleration", self.a_max), ("--max-jerk", self.j_max)):
            if value is not None and not (math.isfinite(value) and value > 0):
                raise InputError(flag, f"must be a positive number, got {value}")


def joint_rates(robot: Robot, gentle: Gentle, trajectory: np.ndarray, rate_hz: float) -> Rates:
    """Give the per-joint limits of the stream (module docstring), arrays of shape (n,).

    ``trajectory`` (N, n) [rad] at ``rate_hz`` [Hz] supplies the speed of a joint whose URDF
    gives no velocity limit (:func:`~oc_imitation.smoothing.ruckig_smooth.robot_velocity`).
    """
    names, limits = robot.joint_names, gentle.limits
    urdf_v = robot_velocity(robot, trajectory, rate_hz)
    a_default, j_default = default_rates(joint_kinds(robot.model, names))

    def per_joint(given: Mapping[str, float] | None, flag: float | None,
                  default: np.ndarray) -> np.ndarray:
        if flag is not None:
            return np.full(len(names), float(flag))
        given = given or {}
        return np.array([given.get(n, d) for n, d in zip(names, default)], dtype=float)

    v = per_joint(limits.velocity if limits else None, None, urdf_v)
    return Rates(np.minimum(v, urdf_v),
                 per_joint(limits.acceleration if limits else None, gentle.a_max, a_default),
                 per_joint(limits.jerk if limits else None, gentle.j_max, j_default))


def demonstrated_peak_speed(x_d: np.ndarray, dt: float) -> float:
    """Peak speed [m/s] of any end effector along desired hand paths.

    ``x_d`` (N, 3E) [m] sampled every ``dt`` [s], by finite differences; 0 for fewer than two
    samples.
    """
    if len(x_d) < 2:
        return 0.0
    steps = np.diff(x_d, axis=0).reshape(len(x_d) - 1, -1, 3)
    return float(np.nan_to_num(np.linalg.norm(steps, axis=2)).max() / dt)


def hand_speed(robot: Robot, position: np.ndarray, dispatch_hz: float) -> np.ndarray:
    """Speed [m/s] of the fastest end effector between consecutive dispatched samples.

    ``position`` (n_out, n), by forward kinematics; shape (n_out - 1,).
    """
    if len(position) < 2:
        return np.zeros(0)
    x = np.array([robot.forward(q) for q in position])
    steps = np.diff(x, axis=0).reshape(len(x) - 1, -1, 3)
    return np.linalg.norm(steps, axis=2).max(axis=1) * dispatch_hz


def approach_peak(robot: Robot, smoothed: Smoothed, dispatch_hz: float) -> float:
    """Peak end-effector speed [m/s] of a stream's approach (up to the sample it ends on)."""
    end = smoothed.sample_times[smoothed.approach]
    inside = smoothed.t <= end + 1e-12
    speeds = hand_speed(robot, smoothed.position[inside], dispatch_hz)
    return float(speeds.max()) if len(speeds) else 0.0


def gentle_stream(trajectory: np.ndarray, robot: Robot, rates: Rates, timing: Timing,
                  approach_speed: float) -> tuple[Smoothed, float]:
    """Smooth with a bounded approach, then slow the whole stream.

    :func:`~oc_imitation.smoothing.smooth_timed`, its approach lengthened until its peak
    end-effector speed is at most ``approach_speed`` [m/s] at full speed, then the whole
    stream slowed by ``timing.time_scale`` (module docstring).

    Returns
    -------
    Smoothed
    float
        The approach's peak end-effector speed [m/s], by forward kinematics of the stream.
    """
    scale = timing.time_scale
    timing = replace(timing, time_scale=1.0)  # the approach is bounded at full speed
    smoothed = smooth_timed(trajectory, robot, rates, timing)
    peak = approach_peak(robot, smoothed, timing.dispatch_hz)
    for _ in range(APPROACH_PASSES):
        if peak <= approach_speed:
            break
        timing = replace(timing, approach=smoothed.approach, approach_min_s=(
            smoothed.sample_times[smoothed.approach] * peak / approach_speed * APPROACH_MARGIN))
        smoothed = smooth_timed(trajectory, robot, rates, timing)
        peak = approach_peak(robot, smoothed, timing.dispatch_hz)
    if scale == 1.0:
        return smoothed, peak
    # then the whole stream slowed: its hand speeds scale by S exactly
    smoothed = smooth_timed(trajectory, robot, rates, replace(timing, time_scale=scale))
    return smoothed, approach_peak(robot, smoothed, timing.dispatch_hz)
