"""Reproductions of one learnt task at many object positions, in lockstep.

The batched twin of :func:`~oc_imitation.tasks.imitation.reproduce_at`: the desired
trajectories of every position are built by
:func:`~oc_imitation.tasks.imitation.desired_at` and advanced together by
:func:`~oc_imitation.control.batched.reproduce_batch`, then judged by the same task criterion
(:func:`~oc_imitation.tasks.imitation.task_reproduction`).
"""

from __future__ import annotations

import numpy as np

from ..control.batched import reproduce_batch
from ..control.reproduce import Desired
from ..tasks.imitation import Imitation, TaskReproduction, desired_at, task_reproduction


def reproduce_many(imitation: Imitation, positions: np.ndarray, backend: str | None = None,
                   tolerance: float = 0.1, significant: float = 0.5) -> list[TaskReproduction]:
    """``[reproduce_at(imitation, p, backend) for p in positions]``, computed in lockstep.

    Parameters
    ----------
    imitation : Imitation
        The learnt task.
    positions : array, shape (K, 3)
        Object positions [m].
    backend : str, optional
        Solver backend; defaults to the task config's.
    tolerance, significant : float
        The task criterion of :func:`~oc_imitation.tasks.imitation.reproduce_at`.
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    if len(positions) == 0:
        return []
    pairs = [desired_at(imitation, p) for p in positions]
    weights = pairs[0][1]  # the weights do not depend on the object position
    backend = imitation.config.reproduction.backend if backend is None else backend
    reps = reproduce_batch(imitation.robot, np.stack([p[0].theta_d for p in pairs]),
                           np.stack([p[0].x_d for p in pairs]), weights, backend=backend,
                           dt=1.0 / imitation.config.simulator.rate_hz)
    return [task_reproduction(rep, Desired(*desired), weights, tolerance, significant)
            for rep, (desired, _) in zip(reps, pairs)]


def cell_summary(results: list[TaskReproduction]) -> np.ndarray:
    """Per-cell ``(H, feasible, joint_limit_violation)`` of task reproductions, shape (K, 3):
    all a cost map keeps, and all a distributed worker sends back."""
    return np.array([(r.reproduction.H, float(r.feasible), r.reproduction.joint_limit_violation)
                     for r in results], dtype=float).reshape(-1, 3)
