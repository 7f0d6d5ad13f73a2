"""Reproducing an :class:`~.imitation.Imitation`: once, or at many object positions in lockstep.

:func:`reproduce_at` runs the controller of Sec. 2.4
(:func:`~oc_imitation.control.reproduce`) on the desired trajectories of
:func:`~.imitation.desired_at`; :func:`reproduce_many` is its batched twin, advancing every
position together (:func:`~oc_imitation.control.batched.reproduce_batch`); both are judged by
the same task criterion (:func:`task_reproduction`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..control.batched import reproduce_batch
from ..control.reproduce import Desired, Reproduction, TaskWeights, reproduce
from .imitation import Imitation, desired_at


class TaskReproduction(NamedTuple):
    """A reproduction at one object position and whether the task has a solution there.

    ``feasible`` is the task's criterion of Figs. 13-24 ("no solution: not reachable"): after
    the first :data:`APPROACH` of the steps (the arm starts from theta_d(0), wherever the
    object is), every hand coordinate with weight >= ``significant`` stays within
    ``tolerance`` x its range of the desired path, and no joint limit is exceeded. The joint
    trajectories may deviate: trading them for the hand path is the point of Sec. 2.4.

    Attributes
    ----------
    reproduction : Reproduction
    desired : Desired
    feasible : bool
    weights : TaskWeights
        The weights and ranges the controller used.
    """

    reproduction: Reproduction
    desired: Desired
    feasible: bool
    weights: TaskWeights


#: Fraction of the steps allowed for reaching the displaced task from theta_d(0).
APPROACH = 0.1


def reproduce_at(imitation: Imitation, position=None, backend: str | None = None,
                 tolerance: float = 0.1, significant: float = 0.5,
                 start: np.ndarray | None = None) -> TaskReproduction:
    """Reproduce the task with its objects moved (:func:`~oc_imitation.control.reproduce`).

    Parameters
    ----------
    imitation : Imitation
    position : array-like (3,), mapping of str to array-like (3,), or None
        New object position(s) [m], as in :func:`~.imitation.desired_at`.
    backend : str, optional
        Solver backend overriding the imitation's.
    tolerance, significant : float
        The task criterion (see :class:`TaskReproduction`).
    start : array, shape (n,), optional
        theta(0) [rad]; by default theta_d(0) clipped into the joint limits.
    """
    desired, weights = desired_at(imitation, position)
    rep = reproduce(imitation.robot, desired, weights,
                    backend=imitation.backend if backend is None else backend,
                    start=start, dt=imitation.dt)
    return task_reproduction(rep, desired, weights, tolerance, significant)


def reproduce_many(imitation: Imitation, positions: np.ndarray, backend: str | None = None,
                   tolerance: float = 0.1, significant: float = 0.5) -> list[TaskReproduction]:
    """``[reproduce_at(imitation, p, backend) for p in positions]``, computed in lockstep.

    Parameters
    ----------
    imitation : Imitation
    positions : array, shape (K, 3)
        Positions of the task's object [m].
    backend : str, optional
        Solver backend overriding the imitation's.
    tolerance, significant : float
        The task criterion of :func:`reproduce_at`.
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    if len(positions) == 0:
        return []
    pairs = [desired_at(imitation, p) for p in positions]
    weights = pairs[0][1]  # the weights do not depend on the object position
    reps = reproduce_batch(imitation.robot, np.stack([p[0].theta_d for p in pairs]),
                           np.stack([p[0].x_d for p in pairs]), weights,
                           backend=imitation.backend if backend is None else backend,
                           dt=imitation.dt)
    return [task_reproduction(rep, Desired(*desired), weights, tolerance, significant)
            for rep, (desired, _) in zip(reps, pairs)]


def task_reproduction(rep: Reproduction, desired: Desired, weights: TaskWeights,
                      tolerance: float = 0.1, significant: float = 0.5) -> TaskReproduction:
    """A finished reproduction judged by the task's criterion (see :class:`TaskReproduction`);
    shared by :func:`reproduce_at` and :func:`reproduce_many`."""
    after = int(np.ceil(APPROACH * len(rep.x)))
    # constant weights (m,) or time-varying ones (N, m): a coordinate must be reached while
    # its weight is significant
    must = np.broadcast_to(weights.w_x, rep.x.shape)[after:] >= significant
    error = np.abs(rep.x[after:] - desired.x_d[after:])
    reached = bool(np.all((error <= tolerance * weights.rho_x) | ~must))
    return TaskReproduction(rep, desired, reached and rep.joint_limit_violation <= 1e-9, weights)
