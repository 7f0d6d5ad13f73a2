"""Robots from URDF: Jacobians against central finite differences, planar arms in closed form."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from oc_imitation import Robot
from oc_imitation.kinematics.robot import CONTINUOUS_RANGE, continuous_joint_limits
from tests.support import ROBOTS
from tests.support.robots import PANDA, erd


def _leaf_links(urdf: Path) -> list[str]:
    """Links that are no joint's parent: the end effectors of a serial or branched arm."""
    root = ET.parse(urdf).getroot()
    parents = {j.find("parent").get("link") for j in root.iter("joint")}
    children = {j.find("child").get("link") for j in root.iter("joint")}
    return sorted(children - parents)


def _random_configurations(robot: Robot, rng: np.random.Generator, k: int) -> np.ndarray:
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return rng.uniform(lo, hi, size=(k, robot.n))


def _assert_jacobian_matches_finite_differences(robot: Robot, seed: int) -> None:
    h = 1e-6
    for q in _random_configurations(robot, np.random.default_rng(seed), 5):
        x, J = robot.forward_and_jacobian(q)
        np.testing.assert_allclose(x, robot.forward(q), atol=1e-14)
        np.testing.assert_allclose(J, robot.jacobian(q), atol=1e-14)
        fd = np.column_stack([(robot.forward(q + h * e) - robot.forward(q - h * e)) / (2 * h)
                              for e in np.eye(robot.n)])
        np.testing.assert_allclose(J, fd, atol=1e-8)


@pytest.mark.parametrize("urdf", sorted(ROBOTS.glob("*.urdf")), ids=lambda p: p.stem)
def test_jacobian_matches_finite_differences_on_shipped_robots(urdf: Path) -> None:
    robot = Robot.from_urdf(urdf, _leaf_links(urdf))
    assert robot.m == 3 * len(_leaf_links(urdf))
    _assert_jacobian_matches_finite_differences(robot, seed=len(urdf.stem))


def test_jacobian_matches_finite_differences_on_a_7dof_panda() -> None:
    urdf = erd(PANDA)
    robot = Robot.from_urdf(urdf, ["panda_hand_tcp", "panda_leftfinger"])
    assert sum(name.startswith("panda_joint") for name in robot.joint_names) == 7
    _assert_jacobian_matches_finite_differences(robot, seed=7)


@pytest.mark.parametrize("name, L1, L2", [("planar2_demonstrator", 0.30, 0.25),
                                          ("planar2_imitator", 0.25, 0.30)])
def test_planar_arms_follow_the_two_link_formula(name: str, L1: float, L2: float) -> None:
    robot = Robot.from_urdf(ROBOTS / f"{name}.urdf", ["hand"])
    assert robot.n == 2 and np.all(np.isfinite(robot.velocity_limit))
    for q in _random_configurations(robot, np.random.default_rng(1), 10):
        expected = [L1 * np.cos(q[0]) + L2 * np.cos(q[0] + q[1]),
                    L1 * np.sin(q[0]) + L2 * np.sin(q[0] + q[1]), 0.0]
        np.testing.assert_allclose(robot.forward(q), expected, atol=1e-12)


def test_planar_arms_differ_in_embodiment_but_share_reach() -> None:
    demonstrator = Robot.from_urdf(ROBOTS / "planar2_demonstrator.urdf", ["hand"])
    imitator = Robot.from_urdf(ROBOTS / "planar2_imitator.urdf", ["hand"])
    q = np.array([0.4, 1.1])
    assert np.linalg.norm(demonstrator.forward(q) - imitator.forward(q)) > 0.01
    straight = np.zeros(2)
    assert np.linalg.norm(demonstrator.forward(straight)) == pytest.approx(0.55)
    assert np.linalg.norm(imitator.forward(straight)) == pytest.approx(0.55)


_TWO_CONTINUOUS = """<robot name="two"><link name="base"/><link name="upper"/><link name="hand"/>
<joint name="shoulder" type="continuous"><parent link="base"/><child link="upper"/>
  <axis xyz="0 0 1"/></joint>
<joint name="elbow" type="continuous"><parent link="upper"/><child link="hand"/>
  <origin xyz="0.3 0 0.05" rpy="0.3 0 0"/><axis xyz="0 1 1"/>
  <limit lower="-6.28" upper="6.28" effort="1" velocity="2"/></joint>
<link name="tip"/><joint name="tool" type="fixed"><parent link="hand"/><child link="tip"/>
  <origin xyz="0.25 0 0"/></joint></robot>"""


def test_continuous_joints_become_revolute_with_the_same_kinematics(tmp_path) -> None:
    """A continuous joint (Pinocchio: cos and sin of its angle) is one angle within the
    URDF's own <limit lower upper>, else [-pi, pi]; the tip's position and Jacobian are
    those of Pinocchio's own continuous model at (cos q, sin q), and the velocity limit is
    kept (none given: 0, which the controller reads as no limit)."""
    import pinocchio as pin
    urdf = tmp_path / "two.urdf"
    urdf.write_text(_TWO_CONTINUOUS)
    robot = Robot.from_urdf(urdf, ["tip"])
    assert robot.joint_names == ["shoulder", "elbow"]
    np.testing.assert_allclose(robot.lower, [CONTINUOUS_RANGE[0], -6.28])
    np.testing.assert_allclose(robot.upper, [CONTINUOUS_RANGE[1], 6.28])
    np.testing.assert_allclose(robot.velocity_limit, [0.0, 2.0])
    assert continuous_joint_limits(urdf) == {"shoulder": CONTINUOUS_RANGE,
                                             "elbow": (-6.28, 6.28)}
    own = pin.buildModelFromUrdf(str(urdf))
    assert own.nq == 4 and own.nv == 2
    data, tip = own.createData(), own.getFrameId("tip")
    for q in np.random.default_rng(3).uniform(-6.0, 6.0, size=(8, 2)):
        c = np.concatenate([[np.cos(a), np.sin(a)] for a in q])
        pin.computeJointJacobians(own, data, c)
        pin.framesForwardKinematics(own, data, c)
        J = pin.getFrameJacobian(own, data, tip, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        np.testing.assert_allclose(robot.forward(q), data.oMf[tip].translation, atol=1e-12)
        np.testing.assert_allclose(robot.jacobian(q), J, atol=1e-12)
    _assert_jacobian_matches_finite_differences(robot, seed=5)


def test_a_one_joint_chain_has_an_n_by_1_jacobian(tmp_path) -> None:
    """Pinocchio returns the 6 x 1 frame Jacobian of a one-joint model as a vector; the
    robot's J is still (3, 1), and equal to central finite differences."""
    urdf = tmp_path / "one.urdf"
    urdf.write_text("""<robot name="one"><link name="base"/><link name="arm"/><link name="tip"/>
<joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 1 1"/>
  <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
<joint name="tool" type="fixed"><parent link="arm"/><child link="tip"/>
  <origin xyz="0.2 0.1 0"/></joint></robot>""")
    robot = Robot.from_urdf(urdf, ["tip"])
    assert robot.jacobian(np.array([0.3])).shape == (3, 1)
    assert robot.forward_and_jacobian_batch(np.array([[0.3], [0.5]]))[1].shape == (2, 3, 1)
    _assert_jacobian_matches_finite_differences(robot, seed=2)
