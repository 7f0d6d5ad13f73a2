"""Reproduction (Sec. 2.4) on the planar arms of Figs. 1-2 and on the bimanual HOAP-2."""

from __future__ import annotations

import numpy as np
import pytest

from oc_imitation import SolverError, StepDataError, available_backends, reproduce
from oc_imitation.control import Desired, TaskWeights, backends
from oc_imitation.control.backends import ClosedFormSolver, bounded_backends
from oc_imitation.control.limits import JointLimits

RHO_THETA, RHO_X = np.full(2, 2 * np.pi), np.full(3, 1.1)


def _s_demonstration(demonstrator, N: int = 60) -> Desired:
    """The demonstrator's joints and the S-like hand path they draw (Fig. 1)."""
    s = np.linspace(0.0, 1.0, N)
    theta = np.column_stack([0.3 + 0.4 * np.sin(2 * np.pi * s), 1.2 + 0.6 * np.cos(2 * np.pi * s)])
    return Desired(theta, np.array([demonstrator.forward(q) for q in theta]))


def _planar_weights(w_theta: float, w_x: float) -> TaskWeights:
    return TaskWeights(np.full(2, w_theta), np.full(3, w_x), RHO_THETA, RHO_X)


def _hand_error(rep, desired: Desired, skip: int = 0) -> float:
    return float(np.linalg.norm(rep.x - desired.x_d, axis=1)[skip:].max())


@pytest.mark.parametrize("backend", available_backends())
def test_fig2_left_zero_hand_weight_replays_the_joint_trajectories(
        planar_demonstrator, planar_imitator, backend: str) -> None:
    desired = _s_demonstration(planar_demonstrator)
    rep = reproduce(planar_imitator, desired, _planar_weights(1.0, 0.0), backend=backend)
    np.testing.assert_allclose(rep.theta, desired.theta_d, atol=1e-8)
    # x is the imitator's forward kinematics of those joints, not the demonstrated path
    np.testing.assert_allclose(rep.x, [planar_imitator.forward(q) for q in rep.theta], atol=1e-12)
    assert _hand_error(rep, desired) > 0.02  # other link lengths draw another figure


@pytest.mark.parametrize("backend", available_backends())
def test_fig2_right_vanishing_joint_weight_follows_the_hand_path(
        planar_demonstrator, planar_imitator, backend: str) -> None:
    desired = _s_demonstration(planar_demonstrator)
    rep = reproduce(planar_imitator, desired, _planar_weights(1e-6, 1.0), backend=backend)
    assert _hand_error(rep, desired, skip=3) < 2e-3  # after converging from theta_d[0]
    assert np.abs(rep.theta - desired.theta_d).max() > 0.05  # by other joint angles
    assert rep.feasible


def test_fig2_intermediate_weights_trade_hand_path_for_joints(planar_demonstrator, planar_imitator) -> None:
    desired = _s_demonstration(planar_demonstrator)
    hand, joints = [], []
    for w_x in (0.0, 0.01, 0.1, 1.0):
        rep = reproduce(planar_imitator, desired, _planar_weights(1.0 - 0.99 * w_x, w_x))
        hand.append(_hand_error(rep, desired, skip=5))
        joints.append(float(np.abs(rep.theta - desired.theta_d)[5:].max()))
    assert hand == sorted(hand, reverse=True) and joints == sorted(joints)


def test_qp_backends_agree_when_the_velocity_limits_bind(planar_demonstrator, planar_imitator) -> None:
    desired = _s_demonstration(planar_demonstrator, N=25)
    weights = _planar_weights(1e-3, 1.0)
    dt = 1 / 60  # 25 steps at 60 Hz: a full S faster than 3 rad/s allows
    reps = {b: reproduce(planar_imitator, desired, weights, backend=b, dt=dt) for b in bounded_backends()}
    reference = reps["daqp"].theta
    steps = np.abs(np.diff(reference, axis=0))
    assert np.sum(np.isclose(steps, planar_imitator.velocity_limit * dt, rtol=1e-9)) > 5  # active
    assert np.all(steps <= planar_imitator.velocity_limit * dt + 1e-9)
    for backend, rep in reps.items():
        np.testing.assert_allclose(rep.theta, reference, atol=1e-6, err_msg=backend)


@pytest.mark.parametrize("backend", available_backends())
def test_targets_beyond_the_joint_limits_are_not_followed_past_them(planar_imitator, backend: str) -> None:
    N = 40
    theta_d = np.column_stack([np.linspace(0.0, 4.0, N), np.linspace(0.0, -3.5, N)])
    desired = Desired(theta_d, np.array([planar_imitator.forward(q) for q in theta_d]))
    rep = reproduce(planar_imitator, desired, _planar_weights(1.0, 0.0), backend=backend)
    assert rep.joint_limit_violation == 0.0
    np.testing.assert_allclose(rep.theta[-1], [planar_imitator.upper[0], planar_imitator.lower[1]], atol=1e-6)
    unlimited = reproduce(planar_imitator, desired, _planar_weights(1.0, 0.0), limits=False)
    assert unlimited.joint_limit_violation > 0.5


@pytest.mark.parametrize("backend", available_backends())
def test_a_start_outside_the_limits_is_reported_and_brought_back(
        planar_demonstrator, planar_imitator, backend: str) -> None:
    desired = _s_demonstration(planar_demonstrator)
    start = desired.theta_d[0] + np.array([0.0, 2.0])  # elbow 0.4 rad past its 2.79 limit
    excursion = start[1] - planar_imitator.upper[1]
    rep = reproduce(planar_imitator, desired, _planar_weights(1.0, 0.1), backend=backend, start=start)
    assert rep.start_outside == pytest.approx(excursion)
    v_dt = planar_imitator.velocity_limit[1] / 15
    k = int(np.ceil(excursion / v_dt))
    # back at full speed, never further out, inside from then on
    np.testing.assert_allclose(np.diff(rep.theta[:k, 1]), -v_dt, rtol=1e-9)
    assert np.all(rep.theta[k:, 1] <= planar_imitator.upper[1] + 1e-9)
    assert rep.joint_limit_violation == pytest.approx(excursion)


def test_bimanual_hoap2_follows_both_hands_in_one_qp(hoap2) -> None:
    N = 40
    s = np.linspace(0.0, 1.0, N)[:, None]
    stand = np.zeros(8)
    for name, value in {"r_sfe": 1.2, "r_saa": -0.3, "r_eb": -0.6,
                        "l_sfe": 1.2, "l_saa": 0.3, "l_eb": -0.6}.items():
        stand[hoap2.joint_index(name)] = value
    sweep = np.zeros(8)
    sweep[[hoap2.joint_index("r_sfe"), hoap2.joint_index("l_sfe")]] = [-0.5, -0.3]
    sweep[[hoap2.joint_index("r_eb"), hoap2.joint_index("l_eb")]] = [-0.5, -0.7]
    theta_true = stand + np.sin(np.pi * s) * sweep
    x_d = np.array([hoap2.forward(q) for q in theta_true])
    theta_d = np.tile(stand, (N, 1))  # joint targets that disagree with the hands
    weights = TaskWeights(np.full(8, 1e-4), np.ones(6), np.full(8, 3.0), np.full(6, 0.4))
    for backend in ("closed-form", "daqp"):
        rep = reproduce(hoap2, Desired(theta_d, x_d), weights, backend=backend, start=stand)
        errors = np.linalg.norm((rep.x - x_d).reshape(N, 2, 3), axis=2)
        assert errors.max() < 2e-3, backend  # both hands, every step
        assert rep.feasible and rep.joint_limit_violation <= 1e-9


def test_reported_cost_stays_in_unit_interval_and_unreachable_targets_are_infeasible(
        planar_demonstrator, planar_imitator) -> None:
    desired = _s_demonstration(planar_demonstrator)
    far = Desired(desired.theta_d, desired.x_d * 3.0)  # up to 1.6 m from a 0.55 m arm
    rep = reproduce(planar_imitator, far, _planar_weights(0.2, 1.0), backend="daqp")
    assert not rep.feasible
    assert np.all((rep.H_steps >= 0) & (rep.H_steps <= 1)) and 0 <= rep.H <= 1
    near = reproduce(planar_imitator, desired, _planar_weights(0.2, 1.0), backend="daqp")
    assert near.feasible and near.H < rep.H
    # a hand coordinate with an insignificant weight does not need reaching
    lenient = reproduce(planar_imitator, far, _planar_weights(1.0, 1e-3), backend="daqp")
    assert lenient.feasible


class FailingSolver(ClosedFormSolver):
    """Eq. 13 that fails at its 7th call, as a QP solver might mid-way through a task."""

    calls = 0

    def _solve(self, step):
        FailingSolver.calls += 1
        if FailingSolver.calls == 7:
            raise SolverError(self.name, "iteration limit")
        return step.theta_dot


def test_solver_failure_names_the_step(planar_demonstrator, planar_imitator, monkeypatch) -> None:
    monkeypatch.setitem(backends._REGISTRY, "failing", (__name__, "FailingSolver"))
    with pytest.raises(SolverError, match="'failing' failed at step 7: iteration limit") as info:
        reproduce(planar_imitator, _s_demonstration(planar_demonstrator), _planar_weights(1.0, 1.0),
                  backend="failing", limits=False)
    assert info.value.step == 7


def test_non_finite_targets_are_refused_before_the_first_step(planar_demonstrator, planar_imitator) -> None:
    desired = _s_demonstration(planar_demonstrator)
    theta_d = desired.theta_d.copy()
    theta_d[7, 1] = np.nan
    for backend in ("closed-form", "daqp"):
        with pytest.raises(StepDataError, match="^desired: theta_d has NaN or inf at sample 7$"):
            reproduce(planar_imitator, Desired(theta_d, desired.x_d), _planar_weights(1.0, 1.0),
                      backend=backend)
    with pytest.raises(StepDataError, match="weights.w_x: must be finite and >= 0"):
        reproduce(planar_imitator, desired, _planar_weights(1.0, -1.0))
    with pytest.raises(StepDataError, match="overflows"):
        reproduce(planar_imitator, desired, _planar_weights(1.0, 1.0)._replace(rho_x=np.full(3, 1e-170)))


def test_a_single_sample_is_its_own_reproduction_and_shapes_are_checked(
        planar_demonstrator, planar_imitator, hoap2) -> None:
    desired = _s_demonstration(planar_demonstrator)
    one = Desired(desired.theta_d[:1], desired.x_d[:1])
    rep = reproduce(planar_imitator, one, _planar_weights(1.0, 1.0))
    np.testing.assert_array_equal(rep.theta, one.theta_d)
    np.testing.assert_allclose(rep.x[0], planar_imitator.forward(one.theta_d[0]))
    assert rep.feasible and np.isfinite(rep.H)
    with pytest.raises(ValueError, match="x_d"):
        reproduce(hoap2, desired, _planar_weights(1.0, 1.0))
    with pytest.raises(ValueError, match="start"):
        reproduce(planar_imitator, desired, _planar_weights(1.0, 1.0), start=np.zeros(3))


def test_a_step_onto_a_limit_is_not_left_past_it_by_rounding() -> None:
    """(upper - theta) + theta can exceed upper by an ulp; summary.json reported 4e-16 rad of
    joint-limit violation for reproductions that only touched a limit."""
    rng = np.random.default_rng(0)
    theta = rng.uniform(-2.0, 1.0, 1000)
    upper = rng.uniform(1.0, 2.0, 1000)
    naive = theta + (upper - theta)
    assert np.any(naive > upper)  # the rounding this guards against does happen
    limits = JointLimits(upper - 5.0, upper, np.full(1000, np.inf), 0.1)
    step = limits.bounds(theta).upper  # the largest step the bounds allow: onto the limit
    np.testing.assert_array_equal(np.maximum(limits.advance(theta, step) - upper, 0.0), 0.0)
    # a joint outside its range comes back at its velocity limit, not into the range at once
    slow = JointLimits(upper - 5.0, upper, np.full(1000, 1.0), 0.1)  # 0.1 rad a step
    outside = upper + 0.5
    step = slow.bounds(outside)
    np.testing.assert_allclose(step.lower, -0.1)
    np.testing.assert_allclose(slow.advance(outside, step.lower), outside - 0.1, atol=1e-12)


@pytest.mark.parametrize("backend", ["closed-form", "daqp"])
def test_a_target_start_past_a_limit_starts_at_the_limit(planar_imitator, backend: str) -> None:
    """theta_d(0) from demonstrations held at a limit (their mean rounds 4e-16 past it), or
    from another body: the robot starts at its nearest posture, nothing is reported."""
    N = 20
    theta_d = np.tile([planar_imitator.upper[0] + 1e-15, 0.3], (N, 1))
    theta_d[:, 1] = np.linspace(0.3, 0.6, N)
    desired = Desired(theta_d, np.array([planar_imitator.forward(q) for q in theta_d]))
    rep = reproduce(planar_imitator, desired, _planar_weights(1.0, 0.0), backend=backend)
    assert rep.theta[0, 0] == planar_imitator.upper[0]
    assert rep.start_outside == 0.0 and rep.joint_limit_violation == 0.0
    free = reproduce(planar_imitator, desired, _planar_weights(1.0, 0.0), limits=False)
    assert free.theta[0, 0] == theta_d[0, 0]  # without limits the start is the target



def _per_step(weights: TaskWeights, N: int) -> TaskWeights:
    """The same weights written as W(t), one identical row per desired sample."""
    return weights._replace(w_theta=np.tile(weights.w_theta, (N, 1)),
                            w_x=np.tile(weights.w_x, (N, 1)))


@pytest.mark.parametrize("backend", available_backends())
def test_per_step_weights_equal_to_the_constant_ones_give_the_same_reproduction(
        planar_demonstrator, planar_imitator,
        backend: str) -> None:
    desired = _s_demonstration(planar_demonstrator, 30)
    constant = _planar_weights(0.3, 1.0)
    a = reproduce(planar_imitator, desired, constant, backend=backend)
    b = reproduce(planar_imitator, desired, _per_step(constant, 30), backend=backend)
    for field in ("theta", "x", "H_steps"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert (a.H, a.feasible) == (b.H, b.feasible)


@pytest.mark.parametrize("backend", ["closed-form", "daqp"])
def test_a_hand_weight_switched_off_mid_way_changes_only_the_later_steps(
        planar_demonstrator, planar_imitator, backend: str) -> None:
    N, k = 60, 30
    desired = _s_demonstration(planar_demonstrator, N)
    constant = _planar_weights(1e-3, 1.0)
    switched = _per_step(constant, N)
    switched.w_x[k:] = 0.0  # from sample k on, only the joints matter
    switched.w_theta[k:] = 1.0
    a = reproduce(planar_imitator, desired, constant, backend=backend)
    b = reproduce(planar_imitator, desired, switched, backend=backend)
    np.testing.assert_array_equal(a.theta[:k], b.theta[:k])
    np.testing.assert_array_equal(a.H_steps[:k], b.H_steps[:k])
    assert np.abs(a.theta[k] - b.theta[k]).max() > 1e-3
    # after the switch the imitator replays the demonstrator's joints (Fig. 2 left) ...
    np.testing.assert_allclose(b.theta[k + 5:], desired.theta_d[k + 5:], atol=1e-3)
    # ... and the hand path it gave up no longer counts: H and feasibility use row t
    assert _hand_error(b, desired, skip=k + 5) > 0.02
    assert b.H_steps[k + 5:].max() < 1e-6 and b.feasible


def test_per_step_weights_of_the_wrong_length_are_refused(planar_demonstrator, planar_imitator) -> None:
    desired = _s_demonstration(planar_demonstrator, 30)
    with pytest.raises(StepDataError, match=r"^weights.w_x: has shape \(29, 3\)"):
        reproduce(planar_imitator, desired, _planar_weights(0.3, 1.0)._replace(w_x=np.ones((29, 3))))
