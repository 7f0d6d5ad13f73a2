"""The step at the straight-arm singularity (issue 15's elbow chatter), against closed forms.

A two-link planar arm whose elbow limit is the straight arm (as the HOAP-2's, +1 deg), no
joint weight, a hand target beyond the reach: the closest the hand can come is
|target| - (L1 + L2), with the arm straight. Eq. 13's linearised step overshoots the reach's
maximum there (the elbow then alternates between its limit and about -0.2 rad, the hand
2.3 mm worse every other step); the line search of :func:`~oc_imitation.control.reproduce.
accept_steps` on the true step cost removes that.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from oc_imitation import reproduce
from oc_imitation.control import Desired, TaskWeights
from oc_imitation.control.backends import bounded_backends
from oc_imitation.control.reproduce import reproduce_batch
from oc_imitation.control.steps import (
    MODEL_AGREEMENT,
    StepModel,
    StepProblem,
    accept_steps,
    model_fall,
    step_cost,
)
from oc_imitation.kinematics import Robot
from oc_imitation.metric.cost import controller_weights
from tests.support import ROBOTS
from tests.support.planar import planar_chain

L1, L2 = 0.25, 0.30  # planar2_imitator.urdf's links [m]
ELBOW_STRAIGHT_LIMIT = 0.0175  # rad, the elbow's upper limit: the straight arm, +1 deg


@pytest.fixture(scope="module")
def straight_limited(tmp_path_factory) -> Robot:
    """planar2_imitator with its elbow's upper limit at the straight arm."""
    urdf = (ROBOTS / "planar2_imitator.urdf").read_text()
    old = 'lower="-2.7925" upper="2.7925"'
    assert urdf.count(old) == 1  # the elbow's limit
    path = tmp_path_factory.mktemp("straight") / "straight.urdf"
    path.write_text(urdf.replace(old, f'lower="-2.7925" upper="{ELBOW_STRAIGHT_LIMIT}"'))
    return Robot.from_urdf(path, ["hand"])


def _beyond_reach(distance: float, N: int = 60) -> tuple[Desired, TaskWeights, np.ndarray]:
    target = distance * np.array([np.cos(0.4), np.sin(0.4), 0.0])
    desired = Desired(np.tile([0.2, -0.6], (N, 1)), np.tile(target, (N, 1)))
    weights = TaskWeights(np.zeros(2), np.ones(3), np.full(2, 2 * np.pi), np.full(3, 1.1))
    return desired, weights, target


@pytest.mark.parametrize("backend", bounded_backends())
@pytest.mark.parametrize("distance", [0.56, 0.65])
def test_beyond_the_reach_the_arm_settles_straight_at_the_closed_form_distance(
        straight_limited, backend: str, distance: float) -> None:
    desired, weights, target = _beyond_reach(distance)
    rep = reproduce(straight_limited, desired, weights, backend=backend,
                    start=desired.theta_d[0])
    gap = np.linalg.norm(rep.x - target, axis=1)[-20:]
    floor = distance - (L1 + L2)
    np.testing.assert_allclose(gap, floor, atol=5e-5)  # every step, not every other one
    assert np.abs(rep.theta[-20:, 1]).max() < 0.02  # straight, no swing


def test_lockstep_takes_the_same_searched_steps(straight_limited) -> None:
    desired, weights, _ = _beyond_reach(0.58)
    single = reproduce(straight_limited, desired, weights, backend="daqp",
                       start=desired.theta_d[0])
    batch = reproduce_batch(straight_limited, Desired(desired.theta_d[None], desired.x_d[None]),
                            weights, backend="daqp", start=desired.theta_d[:1])[0]
    np.testing.assert_allclose(batch.theta, single.theta, atol=1e-9)


def _undamped(theta_dot: np.ndarray):
    """A DampedSolve that must not be called (every step is to be taken as it is)."""
    def solve(rows: np.ndarray, mu: np.ndarray) -> np.ndarray:
        raise AssertionError(f"rows {rows} damped with mu {mu}")
    return solve


def _eq12_damped(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                 W_x: np.ndarray):
    """The DampedSolve of unbounded steps, by Eq. 13 with mu I added to P, written out."""
    def solve(rows: np.ndarray, mu: np.ndarray) -> np.ndarray:
        out = []
        for b, m in zip(rows, mu):
            P = np.diag(W_theta + m) + J[b].T @ np.diag(W_x) @ J[b]
            out.append(-np.linalg.solve(P, J[b].T @ (W_x * d[b]) + W_theta * c[b]))
        return np.array(out)
    return solve


def test_a_step_the_linear_model_gets_wrong_is_damped_and_one_it_gets_right_is_not(
        straight_limited) -> None:
    robot = straight_limited
    theta = np.array([[0.4, ELBOW_STRAIGHT_LIMIT], [0.4, -0.6]])
    x, J = robot.forward_and_jacobian_batch(theta)
    target = 0.6 * np.array([[np.cos(0.4), np.sin(0.4), 0.0]] * 2)
    W_theta, W_x = np.zeros(2), np.ones(3)
    c, d = np.zeros((2, 2)), x - target
    solve = _eq12_damped(J, c, d, W_theta, W_x)
    # row 0: the straight arm's Eq. 13 step (the model's minimiser) overshoots a target beyond
    # the reach; row 1: a small step towards the target from a bent arm, which the model
    # predicts to first order
    step = np.vstack([solve(np.array([0]), np.array([1e-9]))[0], [0.0, 1e-3]])
    before = step_cost(theta, x, theta, target, W_theta, W_x)
    full = theta + step
    x_full = np.array([robot.forward(q) for q in full])
    true_fall = before - step_cost(full, x_full, theta, target, W_theta, W_x)
    predicted = model_fall(step, c, d, J, W_theta, W_x)
    assert true_fall[0] < MODEL_AGREEMENT * predicted[0]  # the premise
    assert true_fall[1] >= MODEL_AGREEMENT * predicted[1]
    # as the step after one the other way (row 0 turns back, row 1 goes on)
    previous = np.vstack([-step[0], step[1]])
    model = StepModel(robot.forward_and_jacobian_batch, np.add, solve)
    problem = StepProblem(theta, x, J, theta, target, W_theta, W_x, None)
    new, x_new, J_new, damping = accept_steps(model, problem, step, previous=previous)
    np.testing.assert_array_equal(new[1], theta[1] + step[1])  # untouched, bit for bit
    assert damping[1] == 0.0
    assert damping[0] > 0.0 and not np.allclose(new[0], full[0])
    # the damped step is one of the damped problem, and the true cost fell as predicted
    np.testing.assert_allclose(new[0] - theta[0], solve(np.array([0]), damping[:1])[0]
                               if damping[0] > 0 else step[0], rtol=0, atol=1e-12)
    after = step_cost(new, x_new, theta, target, W_theta, W_x)
    fall = before[0] - after[0]
    assert fall >= MODEL_AGREEMENT * model_fall(new[:1] - theta[:1], c[:1], d[:1], J[:1],
                                                W_theta, W_x)[0] > 0
    # the kinematics handed to the next step are those of the accepted postures
    x_ref, J_ref = robot.forward_and_jacobian_batch(new)
    np.testing.assert_allclose(x_new, x_ref, atol=1e-12)
    np.testing.assert_allclose(J_new, J_ref, atol=1e-12)
    # a first step (nothing to turn back on) that raises the true cost is halved instead
    assert true_fall[0] < 0  # the premise
    halved, x_halved, _, none = accept_steps(model, problem, step)
    assert none[0] == 0.0
    scale = (halved[0] - theta[0]) / step[0]
    assert 0 < scale[1] < 1 and np.log2(scale[1]) == pytest.approx(round(np.log2(scale[1])))
    assert step_cost(halved[:1], x_halved[:1], theta[:1], target[:1], W_theta, W_x)[0] <= before[0]


def test_steps_the_model_predicts_call_no_damped_solve(straight_limited) -> None:
    robot = straight_limited
    theta = np.array([[0.4, -0.6]])
    x, J = robot.forward_and_jacobian_batch(theta)
    step = np.array([[1e-4, -1e-4]])
    new, *_ = accept_steps(StepModel(robot.forward_and_jacobian_batch, np.add, _undamped(step)),
                           StepProblem(theta, x, J, theta, x + 0.01, np.zeros(2), np.ones(3),
                                       None), step)
    np.testing.assert_array_equal(new, theta + step)


def _free_middle_joints(tmp_path, N: int = 60) -> tuple[Robot, Desired, TaskWeights,
                                                        np.ndarray]:
    """Four 0.1 m links in a plane, a hand target 1 cm beyond the reach, the two middle joints
    free (weight 0) and the outer ones weighted towards a bent posture: a redundant arm
    stretched towards the target, as HOAP-2's on fondue with the pan moved 5 cm."""
    robot = planar_chain(tmp_path, n=4)
    target = 0.41 * np.array([np.cos(0.4), np.sin(0.4), 0.0])
    theta_d = np.tile(np.linspace(0.3, -0.3, 4), (N, 1))
    weights = TaskWeights(np.array([0.3, 0.0, 0.0, 0.3]), np.ones(3), np.full(4, 2 * np.pi),
                          np.full(3, 0.5))
    return robot, Desired(theta_d, np.tile(target, (N, 1))), weights, target


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_a_stretched_redundant_arm_with_free_joints_does_not_chatter(tmp_path,
                                                                     backend: str) -> None:
    """The arm settles at the minimum of the true cost (found independently by BFGS). Without
    the damping the free joints' steps reversed at every one of the last 29 steps, up to
    3e-3 rad (the Gauss-Newton step overshooting along the self-motion), and the cost stayed
    up to 7e-4 of itself above that minimum."""
    robot, desired, weights, target = _free_middle_joints(tmp_path)
    rep = reproduce(robot, desired, weights, backend=backend, start=desired.theta_d[0])
    W_theta = controller_weights(weights.w_theta, weights.rho_theta)
    W_x = controller_weights(weights.w_x, weights.rho_x)

    def cost(q: np.ndarray) -> float:
        e, f = q - desired.theta_d[0], robot.forward(q) - target
        return float(0.5 * (W_theta @ (e * e) + W_x @ (f * f)))

    best = minimize(cost, rep.theta[-1], method="BFGS", options={"gtol": 1e-12}).fun
    late = rep.theta[-30:]
    assert max(cost(q) for q in late) - best <= 1e-7 * best
    assert np.abs(np.diff(late, axis=0)).max() < 1e-4


def test_lockstep_takes_the_same_damped_steps(tmp_path) -> None:
    robot, desired, weights, _ = _free_middle_joints(tmp_path)
    single = reproduce(robot, desired, weights, backend="daqp", start=desired.theta_d[0])
    batch = reproduce_batch(robot, Desired(np.stack([desired.theta_d] * 2),
                                           np.stack([desired.x_d, desired.x_d - 0.05])), weights,
                            backend="daqp", start=desired.theta_d[:2])
    np.testing.assert_allclose(batch[0].theta, single.theta, atol=1e-8)
    other = reproduce(robot, Desired(desired.theta_d, desired.x_d - 0.05), weights,
                      backend="daqp", start=desired.theta_d[0])
    np.testing.assert_allclose(batch[1].theta, other.theta, atol=1e-8)
