"""Jerk-limited trajectories at the dispatch rate from the reproduced samples, with Ruckig.

The controller of Sec. 2.4 gives joint angles at the paper's 15 Hz; a robot's joint
interface wants a smooth, limit-respecting stream at a much higher rate (500 Hz here). The
stream starts with an approach, one Ruckig move from rest at the first sample to a sample a
few steps on (the controller of Sec. 2.4, started off its path, jumps onto it at its velocity
limits: no jerk-limited stream from rest follows that on the samples' clock), then joins the
following samples by Ruckig **state-to-state** segments, one per sample interval, each
ending exactly at the next sample with the velocity and acceleration of a cubic spline
through the samples, clipped into the limits. Each segment ends no earlier than its sample's
time on the samples' clock (``minimum_duration``); where the limits make that impossible,
Ruckig takes longer, the stream lags the samples (reported as ``max_deviation``) and the
next segments catch up as fast as the limits allow. Ruckig's intermediate
waypoints, which need its cloud service, are never used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory
from scipy.interpolate import CubicSpline

from ..exceptions import SolverError
from ..kinematics import Robot
from ..kinematics.limits_file import default_rates, joint_kinds


class Smoothed(NamedTuple):
    """Result of :func:`smooth`.

    Attributes
    ----------
    t : array, shape (n_out,)
        Output times at the dispatch rate [s], from 0.
    position, velocity, acceleration : array, shape (n_out, n)
        Joint state at ``t`` [rad, rad/s, rad/s^2].
    max_deviation : float
        Largest ``|smoothed - reproduced|`` [rad] over the samples followed after the approach,
        each at its time on the samples' clock from the end of the approach,
        ``sample_times[approach] + (k - approach) / rate_hz`` (0 when the limits let every
        segment keep the sample period).
    sample_times : array, shape (N,)
        When the smoothed trajectory actually passes each sample [s]; NaN for the samples
        the approach skips (1 to ``approach - 1``).
    approach : int
        The sample the approach move ends on (1 when the stream follows every sample).
    v_max, a_max, j_max : array, shape (n,)
        The limits the trajectory keeps [rad/s, rad/s^2, rad/s^3].
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    max_deviation: float
    sample_times: np.ndarray
    approach: int
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray


#: How many times segments that overshoot a joint limit are redone at rest (each pass rests the
#: joints at fault at the ends of the segments at fault; one pass is the rule).
REST_PASSES = 6
#: Position excursion past a joint limit tolerated in the dispatched trajectory [rad].
LIMIT_SLACK = 1e-9
#: Deviation from the samples [rad], on their clock after the approach, below which the stream
#: is said to keep that clock (:func:`smooth`'s ``approach``).
KEEP_CLOCK = 1e-3


def _limit(value: np.ndarray | float | None, default: np.ndarray | float, n: int,
           what: str) -> np.ndarray:
    out = np.broadcast_to(np.asarray(default if value is None else value, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(out)) or np.any(out <= 0):
        raise ValueError(f"{what} must be finite and > 0 for every joint, got {out}")
    return out


def robot_velocity(robot: Robot, trajectory: np.ndarray, rate_hz: float) -> np.ndarray:
    """Return the default velocity limits of :func:`smooth` [rad/s].

    Return the default velocity limits of :func:`smooth`, array, shape (n,) [rad/s]: the URDF's;
    for a joint it gives none (0, as URDF parsers report a missing ``<limit velocity>``, or
    not finite), the samples' own fastest speed of that joint (the controller did not bound
    it, :class:`~oc_imitation.control.limits.JointLimits`, and the stream should not lag
    it), 1 rad/s for such a joint the samples never move.
    """
    v = np.array(robot.velocity_limit, dtype=float)
    none = ~(np.isfinite(v) & (v > 0))
    if none.any():
        steps = np.atleast_2d(np.asarray(trajectory, dtype=float))
        fastest = (np.abs(np.diff(steps, axis=0)).max(axis=0) * rate_hz if len(steps) > 1
                   else np.zeros(steps.shape[1]))
        v[none] = np.where(fastest[none] > 0, fastest[none], 1.0)
    return v


@dataclass(frozen=True)
class Rates:
    """The limits a dispatched trajectory keeps.

    Each a float for every joint, an array of shape (n,), or None for the default
    (:func:`smooth_timed`).

    Attributes
    ----------
    v_max, a_max, j_max
        Velocity [rad/s], acceleration [rad/s^2] and jerk [rad/s^3] limits (m for a prismatic
        joint).
    """

    v_max: np.ndarray | float | None = None
    a_max: np.ndarray | float | None = None
    j_max: np.ndarray | float | None = None


@dataclass(frozen=True)
class Timing:
    """The clock of a dispatched trajectory (:func:`smooth_timed`).

    Attributes
    ----------
    rate_hz : float
        Rate of the samples [Hz].
    dispatch_hz : float
        Output rate [Hz].
    approach : int
        At most this many sample intervals may be replaced by the approach (see
        :func:`smooth_timed`); 1: follow every sample.
    approach_min_s : float
        The approach move lasts at least this long [s] (before ``time_scale``), e.g. to keep
        the hands below a speed (:mod:`oc_imitation.imitate.gentle`); if > 0, it ends at
        rest at its sample.
    time_scale : float
        0 < S <= 1: the whole trajectory is played S times as fast (time scaling: durations
        / S, velocities x S, accelerations x S^2, jerks x S^3, so every limit still holds).
    """

    rate_hz: float = 15.0
    dispatch_hz: float = 500.0
    approach: int = 1
    approach_min_s: float = 0.0
    time_scale: float = 1.0


def smooth(trajectory: np.ndarray, robot: Robot | None = None, rate_hz: float = 15.0,
           dispatch_hz: float = 500.0, v_max: np.ndarray | float | None = None,
           a_max: np.ndarray | float | None = None,
           j_max: np.ndarray | float | None = None, approach: int = 1) -> Smoothed:
    """:func:`smooth_timed` with its settings as keywords.

    ``Rates(v_max, a_max, j_max)``, ``Timing(rate_hz, dispatch_hz, approach)``.
    """
    return smooth_timed(trajectory, robot, Rates(v_max, a_max, j_max),
                        Timing(rate_hz, dispatch_hz, approach))


def smooth_timed(trajectory: np.ndarray, robot: Robot | None = None,
                 rates: Rates = Rates(), timing: Timing = Timing()) -> Smoothed:
    """Turn reproduced samples into a jerk-limited trajectory at the dispatch rate.

    Parameters
    ----------
    trajectory : array, shape (N, n)
        Joint angles at ``timing.rate_hz`` [rad], e.g. :attr:`Reproduction.theta`.
    robot : Robot, optional
        Supplies the default ``v_max`` (its URDF velocity limits) and the joint kinds of the
        default ``a_max`` and ``j_max``; samples on its joint limits are passed at rest.
    rates : Rates
        ``v_max`` default the robot's (:func:`robot_velocity`); ``a_max`` and ``j_max``
        default :func:`~oc_imitation.kinematics.limits_file.default_rates` (7.5 rad/s^2 and
        3750 rad/s^3 for a revolute joint).
    timing : Timing
        ``approach``: one Ruckig move from rest at sample 0 to sample ``k0 <= approach``
        (never faster than the samples there, ``k0 / rate_hz``, nor shorter than
        ``approach_min_s``), after which the stream follows the samples on their own
        clock. A resolved-rate controller starting off its path jumps there in a step or two
        at its velocity limits, which no jerk-limited stream from rest can follow on the
        samples' clock; ``k0`` is the first whose following keeps that clock within
        :data:`KEEP_CLOCK` (else the one that deviates least). ``time_scale`` S then slows
        the whole stream: it is sampled at ``dispatch_hz`` on a clock S times slower.

    Returns
    -------
    Smoothed
        Starts and ends at rest; ``|velocity| <= v_max``, ``|acceleration| <= a_max`` at every output
        sample, and the jerk between output samples is within j_max. With a ``robot``, the
        positions stay within its joint limits at every output sample (a segment that
        would overshoot one is redone at rest in that joint). ``sample_times`` are on the
        slowed clock (the samples' period there is ``1 / (rate_hz * time_scale)``).
    """
    trajectory = np.atleast_2d(np.asarray(trajectory, dtype=float))
    N, n = trajectory.shape
    rate_hz, dispatch_hz, scale = timing.rate_hz, timing.dispatch_hz, timing.time_scale
    if not (np.isfinite(scale) and 0.0 < scale <= 1.0):
        raise ValueError(f"time_scale must be in (0, 1], got {scale}")
    if robot is None and rates.v_max is None:
        raise ValueError("give v_max or a robot whose velocity limits to use")
    v_max = _limit(rates.v_max, robot_velocity(robot, trajectory, rate_hz) if robot is not None
                   else 0.0, n, "v_max")
    kinds = (joint_kinds(robot.model, robot.joint_names) if robot is not None
             else ["revolute"] * n)
    a_default, j_default = default_rates(kinds)
    a_max = _limit(rates.a_max, a_default, n, "a_max")
    j_max = _limit(rates.j_max, j_default, n, "j_max")
    period = 1.0 / rate_hz

    nominal = np.arange(N) * period
    target_v, target_a = _sample_states(trajectory, nominal, v_max, a_max, j_max)
    if robot is not None:
        # A sample on a joint limit is passed at rest, so the stream does not cross the
        # limit there (the spline through it would).
        on_limit = (trajectory <= robot.lower + 1e-9) | (trajectory >= robot.upper - 1e-9)
        target_v[on_limit] = 0.0
        target_a[on_limit] = 0.0

    otg = Ruckig(n)
    inp = InputParameter(n)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = v_max, a_max, j_max
    if N == 1:
        return Smoothed(np.zeros(1), trajectory.copy(), np.zeros((1, n)), np.zeros((1, n)),
                        0.0, np.zeros(1), 1, v_max, a_max, j_max)
    best: tuple[float, int] | None = None
    least = float(timing.approach_min_s)
    for k0 in range(1, max(1, min(int(timing.approach), N - 1)) + 1):
        followed = np.r_[0, k0:N]
        segments, starts = _chain(otg, inp, trajectory, (target_v, target_a), followed,
                                  period, least)
        deviation = _deviation(segments, starts, trajectory, followed, period)
        if best is None or deviation < best[0]:
            best = (deviation, k0)
        if deviation <= KEEP_CLOCK:
            break
    assert best is not None
    k0 = best[1]
    followed = np.r_[0, k0:N]
    for _ in range(REST_PASSES):
        segments, starts = _chain(otg, inp, trajectory, (target_v, target_a), followed,
                                  period, least)
        _check_duration(float(starts[-1]), nominal[-1])
        # A uniform grid that reaches the end (after it the trajectory rests on the last
        # sample), on the clock slowed by the time scale.
        t = np.arange(int(np.ceil(starts[-1] / scale * dispatch_hz - 1e-9)) + 1) / dispatch_hz
        position, velocity, acceleration = _sample(segments, starts, trajectory[0], t * scale)
        velocity, acceleration = velocity * scale, acceleration * scale ** 2
        if robot is None:
            break
        outside = (position < robot.lower - LIMIT_SLACK) | (position > robot.upper + LIMIT_SLACK)
        if not outside.any():
            break
        # A segment that overshoots a limit (a jerk-limited turn near it) is redone from and
        # to rest in the joints at fault: a rest-to-rest segment stays between its ends.
        rows, joints = np.nonzero(outside)
        s = np.clip(np.searchsorted(starts, t[rows], side="right"), 1, len(followed) - 1)
        for sample in (followed[s - 1], followed[s]):
            target_v[sample, joints] = 0.0
            target_a[sample, joints] = 0.0
    sample_times = np.full(N, np.nan)
    sample_times[followed] = starts / scale
    return Smoothed(t, position, velocity, acceleration,
                    _deviation(segments, starts, trajectory, followed, period), sample_times,
                    k0, v_max, a_max, j_max)


def _deviation(segments: list[Trajectory], starts: np.ndarray, trajectory: np.ndarray,
               followed: np.ndarray, period: float) -> float:
    """Return the stream's largest deviation from the samples [rad].

    Largest |stream - sample| [rad] over the followed samples after the approach, each at
    its time on the samples' clock from the end of the approach.
    """
    after = followed[1:]
    clock = starts[1] + (after - after[0]) * period
    at = _sample(segments, starts, trajectory[0], clock)[0]
    return float(np.max(np.abs(at - trajectory[after])))


#: Longest dispatched trajectory [s], as a multiple of the controller's own duration (and at
#: least :data:`MAX_DURATION_S`): limits that stretch it further are refused, not sampled.
MAX_STRETCH, MAX_DURATION_S = 100.0, 3600.0


def _check_duration(duration: float, nominal: float) -> None:
    """Refuse a dispatched trajectory stretched past :data:`MAX_STRETCH` by tiny limits."""
    longest = max(MAX_DURATION_S, MAX_STRETCH * nominal)
    if duration > longest:
        raise SolverError("ruckig", f"the acceleration and jerk limits stretch the trajectory "
                          f"to {duration:.3g} s (the controller's steps take {nominal:.3g} s; "
                          f"at most {longest:.3g} s is dispatched)")


#: What ``Ruckig.calculate`` returns for a profile it found.
_DONE = (Result.Working, Result.Finished)
#: Scales of the limits tried, in turn, for a segment Ruckig finds no profile for.
_LIMIT_SCALES = (0.1, 0.01, 0.001)


def _calculate(otg: Ruckig, inp: InputParameter, segment: Trajectory) -> Result | None:
    """Run ``otg.calculate``; return None where Ruckig fails.

    Where it raises (it does on some inputs) or returns a code its Python binding does not
    know (``ValueError: -101 is not a valid Result``, a duration beyond its numerical range
    under tiny limits).
    """
    try:
        return otg.calculate(inp, segment)
    except (RuckigError, ValueError):
        return None


def _chain(otg: Ruckig, inp: InputParameter, trajectory: np.ndarray,
           targets: tuple[np.ndarray, np.ndarray], followed: np.ndarray,
           period: float, least: float = 0.0) -> tuple[list[Trajectory], np.ndarray]:
    """Plan the Ruckig segments through the followed samples.

    One Ruckig state-to-state segment towards each of the ``followed`` samples after the
    first, from rest at it, and when the stream passes each of them [s]; ``targets`` are
    the velocities and accelerations to pass the samples with (changed in place where
    Ruckig finds no profile to one).

    The first segment (the approach) lasts at least as long as the samples it spans and at
    least ``least`` [s] (then it ends at rest); each
    later one ends no earlier than its sample's time on the samples' clock from the end of
    the approach, and as early as the limits allow when the stream is behind that clock,
    so a lag caught in one segment is made up in the next ones instead of carried to the end.
    """
    n = trajectory.shape[1]
    target_v, target_a = targets
    segments: list[Trajectory] = []
    starts = np.zeros(len(followed))
    state = (trajectory[0], np.zeros(n), np.zeros(n))
    for i in range(1, len(followed)):
        k = followed[i]
        if i == 1:
            inp.minimum_duration = max(k * period, least)
        else:
            due = starts[1] + (k - followed[1]) * period - starts[i - 1]
            inp.minimum_duration = due if due > 1e-9 else None
        inp.current_position, inp.current_velocity, inp.current_acceleration = state
        # a stretched approach ends at rest: towards a moving state over a long time, Ruckig
        # swings the joints out and back, faster than the move itself needs
        rest = i == 1 and least > 0
        inp.target_position = trajectory[k]
        inp.target_velocity = np.zeros(n) if rest else target_v[k]
        inp.target_acceleration = np.zeros(n) if rest else target_a[k]
        segment = Trajectory(n)
        result = _calculate(otg, inp, segment)
        if result not in _DONE:
            # Ruckig finds no profile to some moving states at the edge of the limits; one
            # to rest at the sample always exists from a state within them
            target_v[k], target_a[k] = 0.0, 0.0
            inp.target_velocity, inp.target_acceleration = target_v[k], target_a[k]
            result = _calculate(otg, inp, segment)
        if result not in _DONE:
            # its step 1 fails on moves of ~1e-15 rad under limits ~1e5 times larger than
            # the move needs (a URDF's velocity="1000"); tighter limits are still within
            # the user's, and the segment still lasts its minimum duration
            limits = inp.max_velocity, inp.max_acceleration, inp.max_jerk
            for scale in _LIMIT_SCALES:
                inp.max_velocity, inp.max_acceleration, inp.max_jerk = (
                    [scale * v for v in lim] for lim in limits)
                result = _calculate(otg, inp, segment)
                if result in _DONE:
                    break
            inp.max_velocity, inp.max_acceleration, inp.max_jerk = limits
        if result not in _DONE:
            raise SolverError("ruckig", f"segment towards sample {k}: no jerk-limited profile "
                              f"({result or 'Ruckig error'})", step=int(k))
        segments.append(segment)
        starts[i] = starts[i - 1] + segment.duration
        state = (trajectory[k], np.asarray(inp.target_velocity), np.asarray(inp.target_acceleration))
    return segments, starts


#: Velocities [rad/s] and accelerations [rad/s^2] below this are rounding noise (see
#: :func:`_sample_states`).
_STATE_EPS = 1e-9


def _sample_states(trajectory: np.ndarray, nominal: np.ndarray, v_max: np.ndarray,
                   a_max: np.ndarray, j_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration to pass each sample with, from rest to rest.

    Both come from one clamped cubic spline through the samples, so they are consistent
    with each other (PCHIP velocities with finite-difference accelerations were not, and
    made Ruckig stretch segments threefold). They are clipped into states Ruckig can hold
    at a segment's end and the next one's start: |v| <= v_max, |a| <= a_max and
    |v| + a^2 / (2 j_max) <= v_max.
    """
    if len(nominal) <= 2:
        return np.zeros_like(trajectory), np.zeros_like(trajectory)
    spline = CubicSpline(nominal, trajectory, bc_type="clamped")  # at rest at both ends
    v = np.clip(spline(nominal, 1), -v_max, v_max)
    a = np.clip(spline(nominal, 2), -a_max, a_max)
    a[[0, -1]] = 0.0
    # The spline through samples that stand still leaves rounding noise (~1e-15) in v and a;
    # Ruckig's time synchronisation fails on such states (seen on a held HOAP-2 joint), so
    # anything below its numerical tolerance is taken as exactly 0.
    v[np.abs(v) < _STATE_EPS] = 0.0
    a[np.abs(a) < _STATE_EPS] = 0.0
    room = 0.99 * np.sqrt(2.0 * j_max * np.maximum(v_max - np.abs(v), 0.0))
    return v, np.clip(a, -room, room)


def _sample(segments: list[Trajectory], starts: np.ndarray, first: np.ndarray,
            times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluate the chained segments at ``times`` (after the end: at rest on the last sample)."""
    n = first.shape[0]
    out = np.zeros((3, len(times), n))
    out[0] = first
    index = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(segments) - 1)
    for i, (k, time) in enumerate(zip(index, times)):
        if not segments:
            break
        local = min(time - starts[k], segments[k].duration)
        out[:, i] = segments[k].at_time(local)
    return out[0], out[1], out[2]
