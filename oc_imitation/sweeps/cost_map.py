"""The cost map of Figs. 13, 18, 20 and 24: the optimal cost H over object positions.

Each grid cell moves the task's object to that position (the two grid axes vary, the third
coordinate stays at the object's nominal value) and reproduces the whole task there
(:func:`~oc_imitation.tasks.imitation.reproduce_at`). A cell where the reproduction is not
feasible (a hand target not reached: out of reach or blocked by the joint limits) has no
solution and is reported as NaN (``null`` in ``summary.json``, blank in the figure).

This is the serial reference sweep, one reproduction after another; a batched or distributed
sweep replaces :func:`cost_map` behind the same signature.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from ..tasks.config import AXES, GridSpec
from ..tasks.imitation import Imitation, reproduce_at


class CostMap(NamedTuple):
    """Result of :func:`cost_map`.

    Attributes
    ----------
    axes : tuple of str
        The two moved coordinates, e.g. ``("x", "y")``.
    u, v : array, shape (n_u,), (n_v,)
        Grid values along ``axes[0]`` and ``axes[1]`` [m].
    H : array, shape (n_v, n_u)
        Reported cost H in [0, 1]; NaN where no feasible solution exists.
    joint_limit_violation : array, shape (n_v, n_u)
        Largest excursion past a joint limit per cell [rad].
    """

    axes: tuple[str, str]
    u: np.ndarray
    v: np.ndarray
    H: np.ndarray
    joint_limit_violation: np.ndarray


def grid_positions(grid: GridSpec, nominal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid values and object positions, array, shape (n_v, n_u, 3) [m]."""
    u = np.linspace(*grid.spans[0], grid.n[0])
    v = np.linspace(*grid.spans[1], grid.n[1])
    positions = np.broadcast_to(np.asarray(nominal, dtype=float), (len(v), len(u), 3)).copy()
    iu, iv = AXES.index(grid.axes[0]), AXES.index(grid.axes[1])
    positions[:, :, iu] = u[None, :]
    positions[:, :, iv] = v[:, None]
    return u, v, positions


def cost_map(imitation: Imitation, grid: GridSpec, backend: str | None = None,
             progress: Callable[[int, int], None] | None = None) -> CostMap:
    """Sweep the task's object over ``grid`` and reproduce the task in every cell.

    Parameters
    ----------
    imitation : Imitation
        The learnt task (:func:`~oc_imitation.tasks.imitation.imitation_from_model`).
    grid : GridSpec
        Axes, spans and counts of the grid.
    backend : str, optional
        Solver backend; defaults to the task config's.
    progress : callable(done, total), optional
        Called after each grid row.
    """
    u, v, positions = grid_positions(grid, imitation.config.task_object.position)
    H = np.full((len(v), len(u)), np.nan)
    violation = np.zeros_like(H)
    for i in range(len(v)):
        for j in range(len(u)):
            result = reproduce_at(imitation, positions[i, j], backend)
            violation[i, j] = result.reproduction.joint_limit_violation
            if result.feasible:
                H[i, j] = result.reproduction.H
        if progress is not None:
            progress(i + 1, len(v))
    return CostMap(tuple(grid.axes), u, v, H, violation)
