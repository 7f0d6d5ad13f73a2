"""Sweeps on a ``dask.distributed`` cluster: chunks of cost-map rows, each chunk in lockstep.

Nothing here distributes work by itself: the grid rows are cut into chunks, the learnt task
is scattered to the workers once, and every chunk is a ``client.submit`` of the batched
sweep (:func:`~oc_imitation.imitate.reproduce_many`). Each worker returns only the per-cell summary
(H, feasible, joint-limit excursion), so a 41 x 41 map moves a few kilobytes. The chunks
compute exactly what the serial sweep computes, cell by cell (tested).

``dask[distributed]`` is the optional extra ``dask``; this module is imported only when the
``dask`` engine is asked for.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from ..exceptions import BackendError
from ..imitate import Imitation, reproduce_many
from ..kinematics import Robot
from .cost_map import LimitsOf, cell_summary


def _chunk(imitation: Imitation, positions: np.ndarray, solver: str | None,
           limits: LimitsOf | None = None) -> np.ndarray:
    """Compute one worker's chunk of cells in lockstep, summarised.

    The chunk runs on a robot of its own, and builds its own ``limits``: workers that are
    threads of one process share the scattered task, and Pinocchio's ``Data`` (the robot's
    kinematics and collision buffers) must not be written by two chunks at once.
    """
    robot = imitation.robot
    own = imitation._replace(robot=Robot(robot.model, robot.end_effectors, robot.source))
    kept = () if limits is None else tuple(limits(own.robot))
    return cell_summary(reproduce_many(own, positions, solver, limits=kept))


def _client(scheduler: Any) -> tuple[Any, bool]:
    """Return a dask client and whether the caller owns it.

    Return a ``(client, owned)`` pair: the given Client, one connected to an address, or one on a
    new local cluster of processes (``owned``: to be closed by the caller).
    """
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise BackendError("engine", "the dask engine needs dask.distributed; install it with "
                           "pip install 'oc-imitation[dask]'") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    if scheduler is not None:
        try:
            return Client(str(scheduler), timeout="10s"), True
        except OSError as exc:
            raise BackendError(str(scheduler), f"cannot reach the dask scheduler ({exc}); "
                               "start one with `dask scheduler` or omit --scheduler") from None
    workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    cluster = LocalCluster(n_workers=max(1, workers or 1), threads_per_worker=1,
                           processes=True, dashboard_address=None)
    return Client(cluster), True


def dask_reproduce_rows(imitation: Imitation, positions: np.ndarray, solver: str | None = None,
                        scheduler: Any = None, chunk_rows: int | None = None,
                        progress: Callable[[int, int], None] | None = None,
                        limits: LimitsOf | None = None) -> np.ndarray:
    """Per-cell summaries of the grid ``positions`` (n_v, n_u, 3), computed on a dask cluster.

    Parameters
    ----------
    imitation : Imitation
        The learnt task (scattered to the workers once).
    positions : array, shape (n_v, n_u, 3)
        Object position of every cell [m].
    solver : str, optional
        QP solver backend overriding the imitation's.
    scheduler : str or dask.distributed.Client, optional
        Scheduler address (``tcp://host:8786``) or a connected client; without one a local
        cluster of processes is started for this sweep and closed after it.
    chunk_rows : int, optional
        Grid rows per task; by default about two tasks per worker.
    progress : callable(done_rows, total_rows), optional
        Called as chunks complete.
    limits : callable(Robot) -> sequence of Limit, optional
        The limits every cell keeps (:func:`.cost_map.cost_map`), built on each worker.

    Returns
    -------
    array, shape (n_v * n_u, 3)
        (H, feasible, joint_limit_violation) per cell, row-major (:func:`cell_summary`).
    """
    from dask.distributed import as_completed
    rows = positions.shape[0]
    client, owned = _client(scheduler)
    try:
        if chunk_rows is None:
            n_workers = max(1, len(client.scheduler_info().get("workers", {})))
            chunk_rows = math.ceil(rows / (2 * n_workers))
        step = max(1, int(chunk_rows))
        [remote] = client.scatter([imitation], broadcast=True)
        futures = {client.submit(_chunk, remote, positions[i:i + step].reshape(-1, 3), solver,
                                 limits, pure=False): i for i in range(0, rows, step)}
        parts, done = {}, 0
        for future in as_completed(futures):
            i = futures[future]
            parts[i] = future.result()
            done += min(step, rows - i)
            if progress is not None:
                progress(done, rows)
        return np.concatenate([parts[i] for i in sorted(parts)])
    finally:
        if owned:
            cluster = getattr(client, "cluster", None)
            client.close()
            if cluster is not None:
                cluster.close()
