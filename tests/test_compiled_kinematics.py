"""The compiled forward-kinematics kernel (:mod:`oc_imitation.kinematics.compiled`).

Against Pinocchio, the reference: the same x and J on HOAP-2, the Panda, the UR5 and Baxter,
with the orientation rows; J against finite differences of the kernel's own x; the batch
against the single call; prismatic and unaligned joints; and the fallback to Pinocchio for a
joint the kernel does not express.
"""

from __future__ import annotations

import pickle
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from oc_imitation.kinematics.compiled import SUPPORTED_JOINTS, CompiledKinematics, chain_of, kernels
from oc_imitation.kinematics.robot import Robot, frame_id
from oc_imitation.resources import robot_path

from .support.robots import BAXTER, PANDA, erd

#: Tests of the kernel itself; without Numba (or with ``OC_IMITATION_NUMBA=0``) only the
#: fallback to Pinocchio is tested.
needs_kernel = pytest.mark.skipif(kernels() is None, reason="the kernel needs the fast extra "
                                  "(Numba), and OC_IMITATION_NUMBA not 0")

UR5 = "ur_description/urdf/ur5_robot.urdf"

#: Robots and the frames whose positions and orientations are stacked.
ROBOTS = {"hoap2": (None, ("r_hand", "l_hand")), "panda": (PANDA, ("panda_hand_tcp",)),
          "ur5": (UR5, ("tool0",)), "baxter": (BAXTER, ("right_gripper", "left_gripper"))}

#: A chain with every joint kind the kernel expresses: an aligned revolute joint, an aligned
#: prismatic one, a revolute and a prismatic joint on unaligned axes, and a continuous joint.
MIXED_URDF = """<?xml version="1.0"?>
<robot name="mixed">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/><axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="a"/><child link="b"/>
    <origin xyz="0.05 0 0.2" rpy="0 0.4 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.3" upper="0.3" effort="1" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="b"/><child link="c"/>
    <origin xyz="0 0.1 0.15" rpy="-0.2 0 0.5"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j4" type="prismatic"><parent link="c"/><child link="d"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0.48 0.6 0.64"/>
    <limit lower="-0.2" upper="0.2" effort="1" velocity="1"/></joint>
  <joint name="j5" type="continuous"><parent link="d"/><child link="tip"/>
    <origin xyz="0 0 0.12" rpy="0.3 -0.1 0.2"/><axis xyz="0 1 0"/></joint>
</robot>
"""


def _robot(name: str, compiled: bool = True) -> Robot:
    """Return one of :data:`ROBOTS` with its frames' orientations.

    The joints outside the frames' chains are locked at the middle of their ranges (as
    ``reproduce`` builds it).
    """
    urdf, frames = ROBOTS[name]
    path = robot_path("hoap2") if urdf is None else erd(urdf)
    full = Robot.from_urdf(path, frames, compiled=compiled)
    keep = sorted(set().union(*(full.chain_joints(f) for f in frames)))
    return full.reduced(keep, full.middle()).with_orientations(frames)


def _postures(robot: Robot, count: int, seed: int) -> np.ndarray:
    """Random postures within the joint ranges (at most +-3 rad), array, shape (count, n)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(np.maximum(robot.lower, -3.0), np.minimum(robot.upper, 3.0),
                       size=(count, robot.n))


def _seen_from(robot: Robot, q: np.ndarray) -> Robot:
    """Return ``robot`` with each orientation seen from the frame's own rotation at ``q``.

    The rotation vectors near ``q`` are then far from the half turn, where log3 turns a
    rounding error of R into one a hundred times larger.
    """
    frames = robot.orientations
    base = robot.with_orientations(frames)
    return robot.with_orientations(
        frames, {f: pin.exp3(base.forward(q)[base.orientation_rows(f)]) for f in frames})


@needs_kernel
@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_kernel_gives_pinocchios_x_and_J(name: str) -> None:
    """x, J, the rotations and the angular rows agree with Pinocchio's to 1e-12."""
    robot, reference = _robot(name), _robot(name, compiled=False)
    assert robot.compiled and not reference.compiled
    model, data = robot.model, robot.model.createData()
    frames = [frame_id(model, f) for f in robot.end_effectors]
    E = len(frames)
    kernel = CompiledKinematics.of(model, frames, range(E))
    assert kernel is not None
    rng = np.random.default_rng(7)
    for q in _postures(robot, 20, seed=1):
        # the frames' rotations and angular Jacobians, through rotation vectors seen from a
        # posture about 0.2 rad a joint away
        near = np.clip(q + 0.2 * rng.standard_normal(robot.n), robot.lower, robot.upper)
        seen, seen_ref = _seen_from(robot, near), _seen_from(reference, near)
        x, J = seen.forward_and_jacobian(q)
        x_ref, J_ref = seen_ref.forward_and_jacobian(q)
        assert x.shape == x_ref.shape == (robot.m,) and J.shape == J_ref.shape == (robot.m, robot.n)
        assert x.dtype == J.dtype == np.float64
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(J, J_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(seen.forward(q), x_ref, rtol=0, atol=1e-12)
        # the kernel's own output: rotations and 6-row frame Jacobians, as Pinocchio's
        x, J, R = kernel.stack(q)
        pin.computeJointJacobians(model, data, q)
        for k, f in enumerate(frames):
            pin.updateFramePlacement(model, data, f)
            jac = pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)
            angular = slice(3 * (E + k), 3 * (E + k + 1))
            np.testing.assert_allclose(x[3 * k:3 * k + 3], data.oMf[f].translation, rtol=0, atol=1e-12)
            np.testing.assert_allclose(R[k], data.oMf[f].rotation, rtol=0, atol=1e-12)
            np.testing.assert_allclose(R[E + k], data.oMf[f].rotation, rtol=0, atol=1e-12)
            np.testing.assert_allclose(J[3 * k:3 * k + 3], jac[:3], rtol=0, atol=1e-12)
            np.testing.assert_allclose(J[angular], jac[3:], rtol=0, atol=1e-12)


def _random_chain(seed: int) -> pin.Model:
    """Return a chain of 12 joints of every aligned kind at random placements, and a frame."""
    rng = np.random.default_rng(seed)
    model, parent = pin.Model(), 0
    kinds = [pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ,
             pin.JointModelPX, pin.JointModelPY, pin.JointModelPZ]
    for k in range(12):
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), 0.2 * rng.normal(size=3))
        parent = model.addJoint(parent, kinds[k % 6](), placement, f"j{k}", np.ones(1),
                                np.ones(1), -2 * np.ones(1), 2 * np.ones(1))
    model.addFrame(pin.Frame("tip", parent, pin.SE3(pin.exp3(rng.normal(size=3)),
                                                    rng.normal(size=3)), pin.FrameType.OP_FRAME))
    return model


@needs_kernel
@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"),
                    reason="the sums of Pinocchio's x86-64 wheels")
@pytest.mark.parametrize("name", [*sorted(ROBOTS), "random chain"])
def test_on_coordinate_axes_the_kernel_is_pinocchio_to_the_last_bit(name: str) -> None:
    """On joints on coordinate axes x and J are Pinocchio's bit for bit, orientations too."""
    if name == "random chain":
        model = _random_chain(seed=8)
        robot = Robot(model, ["tip"], orientations=["tip"])
        reference = Robot(model, ["tip"], orientations=["tip"], compiled=False)
    else:
        robot, reference = _robot(name), _robot(name, compiled=False)
    assert robot.compiled
    q = _postures(robot, 50, seed=9)
    for q_b in q:
        for got, want in zip(robot.forward_and_jacobian(q_b), reference.forward_and_jacobian(q_b), strict=True):
            np.testing.assert_array_equal(got, want)
    for got, want in zip(robot.forward_and_jacobian_batch(q), reference.forward_and_jacobian_batch(q), strict=True):
        np.testing.assert_array_equal(got, want)


@needs_kernel
@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_kernels_J_is_the_derivative_of_its_own_x(name: str) -> None:
    """J equals central finite differences of the kernel's x, orientation rows included."""
    eps = 1e-6
    for q in _postures(_robot(name), 5, seed=2):
        robot = _seen_from(_robot(name), q)  # far from the half turn, where r flips
        J = robot.jacobian(q)
        numeric = np.column_stack([(robot.forward(q + eps * e) - robot.forward(q - eps * e))
                                   / (2 * eps) for e in np.eye(robot.n)])
        np.testing.assert_allclose(J, numeric, rtol=0, atol=1e-7)


@needs_kernel
@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_batch_is_the_single_call_row_by_row(name: str) -> None:
    """The batch call gives, bit for bit, the single call of each posture; B = 0 works."""
    robot = _robot(name)
    q = _postures(robot, 7, seed=3)
    x, J = robot.forward_and_jacobian_batch(q)
    assert x.shape == (7, robot.m) and J.shape == (7, robot.m, robot.n)
    for b in range(len(q)):
        x_b, J_b = robot.forward_and_jacobian(q[b])
        np.testing.assert_array_equal(x[b], x_b)
        np.testing.assert_array_equal(J[b], J_b)
    x0, J0 = robot.forward_and_jacobian_batch(np.empty((0, robot.n)))
    assert x0.shape == (0, robot.m) and J0.shape == (0, robot.m, robot.n)


@needs_kernel
def test_prismatic_unaligned_and_continuous_joints_match_pinocchio(tmp_path: Path) -> None:
    """Every supported joint kind of a URDF gives Pinocchio's x and J."""
    urdf = tmp_path / "mixed.urdf"
    urdf.write_text(MIXED_URDF)
    robot = _seen_from(Robot.from_urdf(urdf, ["tip"]).with_orientations(["tip"]), np.zeros(5))
    reference = _seen_from(Robot.from_urdf(urdf, ["tip"], compiled=False)
                           .with_orientations(["tip"]), np.zeros(5))
    kinds = [robot.model.joints[j].shortname() for j in range(1, robot.model.njoints)]
    assert {"JointModelPZ", "JointModelRevoluteUnaligned",
            "JointModelPrismaticUnaligned"} <= set(kinds) <= set(SUPPORTED_JOINTS)
    assert robot.compiled
    q = _postures(robot, 20, seed=4)
    x, J = robot.forward_and_jacobian_batch(q)
    for b in range(len(q)):
        x_ref, J_ref = reference.forward_and_jacobian(q[b])
        np.testing.assert_allclose(x[b], x_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(J[b], J_ref, rtol=0, atol=1e-12)


def _helical_robot() -> pin.Model:
    """Return a two-joint arm whose second joint is helical.

    A screw: one variable (nq = nv = 1), which the kernel does not express.
    """
    model = pin.Model()
    placement = pin.SE3(pin.rpy.rpyToMatrix(0.1, 0.2, 0.3), np.array([0.0, 0.0, 0.2]))
    j1 = model.addJoint(0, pin.JointModelRZ(), placement, "j1", np.ones(1), np.ones(1),
                        -np.ones(1), np.ones(1))
    j2 = model.addJoint(j1, pin.JointModelHZ(0.05), placement, "j2", np.ones(1), np.ones(1),
                        -np.ones(1), np.ones(1))
    model.addFrame(pin.Frame("tip", j2, pin.SE3(np.eye(3), np.array([0.1, 0.0, 0.0])),
                             pin.FrameType.OP_FRAME))
    return model


def test_a_joint_the_kernel_cannot_express_runs_through_pinocchio() -> None:
    """A helical joint, or an axis that is not a unit vector, runs through Pinocchio."""
    model = _helical_robot()
    assert chain_of(model, [model.getFrameId("tip")], []) is None
    robot = Robot(model, ["tip"], orientations=["tip"])
    reference = Robot(model, ["tip"], orientations=["tip"], compiled=False)
    assert not robot.compiled
    q = _postures(robot, 5, seed=5)
    for q_b in q:
        for got, want in zip(robot.forward_and_jacobian(q_b), reference.forward_and_jacobian(q_b), strict=True):
            np.testing.assert_array_equal(got, want)
    for got, want in zip(robot.forward_and_jacobian_batch(q), reference.forward_and_jacobian_batch(q), strict=True):
        np.testing.assert_array_equal(got, want)
    # the helical joint only moves frames after it: a frame before it is compiled
    model.addFrame(pin.Frame("elbow", 1, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    assert Robot(model, ["elbow"]).compiled == (kernels() is not None)
    # an unaligned axis that is not a unit vector: Pinocchio keeps it as given
    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelPrismaticUnaligned(np.array([0.0, 3.0, 4.0])),
                        pin.SE3.Identity(), "j1", np.ones(1), np.ones(1), -np.ones(1), np.ones(1))
    model.addFrame(pin.Frame("tip", j1, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    robot, reference = Robot(model, ["tip"]), Robot(model, ["tip"], compiled=False)
    assert not robot.compiled
    np.testing.assert_array_equal(robot.forward([0.1]), reference.forward([0.1]))


@needs_kernel
def test_switches_reduced_models_and_pickles_keep_the_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """``compiled`` survives reduction, orientations and pickling; no Numba means Pinocchio."""
    robot = _robot("panda")
    assert robot.reduced(robot.joint_names, robot.middle()).compiled
    copy = pickle.loads(pickle.dumps(robot))
    q = _postures(robot, 1, seed=6)[0]
    for got, want in zip(copy.forward_and_jacobian(q), robot.forward_and_jacobian(q), strict=True):
        np.testing.assert_array_equal(got, want)
    plain = _robot("panda", compiled=False)
    assert not plain.with_orientations([]).compiled
    assert not pickle.loads(pickle.dumps(plain)).compiled
    monkeypatch.setattr("oc_imitation.kinematics.compiled.kernels", lambda: None)  # no Numba
    assert not Robot(robot.model, robot.end_effectors).compiled


def test_a_posture_of_the_wrong_size_is_refused_as_pinocchio_refuses_it(hoap2: Robot) -> None:
    """The kernel never reads past q: a posture of the wrong size goes to Pinocchio."""
    with pytest.raises(ValueError):
        hoap2.forward_and_jacobian(np.zeros(hoap2.n + 1))
    with pytest.raises(ValueError):
        hoap2.forward(np.zeros(hoap2.n - 1))


def test_importing_the_kinematics_neither_imports_numba_nor_compiles() -> None:
    """Numba is imported (and the kernels compiled or loaded) on first use, not at import."""
    code = ("import sys, oc_imitation.kinematics, oc_imitation.kinematics.compiled; "
            "print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == "False"
    assert kernels() is kernels()  # compiled once per process
