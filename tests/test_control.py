"""The per-step controller: every backend solves the same problem (Eq. 8 s.t. Eq. 7)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from hypothesis import given, settings
from hypothesis import strategies as st

from oc_imitation import BackendError, Robot, SolverError, StepDataError, available_backends, solve_step
from oc_imitation.control.backends import StepSolver, bounded_backends, make_solver
from oc_imitation.control.lagrange import (
    OK,
    SHAPES,
    compiled_eq13,
    eq13_step,
    quadratic_form,
    solve_closed_form,
)
from oc_imitation.control.limits import limit_excursion, limit_excursions, step_bounds
from oc_imitation.metric.cost import controller_weights, normalised_cost
from tests.support.qp import kkt_residual

QP_BACKENDS = bounded_backends()


def _step_problem(rng: np.random.Generator, robot: Robot):
    """A step on the real HOAP-2 kinematics with range-normalised weights (metric/cost.py)."""
    q = rng.uniform(robot.lower, robot.upper)
    x, J = robot.forward_and_jacobian(q)
    c = rng.normal(scale=0.2, size=robot.n)
    d = rng.normal(scale=0.05, size=robot.m)
    W_theta = controller_weights(rng.uniform(0, 1, robot.n), np.full(robot.n, 3.0))
    W_x = controller_weights(rng.uniform(0, 1, robot.m), np.full(robot.m, 0.4))
    return q, J, c, d, W_theta, W_x


def _reference_bounded(J, c, d, W_theta, W_x, lower, upper) -> np.ndarray:
    """Independent bounded solution: the QP as a bounded least-squares problem (BVLS).

    With P = L L^T, 1/2 z^T P z + g^T z = 1/2 ||L^T z + L^-1 g||^2 + const.
    """
    P, g = quadratic_form(J, c, d, W_theta, W_x)
    L = np.linalg.cholesky(P)
    b = -scipy.linalg.solve_triangular(L, g, lower=True)
    return scipy.optimize.lsq_linear(L.T, b, bounds=(lower, upper), method="bvls",
                                     tol=1e-14).x


def test_the_expected_backends_are_installed() -> None:
    assert available_backends()[0] == "closed-form"
    assert {"casadi", "osqp", "daqp", "proxqp"} <= set(available_backends())


@pytest.mark.parametrize("backend", available_backends())
def test_every_backend_equals_the_closed_form_without_bounds(hoap2, backend: str) -> None:
    rng = np.random.default_rng(3)
    solver = make_solver(backend, hoap2.n, hoap2.m)
    for _ in range(20):
        _, J, c, d, W_theta, W_x = _step_problem(rng, hoap2)
        # Eq. 13 written out, with an explicit inverse as printed
        P = np.diag(W_theta) + J.T @ np.diag(W_x) @ J + 1e-9 * np.eye(hoap2.n)
        expected = -np.linalg.inv(P) @ (J.T @ (W_x * d) + W_theta * c)
        np.testing.assert_allclose(solver.solve(J, c, d, W_theta, W_x).theta_dot, expected,
                                   atol=1e-6)


@pytest.mark.parametrize("backend", QP_BACKENDS)
def test_inactive_bounds_leave_the_closed_form_solution(hoap2, backend: str) -> None:
    rng = np.random.default_rng(4)
    solver = make_solver(backend, hoap2.n, hoap2.m)
    for _ in range(10):
        _, J, c, d, W_theta, W_x = _step_problem(rng, hoap2)
        free = solve_closed_form(J, c, d, W_theta, W_x)
        slack = np.abs(free) + 1.0
        result = solver.solve(J, c, d, W_theta, W_x, -slack, slack)
        np.testing.assert_allclose(result.theta_dot, free, atol=1e-6)
        assert not result.bounds_active


@pytest.mark.parametrize("backend", QP_BACKENDS)
def test_active_bounds_agree_with_an_independent_solution_and_hold(hoap2, backend: str) -> None:
    rng = np.random.default_rng(5)
    solver = make_solver(backend, hoap2.n, hoap2.m)
    n_active = 0
    for _ in range(20):
        _, J, c, d, W_theta, W_x = _step_problem(rng, hoap2)
        free = solve_closed_form(J, c, d, W_theta, W_x)
        # Bounds that cut the free solution in half on every joint: many are active.
        lower, upper = -0.5 * np.abs(free), 0.5 * np.abs(free) + 1e-3
        result = solver.solve(J, c, d, W_theta, W_x, lower, upper)
        z = result.theta_dot
        reference = _reference_bounded(J, c, d, W_theta, W_x, lower, upper)
        np.testing.assert_allclose(z, reference, atol=1e-6)
        assert kkt_residual(J, c, d, W_theta, W_x, lower, upper, z) < 1e-6
        assert np.all(z >= lower - 1e-9) and np.all(z <= upper + 1e-9)
        active = int(np.sum(np.isclose(z, lower) | np.isclose(z, upper)))
        assert result.bounds_active == (active > 0)
        n_active += active
    assert n_active > 20  # the test did exercise active bounds


def test_the_final_rounding_is_clipped_into_the_bounds() -> None:
    class Overshooting(StepSolver):
        def _solve(self, step):
            return step.upper + 1e-7  # a solver stopping just past its bound (pink #163)

    solver = Overshooting("overshooting", 2, 3)
    upper = np.array([0.1, 0.2])
    # c pulls both joints to +1, past the upper bounds
    result = solver.solve(np.zeros((3, 2)), -np.ones(2), np.zeros(3), np.ones(2), np.ones(3),
                          -upper, upper)
    np.testing.assert_array_equal(result.theta_dot, upper)
    assert result.bounds_active


def test_a_solver_returning_none_raises_instead() -> None:
    class Silent(StepSolver):
        def _solve(self, step):
            return None  # as a QP solver may (mink #13)

    with pytest.raises(SolverError, match="silent"):
        Silent("silent", 2, 3).solve(np.zeros((3, 2)), np.zeros(2), np.zeros(3), np.ones(2),
                                     np.ones(3))


@pytest.mark.parametrize("backend, bounded", [(b, False) for b in available_backends()]
                         + [(b, True) for b in QP_BACKENDS])
@pytest.mark.parametrize("where", ["J", "c"])
def test_non_finite_data_raise_a_step_data_error_never_none(backend: str, bounded: bool,
                                                            where: str) -> None:
    solver = make_solver(backend, 2, 3)
    J, c = np.ones((3, 2)), np.zeros(2)
    {"J": J, "c": c}[where][0] = np.nan
    bounds = (-np.ones(2), np.ones(2)) if bounded else ()
    with pytest.raises(StepDataError, match=f"^{where}: NaN or inf"):
        solver.solve(J, c, np.zeros(3), np.ones(2), np.ones(3), *bounds)
    # and the solver still works afterwards (no warm start from a failed iterate)
    J = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    z = solver.solve(J, np.zeros(2), np.array([1.0, 0, 0]), np.ones(2), np.ones(3), *bounds)
    np.testing.assert_allclose(z.theta_dot, [-0.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(solver.solve(J, np.zeros(2), np.array([1.0, 0, 0]), np.ones(2),
                                            np.ones(3)).theta_dot, [-0.5, 0.0], atol=1e-6)


def test_closed_form_refuses_bounds_and_names_the_backends_that_take_them() -> None:
    with pytest.raises(BackendError, match="osqp"):
        solve_step(np.eye(2), np.zeros(2), np.zeros(2), np.ones(2), np.ones(2),
                   lower=-np.ones(2), upper=np.ones(2))


def test_unknown_backend_names_the_available_ones() -> None:
    with pytest.raises(BackendError) as info:
        solve_step(np.eye(2), np.zeros(2), np.zeros(2), np.ones(2), np.ones(2), backend="gurobi")
    for name in available_backends():
        assert name in str(info.value)


def test_eq13_is_the_solution_of_the_casadi_equality_constrained_form(hoap2) -> None:
    """Eqs. 9-11 in (theta_dot, x_dot, lambda) reduce to Eq. 12, hence Eq. 13."""
    if "casadi" not in available_backends():
        pytest.skip("casadi is not installed")
    rng = np.random.default_rng(6)
    solver = make_solver("casadi", hoap2.n, hoap2.m)
    for _ in range(10):
        _, J, c, d, W_theta, W_x = _step_problem(rng, hoap2)
        theta_dot, x_dot, lam = solver.kkt(J, c, d, W_theta, W_x)
        np.testing.assert_allclose(x_dot, J @ theta_dot, atol=1e-12)           # Eq. 11 = Eq. 7
        np.testing.assert_allclose(lam, -W_x * (x_dot + d), atol=1e-10)        # dL/dx_dot = 0
        eq12 = W_theta * (theta_dot + c) + J.T @ (W_x * (J @ theta_dot + d)) + 1e-9 * theta_dot
        np.testing.assert_allclose(eq12, 0.0, atol=1e-10)                      # Eq. 12
        np.testing.assert_allclose(theta_dot, solve_closed_form(J, c, d, W_theta, W_x),
                                   atol=1e-10)                                 # Eq. 13


def _compiled_kernel():
    pytest.importorskip("numba")
    kernel = compiled_eq13()
    if kernel is None:
        pytest.skip("the compiled kernel is disabled (OC_IMITATION_NUMBA=0)")
    return kernel


@pytest.mark.parametrize("m, n", [(6, 8), (3, 4), (2, 2), (9, 5), (1, 7)])
def test_the_compiled_eq13_equals_the_lapack_cholesky_path(m: int, n: int) -> None:
    kernel = _compiled_kernel()
    rng = np.random.default_rng(m * 10 + n)
    free = np.full(n, np.inf)
    for k in range(20):
        J = rng.normal(size=(m, n))
        if k % 2:  # a Fortran-ordered J takes the other compiled signature
            J = np.asfortranarray(J)
        c, d = rng.normal(size=n), rng.normal(size=m)
        W_theta = rng.uniform(0.1, 5, n)
        W_x = rng.uniform(0, 50, m)
        expected, status = eq13_step(J, c, d, W_theta, W_x, 1e-9, -free, free)
        got, compiled_status = kernel(J, c, d, W_theta, W_x, 1e-9, -free, free)
        assert status == compiled_status == OK
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())
        # zero joint weights make P nearly singular (only the damping): Eq. 12 still holds
        W_zero = np.where(rng.random(n) < 0.3, 0.0, W_theta)
        z, _ = kernel(J, c, d, W_zero, W_x, 1e-9, -free, free)
        P, g = quadratic_form(J, c, d, W_zero, W_x)
        assert np.abs(P @ z + g).max() <= 1e-8 * (1 + np.abs(g).max() + np.abs(P).max())
        # and both through a solver, with and without the kernel
        for compiled in (True, False):
            solver = make_solver("closed-form", n, m, compiled=compiled)
            assert solver.compiled == compiled
            np.testing.assert_allclose(solver.solve(J, c, d, W_theta, W_x).theta_dot, expected,
                                       rtol=1e-9, atol=1e-12 * np.abs(expected).max())


def test_the_compiled_eq13_applies_the_same_rules_as_the_numpy_path(hoap2) -> None:
    kernel = _compiled_kernel()
    _, J, c, d, W_theta, W_x = _step_problem(np.random.default_rng(8), hoap2)
    lower, upper = -np.ones(8), np.ones(8)
    nan = np.array(np.nan)
    cases = [(J, c[:-1], d, W_theta, W_x, lower, upper), (J, c, d[:-1], W_theta, W_x, lower, upper),
             (J, c, d, W_theta, W_x[:-1], lower, upper), (J, c, d, W_theta, W_x, lower[:-1], upper)]
    for k, x in enumerate((J, c, d, W_theta, W_x, lower, upper)):
        bad = x.copy()
        bad.flat[1] = nan
        cases.append(tuple(bad if i == k else y for i, y in
                           enumerate((J, c, d, W_theta, W_x, lower, upper))))
    cases += [(J, c, d, -W_theta, W_x, lower, upper), (J, c, d, W_theta, -W_x, lower, upper),
              (J, c, d, W_theta, W_x, upper, lower)]
    statuses = []
    for J_, c_, d_, Wt, Wx, lo, hi in cases:
        _, expected = eq13_step(J_, c_, d_, Wt, Wx, 1e-9, lo, hi)
        _, got = kernel(J_, c_, d_, Wt, Wx, 1e-9, lo, hi)
        assert got == expected
        statuses.append(got)
    assert statuses[:4] == [SHAPES] * 4 and OK not in statuses
    assert len(set(statuses[4:])) == len(statuses) - 4  # each problem has its own code
    # without bounds the kernel compiles without their checks: the other rules stay the same
    for J_, c_, d_, Wt, Wx, _, _ in cases[:3] + cases[4:9] + cases[11:13]:
        expected, got = eq13_step(J_, c_, d_, Wt, Wx, 1e-9)[1], kernel(J_, c_, d_, Wt, Wx, 1e-9)[1]
        assert got == expected != OK
    z, status = kernel(J, c, d, W_theta, W_x, 1e-9)
    assert status == OK and np.array_equal(z, kernel(J, c, d, W_theta, W_x, 1e-9, -upper * np.inf,
                                                      upper * np.inf)[0])


@pytest.mark.parametrize("backend", available_backends())
def test_vanishing_weights_do_not_underflow_to_nan(hoap2, backend: str) -> None:
    """A task weight of 1e-155 squares below the smallest double; CasADi's own sparse QR
    then divided 0 by 0 (found by hypothesis), LAPACK's scaled QR does not."""
    _, J, c, d, _, _ = _step_problem(np.random.default_rng(0), hoap2)
    W_theta = np.full(hoap2.n, 1e-4)
    W_x = np.zeros(hoap2.m)
    W_x[-1] = 1.5e-155
    expected = solve_closed_form(J, c, d, W_theta, W_x)
    np.testing.assert_allclose(solve_step(J, c, d, W_theta, W_x, backend=backend), expected,
                               atol=1e-6)


def test_the_damping_keeps_a_singular_zero_weight_step_finite() -> None:
    J = np.zeros((3, 2))  # fully singular arm, and no joint weight at all
    z = solve_step(J, np.ones(2), np.ones(3), np.zeros(2), np.ones(3))
    np.testing.assert_array_equal(z, np.zeros(2))


# --- property tests over random weights, targets and configurations ------------------------

unit = st.floats(0.0, 1.0)
weights_8 = st.lists(unit, min_size=8, max_size=8)
weights_6 = st.lists(unit, min_size=6, max_size=6)
seeds = st.integers(0, 2**32 - 1)


@settings(max_examples=25, deadline=None)
@given(w_theta=weights_8, w_x=weights_6, seed=seeds, backend=st.sampled_from(QP_BACKENDS))
def test_property_unbounded_qp_equals_closed_form(hoap2, w_theta, w_x, seed, backend) -> None:
    rng = np.random.default_rng(seed)
    q, J, c, d, _, _ = _step_problem(rng, hoap2)
    W_theta = controller_weights(np.array(w_theta) + 1e-3, np.full(8, 3.0))
    W_x = controller_weights(np.array(w_x), np.full(6, 0.4))
    expected = solve_closed_form(J, c, d, W_theta, W_x)
    np.testing.assert_allclose(solve_step(J, c, d, W_theta, W_x, backend=backend), expected,
                               atol=1e-6)


@settings(max_examples=25, deadline=None)
@given(w_theta=weights_8, w_x=weights_6, seed=seeds, backend=st.sampled_from(QP_BACKENDS),
       dt=st.floats(0.005, 0.2))
def test_property_joint_limit_bounds_are_never_exceeded(hoap2, w_theta, w_x, seed, backend, dt) -> None:
    rng = np.random.default_rng(seed)
    q, J, c, d, _, _ = _step_problem(rng, hoap2)
    c = rng.normal(scale=2.0, size=8)  # targets far away: the limits bind
    W_theta = controller_weights(np.array(w_theta) + 1e-3, np.full(8, 3.0))
    W_x = controller_weights(np.array(w_x), np.full(6, 0.4))
    lower, upper = step_bounds(q, hoap2.lower, hoap2.upper, hoap2.velocity_limit, dt)
    z = solve_step(J, c, d, W_theta, W_x, backend=backend, lower=lower, upper=upper)
    assert np.all(z >= lower - 1e-9) and np.all(z <= upper + 1e-9)
    assert limit_excursion(q + z, hoap2.lower, hoap2.upper) <= 1e-9
    ref = _reference_bounded(J, c, d, W_theta, W_x, lower, upper)
    # With most weights near 0, P's smallest eigenvalue is ~1e-4: the ADMM backends (osqp,
    # casadi) reach the optimal cost to 1e-13 but the minimiser only to ~1e-6 (found by
    # hypothesis, 1.2e-6 once); proxqp stops 1e-8 inside a bound (cost 1.5e-9 relative).
    # The cost is the sharp check, the point a looser one.
    P, g = quadratic_form(J, c, d, W_theta, W_x)
    cost = lambda z: 0.5 * z @ P @ z + g @ z  # noqa: E731
    assert cost(z) - cost(ref) <= 1e-7 * (1 + abs(cost(ref)))
    np.testing.assert_allclose(z, ref, atol=1e-5)


@settings(max_examples=50, deadline=None)
@given(offset=st.floats(-3.0, 3.0), dt=st.floats(0.001, 0.5), seed=seeds)
def test_property_step_bounds_are_never_empty_and_bring_a_start_back(hoap2, offset, dt, seed) -> None:
    rng = np.random.default_rng(seed)
    theta = rng.uniform(hoap2.lower, hoap2.upper) + offset  # often outside the limits
    lower, upper = step_bounds(theta, hoap2.lower, hoap2.upper, hoap2.velocity_limit, dt)
    assert np.all(lower <= upper)
    v_dt = hoap2.velocity_limit * dt
    assert np.all(np.abs(lower) <= v_dt + 1e-12) and np.all(np.abs(upper) <= v_dt + 1e-12)
    # any allowed step ends no further outside than before, and strictly closer if outside
    for z in (lower, upper):
        before = np.maximum(np.maximum(hoap2.lower - theta, theta - hoap2.upper), 0)
        after = np.maximum(np.maximum(hoap2.lower - theta - z, theta + z - hoap2.upper), 0)
        assert np.all(after <= np.maximum(before - v_dt, 0) + 1e-12)


def test_a_missing_velocity_limit_does_not_freeze_the_joint() -> None:
    theta = np.array([0.0, 1.9])
    lower, upper = step_bounds(theta, np.array([-1.0, -2.0]), np.array([1.0, 2.0]),
                               np.array([0.0, np.inf]), 0.1)
    np.testing.assert_allclose(lower, [-1.0, -3.9])
    np.testing.assert_allclose(upper, [1.0, 0.1])


# --- the cost normalisation (metric/cost.py) -----------------------------------------------

@settings(max_examples=50, deadline=None)
@given(seed=seeds, scale=st.floats(1e-6, 1e6))
def test_property_reported_cost_is_in_unit_interval(seed, scale) -> None:
    rng = np.random.default_rng(seed)
    errors = rng.normal(scale=scale, size=(30, 5))
    w = rng.uniform(0, 1, 5)
    cost = normalised_cost(errors, w, rng.uniform(0.01, 2.0, 5))
    assert np.all((cost.H_steps >= 0) & (cost.H_steps <= 1)) and 0 <= cost.H <= 1
    assert cost.H == pytest.approx(cost.H_steps.mean())


def test_cost_closed_form_cases() -> None:
    w, rho = np.array([1.0, 0.5, 0.0]), np.array([2.0, 0.1, 1.0])
    np.testing.assert_allclose(controller_weights(w, rho), [0.25, 50.0, 0.0])
    # an error of one full range on each signal costs w_i each, averaged over K = 3
    assert normalised_cost(np.atleast_2d(rho), w, rho).H == pytest.approx(0.5)
    # half a range on the first signal only: w_1 * 1/4 / K
    assert normalised_cost([[1.0, 0.0, 0.0]], w, rho).H == pytest.approx(1 / 12)
    # the controller's Eq. 6 and the unsaturated reported cost are the same quadratic form
    e = np.array([0.3, 0.02, 0.7])
    assert 0.5 * e @ (controller_weights(w, rho) * e) == pytest.approx(
        0.5 * 3 * normalised_cost(e[None], w, rho).H)
    with pytest.raises(ValueError, match="rho"):
        controller_weights(w, np.array([1.0, 0.0, 1.0]))



def test_cost_with_per_step_weights_weighs_each_step_by_its_own_row() -> None:
    rng = np.random.default_rng(5)
    errors, rho = rng.normal(size=(20, 4)), rng.uniform(0.5, 2.0, 4)
    w = rng.uniform(0, 1, (20, 4))
    per_step = normalised_cost(errors, w, rho).H_steps
    np.testing.assert_allclose(per_step, [normalised_cost(e[None], wt, rho).H
                                          for e, wt in zip(errors, w)], rtol=1e-14)
    np.testing.assert_array_equal(normalised_cost(errors, np.tile(w[0], (20, 1)), rho).H_steps,
                                  normalised_cost(errors, w[0], rho).H_steps)
    np.testing.assert_allclose(controller_weights(w, rho), w / rho**2)
    with pytest.raises(ValueError, match="w has shape"):
        normalised_cost(errors, w[:19], rho)


def test_joint_limits_are_a_limit_whose_rows_are_their_bounds(hoap2) -> None:
    from oc_imitation.control.limits import BoxLimit, JointLimits, Limit
    limits = JointLimits(hoap2.lower, hoap2.upper, hoap2.velocity_limit, 1 / 15)
    assert isinstance(limits, BoxLimit) and isinstance(limits, Limit)
    rng = np.random.default_rng(0)
    theta = hoap2.lower + rng.random((5, hoap2.n)) * (hoap2.upper - hoap2.lower)
    lower, upper = limits.bounds(theta)
    G, h = limits.inequalities(theta)
    assert G.shape == (5, 2 * hoap2.n, hoap2.n) and h.shape == (5, 2 * hoap2.n)
    inside = lower + rng.random(lower.shape) * (upper - lower)
    assert np.all(np.einsum("bkn,bn->bk", G, inside) <= h + 1e-15)
    outside = inside.copy()
    outside[:, 0] = upper[:, 0] + 1e-3
    assert np.all(np.any(np.einsum("bkn,bn->bk", G, outside) > h, axis=1))


def test_limit_excursions_are_each_trajectorys_limit_excursion(hoap2) -> None:
    rng = np.random.default_rng(3)
    middle, span = hoap2.middle(), hoap2.upper - hoap2.lower
    theta = middle + span * rng.uniform(-0.7, 0.7, size=(5, 12, hoap2.n))  # some outside
    theta[2] = middle  # one inside throughout
    got = limit_excursions(theta, hoap2.lower, hoap2.upper)
    assert got.shape == (5,) and got[2] == 0.0 and (got > 0).sum() >= 3
    assert got.tolist() == [limit_excursion(t, hoap2.lower, hoap2.upper) for t in theta]
    assert limit_excursions(theta[:0], hoap2.lower, hoap2.upper).shape == (0,)
