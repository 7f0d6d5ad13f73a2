"""Reproducing an :class:`~.imitation.Imitation`: once, or at many object positions in lockstep.

:func:`reproduce_at` runs the controller of Sec. 2.4
(:func:`~oc_imitation.control.reproduce`) on the desired trajectories of
:func:`~.imitation.desired_at`; :func:`reproduce_many` is its batched twin, advancing every
position together (:func:`~oc_imitation.control.reproduce.reproduce_batch`); both are judged by
the same task criterion (:func:`task_reproduction`).

The criterion is the paper's (Figs. 13, 18, 20, 24: "white areas ... no solutions, i.e. areas
not reachable by the robot"): a position has a solution when *some* motion within the joint
limits brings the task's constrained hand coordinates (weight >= ``significant`` in the chosen
description) onto their desired paths, to within the tracker's accuracy (the hand signals'
resolution, 10 mm in Sec. 4). Whether the learnt weights then trade the hand path for the
joints is what H measures, not whether the cell is blank. So each position is reproduced
with the learnt weights (the reproduction, its H) and, where that motion does not reach, again
with the hands alone
(:func:`reach_weights`: the constrained coordinates at weight 1, every joint at
:data:`REACH_JOINT_WEIGHT`), which decides reachability.

H is the task's: the mean of H(t) from the moment the hands are at the task (the first step
at which every constrained coordinate is within the tolerance, at the latest after the
:data:`APPROACH` allowed for reaching a displaced object from theta_d(0)); the approach itself
is reported apart (``H_approach``), since reaching a moved object from the demonstrated start
posture is not part of the task.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..control.limits import Limit
from ..control.reproduce import (
    Desired,
    Feasibility,
    Reproduction,
    StayWithin,
    TaskWeights,
    prepare,
    reproduce,
    reproduce_batch,
    run,
)
from ..demonstrations.kinds import FRAME_ROWS
from .feasibility import hand_misses
from .imitation import Imitation, desired_at, desired_many


class TaskReproduction(NamedTuple):
    """A reproduction at one object position and whether the task has a solution there.

    Attributes
    ----------
    reproduction : Reproduction
        With the learnt weights.
    desired : Desired
    feasible : bool
        The constrained hand coordinates are reachable within the joint limits (see the
        module docstring): the hands-only reproduction ``reach`` stays within ``tolerance``
        of them after the :data:`APPROACH`, and no joint limit is exceeded (clauses 1 and 2
        of :mod:`.feasibility` on the controller's steps).
    weights : TaskWeights
        The weights and ranges the controller used.
    reach : Reproduction
        The motion that decides ``feasible``: the reproduction itself when it reaches, else
        the hands-only reproduction (:func:`reach_weights`); :func:`reproduce_many` ends that
        one at its first miss after the approach (its samples 0 .. t: the verdict is then
        made).
    H : float
        Reported cost of Eq. 4 over the task, ``H_steps[arrival:]``, in [0, 1].
    H_approach : float
        The same over the approach ``H_steps[:arrival]`` (0 when there is none).
    arrival : int
        First step of the task: the hands within ``tolerance`` of every constrained
        coordinate, at the latest ``ceil(APPROACH * N)``.
    hand_error_mm : array, shape (n_end_effectors,)
        RMS distance [mm] over the task between each hand and its desired path, over the
        coordinates the controller reproduces for it (NaN for a hand with none).
    """

    reproduction: Reproduction
    desired: Desired
    feasible: bool
    weights: TaskWeights
    reach: Reproduction
    H: float
    H_approach: float
    arrival: int
    hand_error_mm: np.ndarray


#: Fraction of the steps allowed for reaching the displaced task from theta_d(0).
APPROACH = 0.1
#: Joint weight of the reachability reproduction: only enough to keep Eq. 13 regular.
REACH_JOINT_WEIGHT = 1e-4
#: Tolerance [m] when the imitation's hand signals declare no resolution.
DEFAULT_TOLERANCE = 0.01


def tracker_tolerance(imitation: Imitation) -> float:
    """Return the reachability tolerance [m].

    Return the reachability tolerance [m]: the coarsest resolution among the imitation's hand and
    relative signals, i.e. the accuracy of the tracker that measured them (10 mm in Sec. 4).
    """
    res = [s.resolution for s in imitation.signals if s.kind.hand_path]
    return float(max(res)) if res else DEFAULT_TOLERANCE


def reach_weights(weights: TaskWeights, significant: float = 0.5) -> TaskWeights:
    """Return the weights of the reachability test.

    Weights of the reachability test: the constrained hand coordinates (``w_x >=
    significant``) at 1, the other rows at 0, every joint at :data:`REACH_JOINT_WEIGHT`.
    """
    must = np.asarray(weights.w_x) >= significant  # (m,), or (N, m) for weights W(t)
    return TaskWeights(np.full(np.shape(weights.w_theta)[-1], REACH_JOINT_WEIGHT),
                       must.astype(float), weights.rho_theta, weights.rho_x)


def _constrained(weights: TaskWeights, significant: float, shape: tuple[int, ...]) -> np.ndarray:
    """Return which hand coordinate must be reached at which step.

    Which hand coordinate must be reached at which step, array of bool, shape (N, m):
    constant weights (m,) or time-varying ones (N, m), a coordinate while its weight is
    significant.
    """
    return np.broadcast_to(np.asarray(weights.w_x), shape) >= significant


def reproduce_at(imitation: Imitation, position: Any = None, backend: str | None = None,
                 tolerance: float | None = None, significant: float = 0.5,
                 start: np.ndarray | None = None,
                 limits: Sequence[Limit] = ()) -> TaskReproduction:
    """Reproduce the task with its objects moved (:func:`~oc_imitation.control.reproduce`).

    Parameters
    ----------
    imitation : Imitation
    position : array-like (3,), mapping of str to array-like (3,), or None
        New object position(s) [m], as in :func:`~.imitation.desired_at`.
    backend : str, optional
        Solver backend overriding the imitation's.
    tolerance : float, optional
        Reachability tolerance [m]; default :func:`tracker_tolerance`.
    significant : float
        Hand coordinates with a controller weight at least this are constrained.
    start : array, shape (n,), optional
        theta(0) [rad]; by default theta_d(0) clipped into the joint limits.
    limits : sequence of Limit
        Limits beyond the joint limits (collision avoidance,
        :class:`~oc_imitation.control.collision.CollisionLimit`).
    """
    desired, weights = desired_at(imitation, position)
    on: bool | tuple[Limit, ...] = tuple(limits) or True
    backend = imitation.backend if backend is None else backend
    rep = reproduce(imitation.robot, desired, weights, backend=backend, start=start,
                    limits=on, dt=imitation.dt)
    tolerance = tracker_tolerance(imitation) if tolerance is None else tolerance
    result = task_reproduction(rep, desired, weights, tolerance, significant)
    if result.feasible:  # the reproduction itself reaches: it is the witness
        return result
    reach = reproduce(imitation.robot, desired, reach_weights(weights, significant),
                      backend=backend, start=start, limits=on, dt=imitation.dt)
    must = _constrained(weights, significant, rep.x.shape)
    feasible = _reach_many([rep], [reach], desired.x_d[None], must, tolerance)
    return result._replace(reach=reach, feasible=bool(feasible[0]))  # the rest of it stands


def reproduce_many(imitation: Imitation, positions: np.ndarray, backend: str | None = None,
                   tolerance: float | None = None, significant: float = 0.5,
                   limits: Sequence[Limit] = ()) -> list[TaskReproduction]:
    """``[reproduce_at(imitation, p, backend, limits=limits) for p in positions]``, in lockstep.

    Parameters
    ----------
    imitation : Imitation
    positions : array, shape (K, 3)
        Positions of the task's object [m].
    backend : str, optional
        Solver backend overriding the imitation's.
    tolerance, significant : float
        The task criterion of :func:`reproduce_at`.
    limits : sequence of Limit
        Limits beyond the joint limits, as in :func:`reproduce_at` (each reproduction from
        its own theta_d(0) clipped into the joint limits).
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    if len(positions) == 0:
        return []
    desired, weights = desired_many(imitation, list(positions))
    theta_d = np.stack([p.theta_d for p in desired])
    x_d = np.stack([p.x_d for p in desired])
    backend = imitation.backend if backend is None else backend
    on: bool | tuple[Limit, ...] = tuple(limits) or True
    reps = reproduce_batch(imitation.robot, Desired(theta_d, x_d), weights, backend=backend,
                           limits=on, dt=imitation.dt)
    tolerance = tracker_tolerance(imitation) if tolerance is None else tolerance
    out = task_reproductions(reps, Desired(theta_d, x_d), weights, tolerance, significant)
    # a reproduction that reaches is its own witness; only the others need the hands-only test
    todo = [k for k, r in enumerate(out) if not r.feasible]
    if todo:  # each run only until it leaves the tolerance after the approach: then it misses
        hands = reach_weights(weights, significant)
        must = _constrained(weights, significant, x_d.shape[1:])
        controller = prepare(imitation.robot, Desired(theta_d[todo], x_d[todo]), hands,
                             backend, limits=on, dt=imitation.dt)
        tube = StayWithin(must, int(np.ceil(APPROACH * x_d.shape[1])), tolerance)
        reaches = run(imitation.robot, controller, hands, Feasibility(), lockstep=True,
                      stop=tube)
        feasible = _reach_many([reps[k] for k in todo], reaches, x_d[todo], must, tolerance)
        for k, reach, ok in zip(todo, reaches, feasible.tolist(), strict=True):
            out[k] = out[k]._replace(reach=reach, feasible=ok)  # the rest of the verdict stands
    return out


def _arrival(x: np.ndarray, x_d: np.ndarray, must: np.ndarray, tolerance: float) -> np.ndarray:
    """Return the hands' arrival step of each of K motions, array of int, shape (K,).

    First step with every constrained coordinate within ``tolerance`` (``must``, (N, m); x
    and x_d (K, N, m)), capped at the approach.
    """
    cap = int(np.ceil(APPROACH * x.shape[1]))
    at = np.all((np.abs(x - x_d) <= tolerance) | ~must, axis=2)
    return np.minimum(cap, np.where(at.any(axis=1), np.argmax(at, axis=1), cap))


def task_reproduction(rep: Reproduction, desired: Desired, weights: TaskWeights,
                      tolerance: float = DEFAULT_TOLERANCE,
                      significant: float = 0.5) -> TaskReproduction:
    """Judge a finished reproduction by the task's criterion, by its own motion.

    :func:`task_reproductions` of one (see :class:`TaskReproduction`): reachability by the
    learnt weights' own motion, the stricter test; :func:`reproduce_at` judges a
    reproduction that misses by a run with :func:`reach_weights` as well.

    Parameters
    ----------
    rep : Reproduction
        With the learnt ``weights``.
    tolerance : float
        [m].
    """
    return task_reproductions([rep], Desired(desired.theta_d[None], desired.x_d[None]),
                              weights, tolerance, significant)[0]


def task_reproductions(reps: Sequence[Reproduction], desired: Desired, weights: TaskWeights,
                       tolerance: float = DEFAULT_TOLERANCE,
                       significant: float = 0.5) -> list[TaskReproduction]:
    """Judge K finished reproductions of N samples each by their own motion, at once.

    ``desired`` holds their targets, ``theta_d`` (K, N, n) and ``x_d`` (K, N, m) [rad, m];
    the weights are shared.
    """
    if not len(reps):
        return []
    x = np.stack([r.x for r in reps])
    N, m = x.shape[1:]
    must = _constrained(weights, significant, (N, m))
    feasible = _reach_many(reps, reps, desired.x_d, must, tolerance)
    arrival = _arrival(x, desired.x_d, must, tolerance)
    n_hands = m // FRAME_ROWS
    weighted = np.flatnonzero(np.any(_constrained(weights, 1e-12, (N, m)), axis=0))
    hands = [weighted[(weighted >= FRAME_ROWS * k) & (weighted < FRAME_ROWS * (k + 1))]
             for k in range(n_hands)]
    steps = np.stack([r.H_steps for r in reps])
    H, H_approach = np.zeros(len(reps)), np.zeros(len(reps))
    hand_error = np.full((len(reps), n_hands), np.nan)
    for at in np.unique(arrival).tolist():  # the motions that arrive at the same step
        rows = np.flatnonzero(arrival == at)
        if N > at:
            H[rows] = steps[rows, at:].mean(axis=1)
        if at > 0:
            H_approach[rows] = steps[rows, :at].mean(axis=1)
        for k, coordinates in enumerate(hands):
            if len(coordinates) and N > at:
                e = (x[rows, at:][:, :, coordinates]
                     - desired.x_d[rows, at:][:, :, coordinates])
                hand_error[rows, k] = 1e3 * np.sqrt(np.mean(np.sum(e ** 2, axis=2), axis=1))
    return [TaskReproduction(rep, Desired(desired.theta_d[b], desired.x_d[b]), bool(feasible[b]),
                             weights, rep, float(H[b]), float(H_approach[b]), int(arrival[b]),
                             hand_error[b])
            for b, rep in enumerate(reps)]


def _reach_many(reps: Sequence[Reproduction], reaches: Sequence[Reproduction], x_d: np.ndarray,
                must: np.ndarray, tolerance: float) -> np.ndarray:
    """Return :attr:`TaskReproduction.feasible` of each of K ``reps`` judged by its ``reaches``.

    ``x_d`` (K, N, m) their hand targets, ``must`` (N, m) the constrained coordinates
    (:func:`_constrained`); each reach whole or ended at its first miss after the approach
    (the reaches of one length are judged together); array of bool, shape (K,).
    """
    after = int(np.ceil(APPROACH * x_d.shape[1]))
    ran = np.array([len(r.x) for r in reaches], dtype=int)
    within = np.array([r.joint_limit_violation <= 1e-9 and p.joint_limit_violation <= 1e-9
                       for r, p in zip(reaches, reps, strict=True)], dtype=bool)
    reached = np.zeros(len(reps), dtype=bool)
    for length in np.unique(ran).tolist():
        rows = np.flatnonzero(ran == length)
        x = np.stack([reaches[k].x for k in rows.tolist()])
        reached[rows] = ~hand_misses(x, x_d[rows, :length], must[:length], after,
                                     tolerance).any(axis=-1)
    return reached & within


def reach_misses(result: TaskReproduction, imitation: Imitation, tolerance: float | None = None,
                 significant: float = 0.5) -> np.ndarray:
    """Return each hand's largest miss [m] of its constrained coordinates after the approach.

    By the motion that decides ``result.feasible`` (``result.reach``), 0 where it reaches
    (:func:`.feasibility.hand_misses`), shape (n_end_effectors,).
    """
    tolerance = tracker_tolerance(imitation) if tolerance is None else tolerance
    x = result.reach.x
    must = _constrained(result.weights, significant, x.shape)
    return hand_misses(x, result.desired.x_d, must, int(np.ceil(APPROACH * len(x))), tolerance)
