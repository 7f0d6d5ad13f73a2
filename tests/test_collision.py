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
from oc_imitation.control.limits import Inequalities, Limit
from oc_imitation.control.reproduce import Desired, TaskWeights, reproduce
from oc_imitation.exceptions import RobotError
from oc_imitation.kinematics.broadphase import BOUND_SLACK, box_bounds, compiled_box_bounds
from oc_imitation.kinematics.collision import (
    GJK_TOLERANCE,
    Obstacle,
    collision_model,
    robot_geometry,
    table,
)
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
    """Each pair's distance Jacobian is the central difference of its distance."""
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
    with the same distances and Jacobians to the last bit.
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
        assert np.array_equal(near.distance, every.distance[close])
        assert np.array_equal(near.jacobian, every.jacobian[close])
        bound = collision.lower_bounds(theta)
        assert np.all(bound <= np.maximum(every.distance, 0.0) + 1e-12)
        skipped += int((bound > influence).sum())
    assert skipped > 20 * collision.n_pairs // 4  # the broad phase does skip pairs


def test_the_box_bounds_never_exceed_coals_distance_and_tighten_the_spheres() -> None:
    """The broad phase's box bounds against coal in 40 of 40 random postures (self and table).

    Each pair's bound is at most coal's distance (0 for a pair that penetrates), so a pair it
    skips is farther than any margin it is asked for; it is never below the spheres' bound by
    more than its slack, and it skips pairs the spheres keep. Compiled, it is the same bound.
    """
    urdf, arm = _panda()
    collision = collision_model(urdf, arm, {}, [table(0.05), Obstacle("s", "sphere",
                                                                      (0.4, 0.3, 0.5), (0.1,))])
    assert BOUND_SLACK >= 10 * GJK_TOLERANCE  # coal's own error cannot skip a close pair
    broad = collision._bounds
    kernel = compiled_box_bounds()
    influence = CollisionSettings().influence
    rng = np.random.default_rng(3)
    tighter = 0
    for _ in range(40):
        theta = rng.uniform(arm.lower, arm.upper)
        distance = collision.distances(theta, within=0.0).distance
        boxes = box_bounds(broad.placements(collision), broad.boxes, broad.axes, broad.pairs,
                           np.empty(collision.n_pairs))
        spheres = broad.sphere_bounds(collision)
        assert np.all(boxes <= np.maximum(distance, 0.0))
        assert np.all(boxes >= spheres - BOUND_SLACK - 1e-12)
        if kernel is not None:
            np.testing.assert_allclose(collision.lower_bounds(theta), boxes, rtol=0, atol=1e-12)
        tighter += int(((boxes > influence) & (spheres <= influence)).sum())
    assert tighter > 40  # more than one more pair skipped per posture


def test_a_postures_close_pairs_do_not_depend_on_the_measures_before_it() -> None:
    """The close pairs of 8 random postures are the same to the last bit in either order.

    Asked again, a remembered posture's answer is the very same (read-only) one; forgotten,
    it is measured afresh to the same bits.
    """
    urdf, arm = _panda()
    collision = collision_model(urdf, arm, {}, [table(0.05)])
    influence = CollisionSettings().influence
    rng = np.random.default_rng(2)
    thetas = [rng.uniform(arm.lower, arm.upper) * 0.8 for _ in range(8)]
    forward = [collision.near(theta, influence) for theta in thetas]
    assert collision.near(thetas[-1], influence) is forward[-1]
    assert not forward[-1].distance.flags.writeable
    collision.forget()
    backward = [collision.near(theta, influence) for theta in thetas[::-1]][::-1]
    assert sum(len(a.pairs) for a in forward) > 8
    for a, b in zip(forward, backward, strict=True):
        assert a is not b
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y)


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
    """A collision mesh outside the robot's package is refused, naming the package."""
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
    slab = coal.Box(20.0, 20.0, 2.0)
    return _moving_to(folder, model, geometry, slab, np.array([0.0, 0.0, z - 1.0]))


def _moving_to(folder: Path, model: pin.Model, geometry: pin.GeometryModel,
               shape: coal.CollisionGeometry, center: np.ndarray) -> float:
    """Return the smallest coal distance [m] of the moving geometries to a fixed shape.

    The geometries a joint moves (the base, fixed to the world, is not one) of ``model``'s
    ``geometry``, at every sample of ``trajectory.csv``, to ``shape`` centred at ``center``
    (3,) [m], axis-aligned.
    """
    data, gdata = model.createData(), geometry.createData()
    at = coal.Transform3s(np.eye(3), np.asarray(center, dtype=float))
    moving = [k for k, o in enumerate(geometry.geometryObjects) if o.parentJoint != 0]
    lowest = np.inf
    for q in _trajectory(folder, model):
        pin.updateGeometryPlacements(model, data, geometry, gdata, q)
        for k in moving:
            d = coal.distance(geometry.geometryObjects[k].geometry, gdata.oMg[k], shape, at,
                              coal.DistanceRequest(), coal.DistanceResult())
            lowest = min(lowest, d)
    return float(lowest)


def test_the_panda_stirs_above_a_declared_table(tmp_path, task_run) -> None:
    """Keep the Panda's stirring above a declared table.

    Fondue on the Panda with the pan low: without a table its fingers pass below the height
    of a table declared 15 mm above their lowest point; with ``--table`` every sample keeps
    clear of it, and reproduction.json says so.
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


def _vertices(shape: coal.CollisionGeometry) -> np.ndarray:
    """Return a mesh's vertices or a box's corners (n, 3) [m], in the geometry's own frame."""
    if isinstance(shape, coal.Box):
        return np.array(np.meshgrid(*[[-h, h] for h in shape.halfSide])).reshape(3, -1).T
    return np.asarray(shape.vertices())


def _vertex_heights(folder: Path, urdf: Path) -> np.ndarray:
    """Return the lowest and highest moving collision vertex [m] at each sample, (N, 2).

    Over every row of ``trajectory.csv``: the robot loaded afresh from its URDF (its meshes'
    vertices as they are, no hull), forward kinematics of each row.
    """
    model = pin.buildModelFromUrdf(str(urdf))
    root = next(p for p in urdf.parents if p.name == "example-robot-data").parent
    geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION,
                                     package_dirs=[str(root)])
    data, gdata = model.createData(), geometry.createData()
    moving = [(k, _vertices(o.geometry))
              for k, o in enumerate(geometry.geometryObjects) if o.parentJoint != 0]
    heights = []
    for q in _trajectory(folder, model):
        pin.updateGeometryPlacements(model, data, geometry, gdata, q)
        z = np.concatenate([(v @ gdata.oMg[k].rotation.T + gdata.oMg[k].translation)[:, 2]
                            for k, v in moving])
        heights.append((z.min(), z.max()))
    return np.array(heights)


def test_a_table_above_the_start_posture_is_a_collision_not_feasible(
        tmp_path, capsys) -> None:
    """Refuse a table above the start posture: a collision, not feasible.

    A table above the whole task, its top 5 cm above the highest point of the arm at its
    start (a table height given in the wrong frame): no step can take the links out of it, so
    the reproduction is not feasible, with the collision as its reason and the depth of the
    deepest link, which is the table's height minus the lowest collision vertex over every
    sample of trajectory.csv (a convex link inside a slab is pushed out through its top);
    ``--strict`` exits 3, the outputs written.
    """
    from tests.test_reproduce_cli import _hand_demos

    _hand_demos(tmp_path / "demos")
    assert main(["learn", str(tmp_path / "demos"), "--out", str(tmp_path / "m.npz")]) == 0
    urdf = erd(PANDA)
    common = [str(tmp_path / "m.npz"), "--robot", str(urdf), "--end-effector",
              "r_hand=panda_hand_tcp", "--rate-hz", "100"]
    assert main(["reproduce", *common, "--out", str(tmp_path / "free")]) == 0
    top = float(_vertex_heights(tmp_path / "free", urdf)[0, 1]) + 0.05
    capsys.readouterr()
    assert main(["reproduce", *common, "--table", repr(top), "--strict",
                 "--out", str(tmp_path / "t")]) == 3
    assert (tmp_path / "t" / "trajectory.csv").is_file()
    info = json.loads((tmp_path / "t" / "reproduction.json").read_text())
    depth = top - float(_vertex_heights(tmp_path / "t", urdf)[:, 0].min())
    assert not info["feasible"]
    (reason,) = [r for r in info["infeasible_because"] if "into the environment" in r]
    assert reason.startswith("the links reach ")
    assert float(reason.split()[3]) == pytest.approx(depth * 1e3, abs=0.1), (reason, depth)
    assert info["min_distance_mm"]["environment"] == pytest.approx(-depth * 1e3, abs=0.1)
    assert "NOT feasible" in capsys.readouterr().err


@pytest.mark.parametrize("flag", [["--obstacle", "box:1,2,3"], ["--obstacle", "cone:1,2,3,4"],
                                  ["--obstacle", "sphere:0,0,1,-1"], ["--table", "nan"],
                                  ["--srdf", "missing.srdf"]])
def test_bad_collision_flags_are_one_line_errors(tmp_path, flag, capsys) -> None:
    """A bad collision flag is one line on stderr, exit code 2, no output."""
    assert main(["reproduce", "no-model.npz", "--robot", "hoap2", *flag,
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    assert not (tmp_path / "o" / "trajectory.csv").exists()


def _between_arms(folder: Path, urdf: Path) -> float:
    """Return the smallest coal distance [m] between Baxter's left and right arm links.

    At every sample of ``trajectory.csv``; the robot loaded afresh from its URDF.
    """
    model = pin.buildModelFromUrdf(str(urdf))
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
    lowest = np.inf
    for q in _trajectory(folder, model):
        pin.updateGeometryPlacements(model, data, geometry, gdata, q)
        for a, b in pairs:
            d = coal.distance(objects[a].geometry, gdata.oMg[a], objects[b].geometry,
                              gdata.oMg[b], coal.DistanceRequest(), coal.DistanceResult())
            lowest = min(lowest, d)
    return float(lowest)


def _meeting_demos(folder: Path, starts: np.ndarray, meet: np.ndarray) -> None:
    """Write four demonstrations of both hands meeting as a demo folder.

    Both hands move from ``starts`` (6,) [m] (right, left) to 2 cm either side of ``meet``
    (3,) [m] along y (a minimum-jerk profile, 3-3.6 s at 20 Hz, 1 mm of noise): hand signals
    ``r_hand_*`` and ``l_hand_*``.
    """
    folder.mkdir()
    names = [f"{h}_hand_{a}" for h in "rl" for a in "xyz"]
    (folder / "signals.toml").write_text("rate_hz = 20.0\n" + "".join(
        f'\n[signals.{n}]\ngroup = "hand"\n' for n in names))
    ends = np.concatenate([meet - [0.0, 0.02, 0.0], meet + [0.0, 0.02, 0.0]])
    rng = np.random.default_rng(0)
    for k in range(4):
        t = np.arange(0.0, 3.0 + 0.2 * k + 1e-9, 0.05)
        u = t / t[-1]
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        x = starts + np.outer(s, ends - starts) + rng.normal(0.0, 0.001, (len(t), 6))
        np.savetxt(folder / f"demo{k}.csv", np.column_stack([t, x]), delimiter=",",
                   header="t," + ",".join(names), comments="", fmt="%.6f")


def test_baxter_hands_that_meet_keep_the_arms_apart(tmp_path) -> None:
    """Keep Baxter's arms apart where the hands are shown to meet.

    Both grippers shown meeting in front of Baxter, 4 cm apart: reproduced by ``reproduce``
    without avoidance the arms run into each other, and with ``--self-collision`` they keep
    clear of each other at every sample of trajectory.csv (coal on the URDF read afresh).
    """
    from tests.support.robots import BAXTER

    urdf = erd(BAXTER)
    full = Robot.from_urdf(urdf, ["right_gripper", "left_gripper"])
    keep = sorted(set(full.chain_joints("right_gripper")) | set(full.chain_joints("left_gripper")))
    arms = full.reduced(keep, full.middle())
    _meeting_demos(tmp_path / "demos", arms.forward(arms.middle()), np.array([0.75, 0.0, 0.25]))
    assert main(["learn", str(tmp_path / "demos"), "--out", str(tmp_path / "m.npz")]) == 0
    common = [str(tmp_path / "m.npz"), "--robot", str(urdf), "--end-effector",
              "r_hand=right_gripper", "--end-effector", "l_hand=left_gripper", "--rate-hz", "50"]
    assert main(["reproduce", *common, "--out", str(tmp_path / "free")]) == 0
    assert main(["reproduce", *common, "--self-collision", "--out", str(tmp_path / "avoid")]) == 0
    free, avoiding = (_between_arms(tmp_path / f, urdf) for f in ("free", "avoid"))
    assert free < 0.0 <= avoiding, (free, avoiding)
    info = json.loads((tmp_path / "avoid" / "reproduction.json").read_text())
    assert info["min_distance_mm"]["self"] >= 0.0 and info["min_distance_mm"]["environment"] is None


def test_an_srdf_removes_the_pairs_it_disables() -> None:
    """The SRDF's disabled link pairs, and only those, leave the checked pairs."""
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
    """Make a collision on a dispatched sample a reason of not feasible (clause 4).

    A negative smallest distance is a reason with its depth; a distance >= 0, or no check at
    all, is none.
    """
    from oc_imitation.imitate.feasibility import collision_reasons
    from oc_imitation.kinematics.collision import MinDistances

    assert collision_reasons(None) == ()
    assert collision_reasons(MinDistances(0.0, 0.2)) == ()
    assert collision_reasons(MinDistances(-0.0123, 0.2)) == ("the links reach 12.3 mm into each other",)
    (reason,) = collision_reasons(MinDistances(np.inf, -0.004))
    assert reason.startswith("the links reach 4.0 mm into the environment")


#: The paper's tasks on the HOAP-2, whose configs declare the table it faces (Fig. 10).
HOAP2_TASKS = ("fondue", "hammer-static", "hammer-random", "ball", "pick-place")


@pytest.mark.parametrize("task", HOAP2_TASKS)
def test_a_paper_task_declares_the_table_its_objects_stand_on(task) -> None:
    """Declare the table where the simulator puts it.

    ``[table]`` is the simulator's table for the objects at their nominal places: its top under
    the lowest object by the object's drawn size, about their mean x-y, its size
    (:mod:`oc_imitation.simulate.world`).
    """
    from oc_imitation.simulate.world import TABLE_HALF_SIZE, table_top, world_objects
    from oc_imitation.tasks.config import load_task

    config = load_task(task)
    nominal = world_objects({o.name: o.position for o in config.objects})
    assert config.table.top == pytest.approx(table_top(nominal), abs=1e-9)
    mean = np.mean([o.position for o in config.objects], axis=0)
    np.testing.assert_allclose(config.table.center, mean[:2], atol=1e-9)
    np.testing.assert_allclose(config.table.size, 2 * np.array(TABLE_HALF_SIZE[:2]))


def test_a_table_above_an_object_is_a_config_error(tmp_path) -> None:
    """A ``[table] top`` above the pan's centre is refused, naming the key and the object."""
    from oc_imitation.exceptions import ConfigError
    from oc_imitation.tasks.config import load_task

    text = (Path(__file__).parents[1] / "problems" / "fondue.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("top = -0.05", "top = 0.1"))
    with pytest.raises(ConfigError, match=r"\[table\] top.*pan"):
        load_task(bad)


@pytest.mark.parametrize("task", HOAP2_TASKS)
def test_the_paper_tasks_are_reproduced_above_their_table(task, task_run) -> None:
    """Keep every reproduction of ``run TASK`` above the config's table.

    Every reproduction of summary.json keeps the HOAP-2's links (their primitives) above it.
    """
    _, summary = task_run(task)
    lowest = summary["table"]["min_distance_mm"]
    assert len(lowest) == 4 and min(lowest) >= 0.0, lowest


def _hoap2_to_box(folder: Path, box: Obstacle) -> float:
    """Return the smallest coal distance [m] of the HOAP-2's moving primitives to a box.

    Over every sample of ``trajectory.csv``, the robot loaded afresh from its URDF.
    """
    urdf = Path(__file__).parents[1] / "robots" / "hoap2.urdf"
    model = pin.buildModelFromUrdf(str(urdf))
    geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION)
    # shoulders, upper arms, elbows, forearms, hands
    assert sum(o.parentJoint != 0 for o in geometry.geometryObjects) >= 10
    return _moving_to(folder, model, geometry, coal.Box(*box.size), np.array(box.center))


def test_the_hammer_on_the_hoap2_keeps_above_its_table(tmp_path, task_run) -> None:
    """Keep the hammer's HOAP-2 above its table at every sample of trajectory.csv.

    The hammer model reproduced by ``reproduce --obstacle`` with its config's table: coal on
    the HOAP-2 read afresh finds every sample of trajectory.csv above it, as reproduction.json
    says, and the hand strikes within 5 cm of it (a table the task comes close to).
    """
    from oc_imitation.tasks.config import load_task

    table = load_task("hammer-static").table.obstacle()
    box = "box:" + ",".join(repr(float(v)) for v in (*table.center, *table.size))
    model = task_run("hammer-static")[0] / "model.npz"
    assert main(["reproduce", str(model), "--robot", "hoap2", "--obstacle", box,
                 "--rate-hz", "50", "--out", str(tmp_path / "o")]) == 0
    lowest = _hoap2_to_box(tmp_path / "o", table)
    info = json.loads((tmp_path / "o" / "reproduction.json").read_text())
    assert 0.0 <= lowest < 0.05, lowest
    assert info["min_distance_mm"]["environment"] == pytest.approx(1e3 * lowest, abs=0.01)


class _Sphere(Limit):
    """A limit with no rows whose true condition is not linear: the hand within a sphere."""

    def __init__(self, arm: Robot, centre: np.ndarray, radius: float) -> None:
        self.arm, self.centre, self.radius = arm, centre, radius

    def inequalities(self, theta: np.ndarray) -> Inequalities:
        return Inequalities(np.zeros((0, self.arm.n)), np.zeros(0))

    def inside(self, theta: np.ndarray) -> bool:
        return bool(np.linalg.norm(self.arm.forward(theta)[:3] - self.centre) <= self.radius)

    def admits(self, theta: np.ndarray, after: np.ndarray) -> bool:
        return self.inside(after) or not self.inside(theta)


def test_a_step_the_limit_does_not_admit_is_shortened() -> None:
    """The loop checks each posture a step reaches with the limit's own condition.

    A target 10 cm outside a 4 cm sphere about the start: without the check the hand leaves
    the sphere; with it every controller posture stays inside, and the hand still moves
    towards the target (the step is shortened, not dropped at once).
    """
    urdf, arm = _panda()
    theta = arm.middle()
    x = arm.forward(theta)
    N = 30
    desired = Desired(np.tile(theta, (N, 1)), np.linspace(x, x + [0.1, 0.0, 0.0], N))
    weights = TaskWeights(np.zeros(arm.n), np.ones(3), arm.upper - arm.lower, np.full(3, 0.2))
    sphere = _Sphere(arm, x, 0.04)
    plain = reproduce(arm, desired, weights, backend="daqp")
    kept = reproduce(arm, desired, weights, backend="daqp", limits=[sphere])
    assert not all(sphere.inside(q) for q in plain.theta)
    assert all(sphere.inside(q) for q in kept.theta)
    assert np.linalg.norm(arm.forward(kept.theta[-1])[:3] - x) > 0.03
