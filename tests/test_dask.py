"""The dask engine of the cost map against the serial sweep (skipped without dask)."""

from __future__ import annotations

import numpy as np
import pytest

from oc_imitation.exceptions import BackendError
from oc_imitation.sweeps.cost_map import cost_map
from tests.support.fondue_imitation import with_grid

distributed = pytest.importorskip("dask.distributed")


@pytest.fixture(scope="module")
def imitation(learnt):
    return with_grid(learnt("fondue"), (6, 5))


@pytest.fixture(scope="module")
def cluster():
    # In-process workers keep the test fast; the engine itself starts processes by default.
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as local:
        yield local


def test_dask_equals_serial(imitation, cluster) -> None:
    serial = cost_map(imitation.imitation, imitation.config.grid, sweep="serial")
    seen = []
    by_address = cost_map(imitation.imitation, imitation.config.grid, sweep="dask",
                          scheduler=cluster.scheduler_address, chunk_rows=2,
                          progress=lambda done, total: seen.append((done, total)))
    assert np.isfinite(serial.H).sum() >= 3 and np.isnan(serial.H).sum() >= 3
    np.testing.assert_array_equal(np.isnan(by_address.H), np.isnan(serial.H))
    np.testing.assert_allclose(by_address.H, serial.H, atol=1e-10, equal_nan=True)
    np.testing.assert_allclose(by_address.joint_limit_violation, serial.joint_limit_violation,
                               atol=1e-10)
    rows = len(serial.v)
    assert sorted(seen)[-1] == (rows, rows) and len(seen) == -(-rows // 2)
    with distributed.Client(cluster) as client:  # a connected client is used as given
        by_client = cost_map(imitation.imitation, imitation.config.grid, sweep="dask", scheduler=client)
        assert client.status == "running"
    np.testing.assert_array_equal(by_client.H, by_address.H)


def test_unknown_engine_is_refused(imitation) -> None:
    with pytest.raises(BackendError, match="serial, batched, dask"):
        cost_map(imitation.imitation, imitation.config.grid, sweep="spark")


def test_scheduler_needs_the_dask_engine(imitation) -> None:
    with pytest.raises(BackendError, match="add --sweep dask"):
        cost_map(imitation.imitation, imitation.config.grid, sweep="batched", scheduler="tcp://h:8786")


def test_dask_keeps_the_table_as_serial_does(learnt, cluster) -> None:
    """Each worker builds the task's collision rows: the map equals the serial one with them.

    The ball put up to 4 cm into its table, where the table changes the map; the rows'
    recipe pickles, as a cluster of processes needs.
    """
    import pickle

    from oc_imitation.tasks.steps import task_table

    task = learnt("ball")
    grid = task.config.grid._replace(spans=((0.07, 0.11), (-0.04, 0.0)), n=(2, 2))
    limits = pickle.loads(pickle.dumps(task_table(task.config, task.imitation).limits))
    serial = cost_map(task.imitation, grid, sweep="serial", limits=limits)
    by_dask = cost_map(task.imitation, grid, sweep="dask", scheduler=cluster.scheduler_address,
                       limits=limits)
    np.testing.assert_allclose(by_dask.H, serial.H, atol=1e-10, equal_nan=True)
    free = cost_map(task.imitation, grid, sweep="serial")
    assert not np.allclose(free.H, serial.H, equal_nan=True)
