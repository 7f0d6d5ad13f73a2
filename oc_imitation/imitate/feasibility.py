"""What ``feasible`` means, and the reasons a reproduction is not.

A reproduction is **feasible** when every clause below holds; each clause that fails gives
one reason, with its number (``reproduction.json``'s ``infeasible_because``):

1. *Reach*: after the approach (the first :data:`~.reproduction.APPROACH` of the steps),
   every hand coordinate the task constrains (controller weight >= 0.5 in the chosen
   description, at that step for W(t)) is within the tracker's tolerance of its desired path
   (:func:`~.reproduction.tracker_tolerance`, 10 mm in Sec. 4) at every step, by the
   reproduction itself or, where the learnt weights trade the hand for the joints, by the
   hands-only reproduction from the same start (the paper's criterion: "no solutions, i.e.
   areas not reachable by the robot"). Reason: ``"r_hand: pan out of reach by 412 mm"``
   (the largest distance of the hand to its path over its constrained coordinates, after
   the approach, of the motion that came closest).
2. *Limits*: no joint past its position limit in the controller's steps, and the
   dispatched samples within the position, velocity and acceleration limits they were
   smoothed with. Reason: ``"joint r_eb past its position limit by 0.012 rad"``,
   ``"joint r_eb at 2.31 rad/s, above its 2.00 rad/s limit"``.
3. *Clock*: after its approach, the dispatched stream falls behind its controller's
   samples on their clock by at most :data:`MAX_LAG_S`. Reason: ``"the stream lags 28.1 s"``.
4. *Collisions*: no collision on any dispatched sample: the smallest distance between the
   links, and between a link and the table or an obstacle, over every dispatched sample is
   >= 0 (:func:`collision_reasons`). It is checked where ``reproduce`` was asked to avoid
   collisions (``--table``, ``--obstacle``, ``--self-collision``, ``--srdf``), which builds
   the collision model; without one the clause is not checked, and ``reproduction.json``'s
   ``min_distance_mm`` is null. Reason: ``"the links reach 12.3 mm into the environment
   (the table or an obstacle)"``.

A cost map (Figs. 13, 18, 20, 24) has no dispatched stream: its cells are feasible by clauses
1 and 2 on the controller's steps (:func:`hand_misses` in
:func:`~.reproduction.task_reproduction`); ``reproduce`` judges all four (:func:`judge`), so
a reproduction that is feasible there is a feasible cell of the cost map.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from ..demonstrations.dataset import TASK_OBJECT
from ..kinematics.collision import MinDistances
from .imitation import Imitation, chosen

#: Largest lag [s] of the dispatched stream behind its controller's clock, after the
#: approach, of a feasible reproduction.
MAX_LAG_S = 0.5
#: Excursions past a limit below this are rounding [rad or m; rad/s; rad/s^2].
SLACK = 1e-9


def hand_misses(x: np.ndarray, x_d: np.ndarray, must: np.ndarray, after: int,
                tolerance: float) -> np.ndarray:
    """Clause 1 for one motion, or K: each hand's largest miss [m] after the approach.

    A hand that keeps every constrained coordinate within ``tolerance`` misses by 0.

    Parameters
    ----------
    x, x_d : array, shape (N, 3E) or (K, N, 3E)
        Reproduced and desired hand positions [m].
    must : array of bool, shape (N, 3E)
        Which coordinate the task constrains at which step.
    after : int
        First step after the approach.
    tolerance : float
        [m].

    Returns
    -------
    array, shape (E,) or (K, E)
        Per hand: the largest distance to its path over its constrained coordinates, over the
        steps after the approach, where some constrained coordinate is off by more than
        ``tolerance``; else 0.
    """
    error = np.where(must[after:], np.abs(x[..., after:, :] - x_d[..., after:, :]), 0.0)
    if error.size == 0:
        return np.zeros(x.shape[:-2] + (x.shape[-1] // 3,))
    per_hand = error.reshape(error.shape[:-1] + (-1, 3))
    out = np.nan_to_num(np.sqrt(np.sum(per_hand ** 2, axis=-1)).max(axis=-2), nan=np.inf)
    return np.where((~(per_hand <= tolerance)).any(axis=(-3, -1)), out, 0.0)  # NaN: a miss


class Verdict(NamedTuple):
    """Whether a reproduction is feasible, and why not (module docstring).

    Attributes
    ----------
    feasible : bool
        No reason.
    reasons : tuple of str
        One per failed clause and hand, joint or stream, each with its number.
    """

    feasible: bool
    reasons: tuple[str, ...]


class Stream(NamedTuple):
    """What clauses 2 and 3 read of a dispatched stream.

    Attributes
    ----------
    joints : list of str
    position, velocity, acceleration : array, shape (n_out, n)
        The dispatched samples [rad, rad/s, rad/s^2; m for a prismatic joint].
    lower, upper : array, shape (n,)
        Position limits.
    v_max, a_max : array, shape (n,)
        The limits it was smoothed with.
    lag_s : float
        Its largest lag behind the controller's clock after the approach [s].
    """

    joints: list[str]
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    lag_s: float


def target_name(imitation: Imitation, ee: str) -> str:
    """Name what end effector ``ee`` must reach, for a reason.

    The object of its chosen relative description, else ``"its path"``.
    """
    if chosen(imitation, ee) != "relative":
        return "its path"
    obj = next((r.object for r in imitation.reps if r.hand == ee), None)
    if obj is None:
        obj = next((s.relative_to for s in imitation.signals
                    if s.end_effector == ee and s.relative_to is not None), TASK_OBJECT)
    return imitation.task_object if obj == TASK_OBJECT else str(obj)


def _unit(kind: str) -> str:
    return "m" if kind == "prismatic" else "rad"


def stream_reasons(stream: Stream, kinds: Sequence[str]) -> list[str]:
    """Clauses 2 (on the dispatched samples) and 3.

    ``kinds`` are the joints' ``"revolute"`` or ``"prismatic"``, for the units.
    """
    out = []
    over = np.maximum(stream.lower - stream.position, stream.position - stream.upper).max(axis=0)
    for j, name in enumerate(stream.joints):
        u = _unit(kinds[j])
        if over[j] > SLACK:
            out.append(f"joint {name} past its position limit by {over[j]:.3g} {u}")
        for values, limit, what in ((stream.velocity, stream.v_max, f"{u}/s"),
                                    (stream.acceleration, stream.a_max, f"{u}/s^2")):
            peak = float(np.abs(values[:, j]).max()) if len(values) else 0.0
            if peak > limit[j] * (1 + 1e-9) + SLACK:
                out.append(f"joint {name} at {peak:.3g} {what}, above its {limit[j]:.3g} "
                           f"{what} limit")
    if stream.lag_s > MAX_LAG_S:
        out.append(f"the stream lags {stream.lag_s:.1f} s (at most {MAX_LAG_S:g} s)")
    return out


def reach_reasons(misses: Mapping[str, float], targets: Mapping[str, str],
                  limit_excess: float) -> list[str]:
    """Clauses 1 and 2 on the controller's steps.

    Parameters
    ----------
    misses : mapping of str to float
        End effector -> its largest miss [m] (:func:`hand_misses`; 0: it reaches).
    targets : mapping of str to str
        End effector -> what it must reach (:func:`target_name`).
    limit_excess : float
        Largest excursion of the controller's steps past a joint limit [rad or m].
    """
    out = [f"{ee}: {targets[ee]} out of reach by {1e3 * miss:.0f} mm"
           for ee, miss in misses.items() if miss > 0]
    if limit_excess > SLACK:
        out.append(f"the controller's steps past a joint limit by {limit_excess:.3g}")
    return out


def collision_reasons(lowest: MinDistances | None) -> tuple[str, ...]:
    """Clause 4 on the smallest distances over the dispatched samples (None: not checked).

    Parameters
    ----------
    lowest : MinDistances or None
        The smallest self and environment distances [m]
        (:meth:`~oc_imitation.kinematics.collision.CollisionModel.min_distances`).
    """
    if lowest is None:
        return ()
    where = {"self": "into each other", "environment": "into the environment (the table or "
             "an obstacle)"}
    return tuple(f"the links reach {-1000 * d:.1f} mm {where[kind]}"
                 for kind, d in (("self", lowest.self), ("environment", lowest.environment))
                 if d < 0)


def judge(reach: Sequence[str], stream: Stream, kinds: Sequence[str],
          collisions: Sequence[str] = ()) -> Verdict:
    """Every clause of the module docstring on a reproduction and its dispatched stream.

    Parameters
    ----------
    reach : sequence of str
        Reasons of clauses 1 and 2 on the controller's steps (:func:`reach_reasons`).
    stream : Stream
        The dispatched samples (clauses 2 and 3).
    kinds : sequence of str
        ``"revolute"`` or ``"prismatic"`` per joint of the stream.
    collisions : sequence of str
        Reasons found by a collision check over the dispatched samples (clause 4).
    """
    reasons = (*reach, *stream_reasons(stream, kinds), *collisions)
    return Verdict(not reasons, tuple(reasons))
