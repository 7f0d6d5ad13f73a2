"""Collision avoidance in the step QP: distances, their Jacobian, and reproductions that keep clear.

The checks of the reproductions compute the geometry independently: the robot loaded afresh
from its URDF by Pinocchio (its meshes as they are, not the controller's convex hulls) and coal
distances at every sample of ``trajectory.csv``.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from oc_imitation.cli import main
from oc_imitation.control.backends import available_backends
from oc_imitation.control.collision import CollisionLimit, CollisionSettings
from oc_imitation.control.reproduce import Desired, TaskWeights, reproduce
from oc_imitation.exceptions import RobotError
from oc_imitation.kinematics.collision import Obstacle, collision_model, robot_geometry, table
from oc_imitation.kinematics.robot import Robot, read_urdf
from tests.support.robots import PANDA, erd

#: The pan low in front of the Panda, so that the stirring passes below its first link's
#: lowest point (a table between the two is then above the stirring, below the arm's base).
PAN_LOW = "0.5,0.0,0.12"


def _panda() -> tuple[Path, Robot]:
    urdf = erd(PANDA)
    full = Robot.from_urdf(urdf, ["panda_hand_tcp"])
    arm = full.reduced([j for j in full.joint_names if "finger" not in j], full.middle())
    return urdf, arm


def test_distance_jacobian_matches_finite_differences() -> None:
    """Each pair's distance Jacobian is its central finite difference, away from contact."""
    urdf, arm = _panda()
    collision = collision_model(urdf, arm, {}, [table(0.05), Obstacle("s", "sphere",
                                                                      (0.4, 0.3, 0.5), (0.1,))])
    assert collision.environment.any() and (~collision.environment).any()
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(3):
        theta = rng.uniform(arm.lower, arm.upper) * 0.6
        pairs = collision.distances(theta)
        eps = 1e-5
        fd = np.array([(collision.distances(theta + eps * e, within=0).distance
                        - collision.distances(theta - eps * e, within=0).distance) / (2 * eps)
                       for e in np.eye(arm.n)]).T
        clear = pairs.distance > 1e-3  # away from contact, where d is differentiable
        error = np.abs(fd[clear] - pairs.jacobian[clear])
        # a witness point that jumps between a polyhedron's vertices within +-eps is not
        # differentiable there: the worst pair within 1e-4 m/rad (a lever arm or sign wrong
        # would be 0.1), the typical one to rounding
        assert error.max() < 1e-4 and np.median(error) < 1e-8
        checked += int(clear.sum())
    assert checked > 50


def test_the_broad_phase_keeps_every_pair_within_the_influence_distance() -> None:
    """The broad phase keeps every pair within d_i, in 20 of 20 random postures.

    The pairs coal measures after it are all those every pair measured finds within d_i,
    with the same distances and Jacobians.
    """
    urdf, arm = _panda()
    collision = collision_model(urdf, arm, {}, [table(0.05), Obstacle("s", "sphere",
                                                                      (0.4, 0.3, 0.5), (0.1,))])
    influence = CollisionSettings().influence
    rng = np.random.default_rng(1)
    skipped = 0
    for _ in range(20):
        theta = rng.uniform(arm.lower, arm.upper)
        every = collision.distances(theta, within=influence)
        near = collision.near(theta, influence)
        close = np.flatnonzero(every.distance < influence)
        assert np.array_equal(near.pairs, close)
        # coal's GJK warm start differs between the two calls: equal to its tolerance, and
        # the witness point may slide along a face parallel to the other geometry
        assert np.abs(near.distance - every.distance[close]).max(initial=0) < 1e-8
        error = np.abs(near.jacobian - every.jacobian[close])
        assert error.max(initial=0) < 1e-4 and np.median(error) < 1e-8
        bound = collision.lower_bounds(theta)
        assert np.all(bound <= np.maximum(every.distance, 0.0) + 1e-12)
        skipped += int((bound > influence).sum())
    assert skipped > 20 * collision.n_pairs // 4  # the broad phase does skip pairs


@pytest.mark.parametrize("backend", available_backends())
def test_every_backend_keeps_the_hand_above_a_table_its_target_goes_through(backend) -> None:
    """The collision rows reach each backend: the hand stops above the table with each."""
    urdf, arm = _panda()
    theta = arm.middle()
    x = arm.forward(theta)
    collision = collision_model(urdf, arm, {}, [table(x[2] - 0.1)], reference=theta,
                                touching=0.01)
    N = 15
    desired = Desired(np.tile(theta, (N, 1)), np.linspace(x, x + [0.05, 0.0, -0.25], N))
    weights = TaskWeights(np.zeros(arm.n), np.ones(3), arm.upper - arm.lower, np.full(3, 0.2))
    free = reproduce(arm, desired, weights, backend=backend)
    kept = reproduce(arm, desired, weights, backend=backend, limits=[CollisionLimit(collision)])
    assert collision.min_distances(free.theta).environment < 0.0
    assert collision.min_distances(kept.theta).environment >= 0.0


def test_steps_are_unchanged_far_from_everything() -> None:
    """No collision row is active: the steps are the controller's own, to the last bit."""
    urdf, arm = _panda()
    far = collision_model(urdf, arm, {}, [Obstacle("far", "sphere", (5.0, 5.0, 5.0), (0.1,))])
    theta = arm.middle()
    x = arm.forward(theta)
    N = 25
    desired = Desired(np.tile(theta, (N, 1)), np.linspace(x, x + [0.05, -0.05, 0.05], N))
    weights = TaskWeights(np.zeros(arm.n), np.ones(3), arm.upper - arm.lower, np.full(3, 0.2))
    plain = reproduce(arm, desired, weights, backend="daqp")
    avoiding = reproduce(arm, desired, weights, backend="daqp", limits=[CollisionLimit(far)])
    assert np.array_equal(plain.theta, avoiding.theta)
    assert np.abs(plain.theta[-1] - plain.theta[0]).max() > 0.01  # it did move


def test_a_mesh_outside_the_package_is_refused(tmp_path) -> None:
    """A URDF's mesh that leaves its package is a one-line RobotError naming it."""
    pkg = tmp_path / "robot_pkg" / "urdf"
    pkg.mkdir(parents=True)
    (tmp_path / "secret.stl").write_text("solid x\nendsolid x\n")
    for name in ("../../secret.stl", str(tmp_path / "secret.stl"),
                 "package://robot_pkg/../secret.stl"):
        urdf = pkg / "r.urdf"
        urdf.write_text(f"""<robot name="r"><link name="a"><collision><geometry>
            <mesh filename="{name}"/></geometry></collision></link></robot>""")
        with pytest.raises(RobotError, match="package|only package"):
            robot_geometry(urdf, read_urdf(urdf))


def _trajectory(folder: Path, model: pin.Model) -> np.ndarray:
    """Every sample of ``trajectory.csv`` as configurations of the full ``model``."""
    with open(folder / "trajectory.csv", newline="") as f:
        rows = list(csv.reader(f))
    info = json.loads((folder / "reproduction.json").read_text())
    header, samples = rows[0], np.array(rows[1:], dtype=float)
    n = (len(header) - 1) // 3
    q = np.tile(pin.neutral(model), (len(samples), 1))
    for name, value in info["locked_joints"].items():
        q[:, model.joints[model.getJointId(name)].idx_q] = value
    for k, name in enumerate(header[1:1 + n]):
        q[:, model.joints[model.getJointId(name)].idx_q] = samples[:, 1 + k]
    return q


def _lowest_to_table(folder: Path, urdf: Path, z: float) -> float:
    """Smallest coal distance [m] of the links the joints move to a table at z, over every sample.

    The robot is loaded afresh from its URDF (its meshes found in the folder that holds
    example-robot-data); the base, fixed to the world, is not a link the controller moves.
    """
    model = pin.buildModelFromUrdf(str(urdf))
    root = next(p for p in urdf.parents if p.name == "example-robot-data").parent
    geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION,
                                     package_dirs=[str(root)])
    data, gdata = model.createData(), geometry.createData()
    slab = coal.Box(20.0, 20.0, 2.0)
    at = coal.Transform3s(np.eye(3), np.array([0.0, 0.0, z - 1.0]))
    moving = [k for k, o in enumerate(geometry.geometryObjects) if o.parentJoint != 0]
    lowest = np.inf
    for q in _trajectory(folder, model):
        pin.updateGeometryPlacements(model, data, geometry, gdata, q)
        for k in moving:
            d = coal.distance(geometry.geometryObjects[k].geometry, gdata.oMg[k], slab, at,
                              coal.DistanceRequest(), coal.DistanceResult())
            lowest = min(lowest, d)
    return float(lowest)


def test_the_panda_stirs_above_a_declared_table(tmp_path, task_run) -> None:
    """Fondue on the Panda with the pan low keeps clear of a declared table.

    Without a table its fingers pass below the height of a table declared 15 mm above their
    lowest point; with ``--table`` every sample keeps clear of it, and reproduction.json says
    so.
    """
    model = tmp_path / "model.npz"
    shutil.copy(task_run("fondue")[0] / "model.npz", model)
    urdf = erd(PANDA)
    common = [str(model), "--robot", str(urdf), "--end-effector", "r_hand=panda_hand_tcp",
              "--object", f"pan={PAN_LOW}"]
    assert main(["reproduce", *common, "--out", str(tmp_path / "free")]) == 0
    z = _lowest_to_table(tmp_path / "free", urdf, 0.0) + 0.015
    assert _lowest_to_table(tmp_path / "free", urdf, z) < -0.01  # it cuts through the table
    assert main(["reproduce", *common, "--table", repr(z), "--out", str(tmp_path / "table")]) == 0
    assert _lowest_to_table(tmp_path / "table", urdf, z) >= 0.0
    info = json.loads((tmp_path / "table" / "reproduction.json").read_text())
    assert not [r for r in info["infeasible_because"] if "mm into" in r]  # clause 4 holds
    assert info["min_distance_mm"]["environment"] >= 0.0
    assert info["min_distance_mm"]["self"] is None  # no self pairs asked for
    assert json.loads((tmp_path / "free" / "reproduction.json").read_text())[
        "min_distance_mm"] == {"self": None, "environment": None}


@pytest.mark.parametrize("flag", [["--obstacle", "box:1,2,3"], ["--obstacle", "cone:1,2,3,4"],
                                  ["--obstacle", "sphere:0,0,1,-1"], ["--table", "nan"],
                                  ["--srdf", "missing.srdf"]])
def test_bad_collision_flags_are_one_line_errors(tmp_path, flag, capsys) -> None:
    """A bad collision flag is one line naming it, exit code 2."""
    assert main(["reproduce", "no-model.npz", "--robot", "hoap2", *flag,
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    assert not (tmp_path / "o" / "trajectory.csv").exists()


def _between_arms(urdf: Path, positions: np.ndarray, joints: list[str],
                  locked: dict[str, float]) -> float:
    """Return the smallest coal distance [m] between Baxter's left-arm and right-arm links.

    Over postures (N, n) of ``joints``; the robot loaded afresh from its URDF.
    """
    model = read_urdf(urdf)
    root = next(p for p in urdf.parents if p.name == "example-robot-data").parent
    geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION,
                                     package_dirs=[str(root)])
    data, gdata = model.createData(), geometry.createData()

    def side(o: pin.GeometryObject) -> str:
        names = {model.names[j].split("_")[0] for j in model.supports[o.parentJoint]}
        return "left" if "left" in names else "right" if "right" in names else ""
    objects = geometry.geometryObjects
    pairs = [(a, b) for a in range(len(objects)) for b in range(len(objects))
             if side(objects[a]) == "left" and side(objects[b]) == "right"]
    q = pin.neutral(model)
    for name, value in locked.items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    columns = [model.joints[model.getJointId(j)].idx_q for j in joints]
    lowest = np.inf
    for row in positions:
        q[columns] = row
        pin.updateGeometryPlacements(model, data, geometry, gdata, q)
        for a, b in pairs:
            d = coal.distance(objects[a].geometry, gdata.oMg[a], objects[b].geometry,
                              gdata.oMg[b], coal.DistanceRequest(), coal.DistanceResult())
            lowest = min(lowest, d)
    return float(lowest)


def test_baxter_hands_that_meet_keep_the_arms_apart() -> None:
    """Baxter's arms that meet without avoidance keep clear of each other with it.

    Both grippers are sent to the same point in front of Baxter, 4 cm apart; checked at every
    dispatched sample.
    """
    from oc_imitation.smoothing.ruckig_smooth import smooth
    from tests.support.robots import BAXTER

    urdf = erd(BAXTER)
    full = Robot.from_urdf(urdf, ["right_gripper", "left_gripper"])
    keep = sorted(set(full.chain_joints("right_gripper")) | set(full.chain_joints("left_gripper")))
    q0 = full.middle()
    arms = full.reduced(keep, q0)
    locked = {j: float(q0[full.joint_index(j)]) for j in full.joint_names if j not in keep}
    theta0 = arms.middle()
    x0 = arms.forward(theta0)
    meet = np.array([0.75, 0.0, 0.25])
    N = 40
    desired = Desired(np.tile(theta0, (N, 1)), np.linspace(
        x0, np.concatenate([meet - [0, 0.02, 0], meet + [0, 0.02, 0]]), N))
    weights = TaskWeights(np.zeros(arms.n), np.ones(6), arms.upper - arms.lower, np.full(6, 0.2))
    collision = collision_model(urdf, arms, locked, (), None, theta0, 0.01)
    assert not collision.environment.any()
    lowest = {}
    for name, limits in (("free", True), ("avoiding", [CollisionLimit(collision)])):
        rep = reproduce(arms, desired, weights, backend="daqp", start=theta0, limits=limits)
        stream = smooth(rep.theta, arms, rate_hz=15.0, dispatch_hz=100.0)
        lowest[name] = _between_arms(urdf, stream.position, arms.joint_names, locked)
    assert lowest["free"] < 0.0 <= lowest["avoiding"]


def test_an_srdf_removes_the_pairs_it_disables() -> None:
    """The pairs an SRDF disables are exactly those missing from the checked pairs."""
    from oc_imitation.kinematics.collision import srdf_pairs

    urdf, arm = _panda()
    srdf = urdf.parent.parent / "srdf" / "panda.srdf"
    disabled = srdf_pairs(srdf)
    assert disabled
    plain = collision_model(urdf, arm, {})
    reduced = collision_model(urdf, arm, {}, srdf=srdf)

    def links(collision) -> set[frozenset[str]]:
        objects, frames = collision.geometry.geometryObjects, collision.model.frames
        return {frozenset(frames[objects[int(g)].parentFrame].name for g in pair)
                for pair in collision.pair_ids}
    assert links(reduced) == links(plain) - disabled
    assert links(plain) & disabled  # the SRDF did remove some


def test_a_collision_on_a_dispatched_sample_is_a_reason_of_not_feasible() -> None:
    """Clause 4 of ``feasible``: a negative smallest distance is a reason with its depth.

    A distance >= 0, or no check at all, is none.
    """
    from oc_imitation.imitate.feasibility import collision_reasons
    from oc_imitation.kinematics.collision import MinDistances

    assert collision_reasons(None) == ()
    assert collision_reasons(MinDistances(0.0, 0.2)) == ()
    assert collision_reasons(MinDistances(-0.0123, 0.2)) == ("the links reach 12.3 mm into each other",)
    (reason,) = collision_reasons(MinDistances(np.inf, -0.004))
    assert reason.startswith("the links reach 4.0 mm into the environment")
