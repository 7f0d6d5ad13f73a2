"""The cost map kept above the task's table, and the shown positions feasible with it.

Geometry checked independently: coal distances of the HOAP-2 loaded afresh from its URDF to
the table's box, at every controller step of each cell's reproduction.
"""

from __future__ import annotations

from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from oc_imitation.imitate import reproduce_at
from oc_imitation.sweeps.cost_map import cost_map, grid_positions
from oc_imitation.tasks import steps

URDF = Path(__file__).parents[1] / "robots" / "hoap2.urdf"


def _lowest_to_box(thetas: np.ndarray, joints: list[str], center: np.ndarray,
                   size: np.ndarray) -> float:
    """Return the smallest coal distance [m] of the HOAP-2's moving primitives to a box.

    Over the postures ``thetas`` (N, n) of ``joints``, the robot read afresh from its URDF.
    """
    model = pin.buildModelFromUrdf(str(URDF))
    geometry = pin.buildGeomFromUrdf(model, str(URDF), pin.GeometryType.COLLISION)
    data, gdata = model.createData(), geometry.createData()
    box, at = coal.Box(*size), coal.Transform3s(np.eye(3), np.asarray(center, dtype=float))
    moving = [k for k, o in enumerate(geometry.geometryObjects) if o.parentJoint != 0]
    rows = [model.joints[model.getJointId(name)].idx_q for name in joints]
    lowest = np.inf
    for theta in thetas:
        q = pin.neutral(model)
        q[rows] = theta
        pin.updateGeometryPlacements(model, data, geometry, gdata, q)
        for k in moving:
            lowest = min(lowest, coal.distance(geometry.geometryObjects[k].geometry,
                                               gdata.oMg[k], box, at, coal.DistanceRequest(),
                                               coal.DistanceResult()))
    return float(lowest)


@pytest.fixture(scope="module")
def sunk(learnt):
    """The ball task, its grid lowered to put the ball up to 4 cm into its table (3 x 3 cells).

    The hands hold the ball at its centre's height: without avoidance they follow it into
    the table (its top 35 mm under the ball's resting centre).
    """
    task = learnt("ball")
    grid = task.config.grid._replace(spans=((0.07, 0.11), (-0.04, 0.0)), n=(3, 3))
    return task._replace(config=task.config._replace(grid=grid))


def test_the_cost_map_reproduces_every_cell_above_the_table(sunk) -> None:
    """Each cell's H is that of its reproduction kept above the table, which stays above it.

    The map with the table's collision rows equals, cell by cell, the serial reproductions
    with them, and coal finds each of them above the table at every step; reproduced without
    the rows, some cell goes into the table and the map differs (so the map does keep the
    table: dropping it would fail both checks).
    """
    config, imitation = sunk.config, sunk.imitation
    table = steps.task_table(config, imitation)
    box = config.table.obstacle()
    swept = steps.Swept(cost_map(imitation, config.grid, limits=table.limits), np.zeros((0, 3)))
    _, _, positions = grid_positions(config.grid, imitation.objects[imitation.task_object])
    limits = table.limits(imitation.robot)
    joints = imitation.robot.joint_names
    kept, free = [], []
    for p in positions.reshape(-1, 3):
        kept.append(reproduce_at(imitation, p, limits=limits))
        free.append(reproduce_at(imitation, p))
    H = np.array([r.H if r.feasible else np.nan for r in kept]).reshape(swept.cost_map.H.shape)
    np.testing.assert_allclose(swept.cost_map.H, H, rtol=1e-9, atol=1e-12, equal_nan=True)
    for r in kept:
        assert _lowest_to_box(r.reproduction.theta, joints, box.center, box.size) >= 0.0
    into = [_lowest_to_box(r.reproduction.theta, joints, box.center, box.size) for r in free]
    assert min(into) < 0.0, into
    plain = cost_map(imitation, config.grid)
    assert not np.allclose(plain.H, swept.cost_map.H, equal_nan=True)


def test_the_engines_agree_with_the_table(sunk) -> None:
    """The serial and the batched sweeps give the same map with the table's rows."""
    config, imitation = sunk.config, sunk.imitation
    limits = steps.task_table(config, imitation).limits
    serial = cost_map(imitation, config.grid, sweep="serial", limits=limits)
    batched = cost_map(imitation, config.grid, sweep="batched", limits=limits)
    np.testing.assert_allclose(serial.H, batched.H, rtol=1e-9, atol=1e-12, equal_nan=True)


@pytest.fixture(scope="module")
def near_body(learnt):
    """The ball task on a 3 x 3 grid by the torso, where the table stops the elbows."""
    task = learnt("ball")
    grid = task.config.grid._replace(spans=((0.025, 0.085), (0.0, 0.06)), n=(3, 3))
    return task._replace(config=task.config._replace(grid=grid))


def test_the_shown_positions_are_those_feasible_with_the_table(near_body) -> None:
    """A position picked from the map but infeasible with the table is passed over.

    The map (without the table) has a feasible cell whose reproduction with the table is not
    feasible; the shown four are all feasible with it, each picked from the map's feasible
    cells, and that cell is not among them.
    """
    swept = steps.sweep(near_body)
    table = steps.task_table(near_body.config, near_body.imitation)
    first = steps.reproduce_positions(near_body.imitation, swept.positions, table)
    shown_swept, shown = steps.reproduce_shown(near_body, swept)
    assert not all(first.feasible())  # the map's pick meets the table somewhere
    assert all(shown.feasible())
    _, _, positions = grid_positions(near_body.config.grid,
                                     near_body.imitation.objects[near_body.imitation.task_object])
    cells = positions.reshape(-1, 3)[np.isfinite(swept.cost_map.H).ravel()]
    for p in shown_swept.positions:
        assert np.any(np.all(np.isclose(cells, p), axis=1))
    for p, ok in zip(first.positions, first.feasible(), strict=True):
        if not ok:
            assert not np.any(np.all(np.isclose(shown_swept.positions, p), axis=1))
