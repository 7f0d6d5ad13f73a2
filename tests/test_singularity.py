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

from oc_imitation import reproduce
from oc_imitation.control import Desired, TaskWeights
from oc_imitation.control.backends import bounded_backends
from oc_imitation.control.batched import reproduce_batch
from oc_imitation.control.reproduce import accept_steps, step_cost
from oc_imitation.kinematics import Robot
from tests.support import ROBOTS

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
    batch = reproduce_batch(straight_limited, desired.theta_d[None], desired.x_d[None], weights,
                            backend="daqp", start=desired.theta_d[:1])[0]
    np.testing.assert_allclose(batch.theta, single.theta, atol=1e-9)


def test_a_step_that_raises_the_true_cost_is_shortened_and_one_that_lowers_it_is_not(
        straight_limited) -> None:
    robot = straight_limited
    theta = np.array([[0.4, ELBOW_STRAIGHT_LIMIT], [0.4, -0.6]])
    x = np.array([robot.forward(q) for q in theta])
    target = 0.6 * np.array([[np.cos(0.4), np.sin(0.4), 0.0]] * 2)
    W_theta, W_x = np.zeros(2), np.ones(3)
    # row 0: bending a straight arm away from a target beyond the reach raises the cost;
    # row 1: unbending towards it lowers it
    step = np.array([[0.0, -0.3], [0.0, 0.3]])
    new, x_new, _ = accept_steps(robot.forward_and_jacobian_batch, np.add, theta, x, step,
                                 theta, target, W_theta, W_x)
    before = step_cost(theta, x, theta, target, W_theta, W_x)
    after = step_cost(new, np.array([robot.forward(q) for q in new]), theta, target, W_theta, W_x)
    full = theta[0] + step[0]
    assert step_cost(full[None], robot.forward(full)[None], theta[:1], target[:1], W_theta,
                     W_x)[0] > before[0]  # the premise
    assert after[0] <= before[0] and 0 < abs(new[0, 1] - theta[0, 1]) < 0.3
    np.testing.assert_array_equal(new[1], theta[1] + step[1])
    # the kinematics handed to the next step are those of the accepted postures
    np.testing.assert_allclose(x_new, np.array([robot.forward(q) for q in new]), atol=1e-12)
