"""The cost map of Figs. 13, 18, 20 and 24: the optimal cost H over object positions.

Each grid cell moves the task's object to that position (the two grid axes vary, the third
coordinate stays at the object's nominal value) and reproduces the whole task there
(:func:`~oc_imitation.imitate.reproduce_at`). A cell where the reproduction is not
feasible (a hand target not reached: out of reach or blocked by the joint limits) has no
solution and is reported as NaN (``null`` in ``summary.json``, blank in the figure).

Given ``limits`` (the collision rows of a table, :meth:`oc_imitation.tasks.steps.TaskTable.limits`),
a cell keeps them beyond the joint limits, from the same start, so a feasible cell is a
position its reproduction reaches above the table; each step then costs a collision query.

Three engines compute the same map (tested to agree): ``serial``, the reference, one
:func:`~oc_imitation.imitate.reproduce_at` after another; ``batched`` (default), all
cells in lockstep (:func:`~oc_imitation.imitate.reproduce_many`); ``dask``, chunks of grid rows sent to a
``dask.distributed`` cluster, each chunk batched (:mod:`.distributed`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..control.limits import Limit
from ..demonstrations.dataset import AXES
from ..exceptions import BackendError
from ..imitate import Imitation, TaskReproduction, reproduce_at, reproduce_many
from ..kinematics.robot import Robot

#: Builds, for the robot of a sweep, the limits beyond its joint limits that every cell's
#: reproduction keeps (:func:`cost_map`); picklable, for the ``dask`` workers.
LimitsOf = Callable[[Robot], Sequence[Limit]]

#: Sweep engines of :func:`cost_map` (the ``[grid] sweep`` of a task config).
ENGINES = ("serial", "batched", "dask")


class GridSpec(NamedTuple):
    """Cost-map grid: axes, spans, counts and sweep engine.

    Cost-map grid: the two moved ``axes`` (e.g. ``("x", "y")``), their spans [m] and counts;
    the third coordinate stays at the object's nominal value; the sweep engine ``sweep``
    and, for ``dask``, the ``scheduler`` address (see :func:`cost_map`).
    """

    axes: tuple[str, str]
    spans: tuple[tuple[float, float], tuple[float, float]]
    n: tuple[int, int]
    sweep: str = "batched"
    scheduler: str | None = None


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


#: Cells a lockstep batch holds by default. Small batches stay in cache and keep only their
#: own trajectories alive (``cost_map_s`` and ``peak_mb`` of scripts/bench.py).
BATCH_CELLS = 256


def cell_summary(results: list[TaskReproduction]) -> np.ndarray:
    """Summarise task reproductions per cell.

    Per-cell ``(H, feasible, joint_limit_violation)`` of task reproductions, shape (K, 3):
    all a cost map keeps, and all a distributed worker sends back.
    """
    return np.array([(r.H, float(r.feasible), r.reproduction.joint_limit_violation)
                     for r in results], dtype=float).reshape(-1, 3)


def grid_positions(grid: GridSpec, nominal: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid values and object positions, array, shape (n_v, n_u, 3) [m]."""
    u = np.linspace(*grid.spans[0], grid.n[0])
    v = np.linspace(*grid.spans[1], grid.n[1])
    positions = np.broadcast_to(np.asarray(nominal, dtype=float), (len(v), len(u), 3)).copy()
    iu, iv = AXES.index(grid.axes[0]), AXES.index(grid.axes[1])
    positions[:, :, iu] = u[None, :]
    positions[:, :, iv] = v[:, None]
    return u, v, positions


def cost_map(imitation: Imitation, grid: GridSpec, solver: str | None = None,
             progress: Callable[[int, int], None] | None = None, sweep: str | None = None,
             scheduler: Any = None, chunk_rows: int | None = None,
             limits: LimitsOf | None = None) -> CostMap:
    """Sweep the task's object over ``grid`` and reproduce the task in every cell.

    Parameters
    ----------
    imitation : Imitation
        The learnt task on its robot (:func:`~oc_imitation.imitate.imitate`); the grid moves
        its task's object from where it was demonstrated.
    grid : GridSpec
        Axes, spans and counts of the grid.
    solver : str, optional
        QP solver backend overriding the imitation's.
    progress : callable(done, total), optional
        Called after each grid row (``serial``) or chunk of rows (``batched``, ``dask``).
    sweep : {"serial", "batched", "dask"}, optional
        How the cells are computed (see the module docstring); the results agree. Defaults
        to the grid's ``sweep`` (``[grid] sweep`` of the config, ``batched``).
    scheduler : str or dask.distributed.Client, optional
        ``dask`` only: address of a running ``dask.distributed`` scheduler
        (``tcp://host:8786``) or a connected client; without one a local cluster of
        processes is started for the sweep. Defaults to the grid's ``scheduler``; given
        without ``sweep``, it selects ``dask``.
    chunk_rows : int, optional
        Grid rows per batch (``batched``: about :data:`BATCH_CELLS` cells a batch by default;
        ``dask``: enough chunks to keep every worker busy).
    limits : callable(Robot) -> sequence of Limit, optional
        The limits every cell's reproduction keeps beyond the joint limits (a task's table:
        :meth:`oc_imitation.tasks.steps.TaskTable.limits`), built once per process that
        sweeps (each ``dask`` worker builds its own).

    Raises
    ------
    BackendError
        Unknown engine, or ``dask`` without ``dask[distributed]`` installed.
    """
    if sweep is None:  # a scheduler address given alone means the dask engine
        sweep = "dask" if scheduler is not None else grid.sweep
    scheduler = grid.scheduler if scheduler is None else scheduler
    if sweep not in ENGINES:
        raise BackendError("--sweep", f"unknown sweep engine {sweep!r}; choose one of "
                           f"{', '.join(ENGINES)}")
    if scheduler is not None and sweep != "dask" and grid.scheduler is None:
        raise BackendError("--scheduler", f"a scheduler address needs the dask engine, not "
                           f"{sweep!r}; add --sweep dask")
    u, v, positions = grid_positions(grid, imitation.objects[imitation.task_object])
    rows = len(v)
    parts: list[np.ndarray] = []
    kept = () if limits is None or sweep == "dask" else tuple(limits(imitation.robot))
    if sweep == "serial":
        for i in range(rows):
            parts.append(cell_summary([reproduce_at(imitation, p, solver, limits=kept)
                                       for p in positions[i]]))
            if progress is not None:
                progress(i + 1, rows)
        cells = np.concatenate(parts)
    elif sweep == "dask":
        from .distributed import dask_reproduce_rows  # dask only when asked
        cells = dask_reproduce_rows(imitation, positions, solver, scheduler, chunk_rows,
                                    progress, limits)
    else:
        step = (max(1, BATCH_CELLS // len(u)) if chunk_rows is None else max(1, int(chunk_rows)))
        for i in range(0, rows, step):
            parts.append(cell_summary(reproduce_many(
                imitation, positions[i:i + step].reshape(-1, 3), solver, limits=kept)))
            if progress is not None:
                progress(min(i + step, rows), rows)
        cells = np.concatenate(parts)
    H, feasible, violation = cells.reshape(len(v), len(u), 3).transpose(2, 0, 1)
    return CostMap((grid.axes[0], grid.axes[1]), u, v, np.where(feasible > 0, H, np.nan), violation.copy())
