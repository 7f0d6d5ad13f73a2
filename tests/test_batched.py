"""The lockstep path (all cost-map cells advanced together) against the single-step path."""

from __future__ import annotations

import numpy as np
import pytest

from oc_imitation import reproduce
from oc_imitation.control import Desired, TaskWeights
from oc_imitation.control.box_qp import box_qp_active_set, box_qp_guess
from oc_imitation.control.reproduce import reproduce_batch
from oc_imitation.sweeps.cost_map import cost_map
from tests.support.fondue_imitation import with_grid


def _fondue_like(robot, offsets: np.ndarray, N: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Stirring circles of the right hand around displaced pans, left hand still, (B, N, .)."""
    s = np.linspace(0.0, 2 * np.pi, N)
    posture = np.radians([50, -20, 0, -70, 55, 15, 0, -60])
    order = [robot.joint_index(j) for j in
             ("r_sfe", "r_saa", "r_shr", "r_eb", "l_sfe", "l_saa", "l_shr", "l_eb")]
    theta = np.empty((N, robot.n))
    theta[:, order] = posture + 0.1 * np.sin(s)[:, None]
    x0 = np.array([robot.forward(q) for q in theta])
    circle = 0.02 * np.column_stack([np.cos(s), np.sin(s), np.zeros(N)])
    theta_d = np.broadcast_to(theta, (len(offsets), N, robot.n)).copy()
    x_d = np.empty((len(offsets), N, robot.m))
    for b, off in enumerate(offsets):
        x_d[b] = x0
        x_d[b, :, :3] += off + circle  # the right hand follows the pan
    return theta_d, x_d


def _weights(robot) -> TaskWeights:
    return TaskWeights(np.full(8, 0.05), np.ones(6), robot.upper - robot.lower, np.full(6, 0.2))
#: Pan offsets from reachable to far out of reach (the arm then presses on its limits).
OFFSETS = np.array([[0.0, 0.0, 0.0], [0.03, -0.02, 0.0], [-0.05, 0.04, 0.02],
                    [0.25, -0.2, 0.0], [0.3, 0.3, -0.2], [-0.2, -0.3, 0.1]])


@pytest.mark.parametrize("backend", ["closed-form", "daqp"])
@pytest.mark.parametrize("limits", [True, False])
def test_lockstep_equals_single_step(hoap2, backend: str, limits: bool) -> None:
    # Without limits an out-of-reach target swings the joints through singular postures,
    # where rounding differences grow without bound: compare the reachable pans only there.
    offsets = OFFSETS if limits else OFFSETS[:3]
    theta_d, x_d = _fondue_like(hoap2, offsets)
    batch = reproduce_batch(hoap2, Desired(theta_d, x_d), _weights(hoap2), backend=backend, limits=limits)
    pinned = 0
    for b in range(len(offsets)):
        single = reproduce(hoap2, Desired(theta_d[b], x_d[b]), _weights(hoap2), backend=backend,
                           limits=limits)
        np.testing.assert_allclose(batch[b].theta, single.theta, atol=1e-8, rtol=0)
        np.testing.assert_allclose(batch[b].x, single.x, atol=1e-8, rtol=0)
        assert batch[b].H == pytest.approx(single.H, abs=1e-10)
        assert batch[b].feasible == single.feasible
        on_limit = np.isclose(single.theta, hoap2.lower) | np.isclose(single.theta, hoap2.upper)
        pinned += int(on_limit.any())
    # the far pans drive joints onto their limits only when limits are on
    assert (pinned >= 2) if limits else (pinned == 0)


def test_lockstep_bounds_change_the_far_trajectories(hoap2) -> None:
    theta_d, x_d = _fondue_like(hoap2, OFFSETS[3:])
    bounded = reproduce_batch(hoap2, Desired(theta_d, x_d), _weights(hoap2), backend="daqp")
    free = reproduce_batch(hoap2, Desired(theta_d, x_d), _weights(hoap2), backend="daqp", limits=False)
    assert all(np.abs(a.theta - b.theta).max() > 1e-2 for a, b in zip(bounded, free))
    assert all(r.joint_limit_violation <= 1e-12 for r in bounded)  # rounding of theta + step
    assert any(r.joint_limit_violation > 1e-2 for r in free)


def test_box_qp_guess_is_exact_where_it_accepts() -> None:
    import daqp
    rng = np.random.default_rng(3)
    K, n = 400, 6
    A = rng.standard_normal((K, n, n))
    P = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(n)
    g = rng.standard_normal((K, n))
    free = -np.linalg.solve(P, g[:, :, None])[:, :, 0]
    lower, upper = np.full((K, n), -0.4), np.full((K, n), 0.4)
    x, ok = box_qp_guess(P, g, free < lower, free > upper, lower, upper)
    assert 0 < ok.sum() < K  # some guesses right, some wrong: both branches exercised
    for k in range(K):
        reference = daqp.solve(P[k], g[k], np.zeros((0, n)), upper[k], lower[k],
                               np.zeros(n, dtype=np.int32))[0]
        if ok[k]:
            np.testing.assert_allclose(x[k], reference, atol=1e-10)
        else:  # a rejected guess is really not the solution
            assert np.abs(x[k] - reference).max() > 1e-12


def test_box_qp_active_set_updates_solve_what_the_first_guess_does_not() -> None:
    """Primal-dual active-set updates from the crossed bounds: every accepted answer is
    DAQP's (an independent solver) to 1e-10, and where the first guess fails on most of
    these heavily bounded problems, a few updates solve nearly all of them."""
    import daqp
    rng = np.random.default_rng(5)
    K, n = 600, 8
    A = rng.standard_normal((K, n, n))
    P = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(n)
    g = 2.0 * rng.standard_normal((K, n))
    free = -np.linalg.solve(P, g[:, :, None])[:, :, 0]
    lower, upper = np.full((K, n), -0.4), np.full((K, n), 0.4)
    _, first = box_qp_guess(P, g, free < lower, free > upper, lower, upper)
    x, ok = box_qp_active_set(P, g, free < lower, free > upper, lower, upper)
    assert first.mean() < 0.1 and ok.mean() > 0.95 and np.all(ok >= first)
    for k in range(K):
        reference = daqp.solve(P[k], g[k], np.zeros((0, n)), upper[k], lower[k],
                               np.zeros(n, dtype=np.int32))[0]
        if ok[k]:
            np.testing.assert_allclose(x[k], reference, atol=1e-10)


def test_batch_kinematics_equals_single(hoap2) -> None:
    q = hoap2.lower + np.random.default_rng(0).random((7, hoap2.n)) * (hoap2.upper - hoap2.lower)
    x, J = hoap2.forward_and_jacobian_batch(q)
    for b in range(7):
        xb, Jb = hoap2.forward_and_jacobian(q[b])
        np.testing.assert_array_equal(x[b], xb)
        np.testing.assert_array_equal(J[b], Jb)


@pytest.fixture(scope="module")
def imitation(learnt):
    return with_grid(learnt("fondue"), (6, 5))


def test_cost_map_batched_equals_serial(imitation) -> None:
    serial = cost_map(imitation.imitation, imitation.config.grid, sweep="serial")
    batched = cost_map(imitation.imitation, imitation.config.grid, sweep="batched", chunk_rows=2)
    np.testing.assert_array_equal(np.isnan(serial.H), np.isnan(batched.H))
    assert np.isfinite(serial.H).sum() >= 3 and np.isnan(serial.H).sum() >= 3
    np.testing.assert_allclose(batched.H, serial.H, atol=1e-10, equal_nan=True)
    np.testing.assert_allclose(batched.joint_limit_violation, serial.joint_limit_violation,
                               atol=1e-10)


def test_sweep_engine_from_config_is_checked() -> None:
    from oc_imitation.exceptions import ConfigError
    from oc_imitation.tasks.config import load_task
    grid = load_task("fondue", overrides={"grid": {"sweep": "serial"}}).grid
    assert (grid.sweep, grid.scheduler) == ("serial", None)
    with pytest.raises(ConfigError, match=r"fondue.toml: \[grid\] sweep: .*serial, batched"):
        load_task("fondue", overrides={"grid": {"sweep": "spark"}})



@pytest.mark.parametrize("backend", ["closed-form", "daqp"])
def test_lockstep_equals_single_step_with_time_varying_weights(hoap2, backend: str) -> None:
    rng = np.random.default_rng(7)
    theta_d, x_d = _fondue_like(hoap2, OFFSETS)
    N = theta_d.shape[1]
    # the right hand's weight off during the middle third; joints weighted differently per step
    w_x = np.ones((N, 6))
    w_x[N // 3:2 * N // 3, :3] = 0.0
    weights = _weights(hoap2)._replace(w_theta=rng.uniform(0.0, 0.2, (N, 8)), w_x=w_x)
    batch = reproduce_batch(hoap2, Desired(theta_d, x_d), weights, backend=backend)
    constant = reproduce_batch(hoap2, Desired(theta_d, x_d), _weights(hoap2), backend=backend)
    for b in range(len(OFFSETS)):
        single = reproduce(hoap2, Desired(theta_d[b], x_d[b]), weights, backend=backend)
        np.testing.assert_allclose(batch[b].theta, single.theta, atol=1e-8, rtol=0)
        np.testing.assert_allclose(batch[b].H_steps, single.H_steps, atol=1e-10, rtol=0)
        assert batch[b].feasible == single.feasible
        assert np.abs(batch[b].theta - constant[b].theta).max() > 1e-3  # W(t) was used


def _kkt_residual(P: np.ndarray, g: np.ndarray, x: np.ndarray, lower: np.ndarray,
                  upper: np.ndarray) -> float:
    """Largest violation of the box QP's KKT conditions at x: the bounds, a zero gradient
    P x + g at the free joints, and a gradient pointing out of the box at the bound ones."""
    gradient = (P @ x[:, :, None])[:, :, 0] + g
    at_lower, at_upper = x <= lower, x >= upper
    free = ~(at_lower | at_upper)
    return float(max(np.max(lower - x, initial=0.0), np.max(x - upper, initial=0.0),
                     np.max(np.abs(gradient[free]), initial=0.0),
                     np.max(-gradient[at_lower], initial=0.0),
                     np.max(gradient[at_upper], initial=0.0)))


def test_cost_map_with_osqp_solves_its_bounded_steps_by_osqp(imitation, monkeypatch) -> None:
    """``--solver osqp`` on a cost map: every step that leaves the joint-limit box is solved
    by OSQP itself (the exact box-QP shortcut is for exact backends only), and the map agrees
    with the serial one, where each cell's every step runs through OSQP."""
    from oc_imitation.control import batch_step, osqp_qp

    solved = []
    handed = []
    osqp_solve, by_backend = osqp_qp.OsqpSolver._solve, batch_step.StepSolves.by_backend

    def counted_solve(self, step):
        solved.append(step.inside)
        return osqp_solve(self, step)

    def counted_by_backend(self, rows, mu, out):
        if isinstance(self, batch_step.LockstepSolves):
            handed.append(len(rows))
        return by_backend(self, rows, mu, out)

    def no_shortcut(*args, **kwargs):
        raise AssertionError("the box-QP shortcut ran for OSQP")

    monkeypatch.setattr(osqp_qp.OsqpSolver, "_solve", counted_solve)
    monkeypatch.setattr(batch_step.StepSolves, "by_backend", counted_by_backend)
    monkeypatch.setattr(batch_step, "box_qp_active_set", no_shortcut)
    grid = imitation.config.grid
    batched = cost_map(imitation.imitation, grid, solver="osqp", sweep="batched")
    assert sum(handed) > 0  # the map has bounded steps
    assert len(solved) == sum(handed)  # each one solved by OSQP, and no other
    assert not any(solved)  # only steps that leave the bounds reach the backend
    serial = cost_map(imitation.imitation, grid, solver="osqp", sweep="serial")
    np.testing.assert_array_equal(np.isnan(serial.H), np.isnan(batched.H))
    np.testing.assert_allclose(batched.H, serial.H, atol=1e-6, equal_nan=True)


def test_cost_map_box_qp_shortcut_is_exact_by_kkt(imitation, monkeypatch) -> None:
    """With an exact backend (DAQP) the lockstep step takes the box-QP shortcut; every answer
    it accepts on a cost map meets the KKT conditions of its QP to rounding."""
    from oc_imitation.control import batch_step

    shortcut = batch_step.box_qp_active_set
    residuals = []

    def checked(P, g, at_lower, at_upper, lower, upper):
        x, ok = shortcut(P, g, at_lower, at_upper, lower, upper)
        residuals.append(_kkt_residual(P[ok], g[ok], x[ok], lower[ok], upper[ok])
                         / (1.0 + np.abs(g).max()))
        return x, ok

    monkeypatch.setattr(batch_step, "box_qp_active_set", checked)
    cost_map(imitation.imitation, imitation.config.grid, solver="daqp", sweep="batched")
    assert residuals and max(residuals) < 1e-10


def test_reach_runs_end_at_their_first_miss_and_are_prefixes_of_the_whole_runs(imitation) -> None:
    """The reachability runs of a lockstep sweep end at their first step outside the tolerance
    after the approach, each the exact start of the whole run (the rows are independent), and
    the sweep's verdicts are those of the whole runs."""
    from oc_imitation.control.reproduce import Feasibility, StayWithin, prepare, run
    from oc_imitation.imitate import desired_at, reach_weights
    from oc_imitation.imitate.feasibility import hand_misses
    from oc_imitation.imitate.reproduction import APPROACH, tracker_tolerance
    from oc_imitation.sweeps.cost_map import grid_positions

    im = imitation.imitation
    _, _, positions = grid_positions(imitation.config.grid, im.objects[im.task_object])
    pairs = [desired_at(im, p) for p in positions.reshape(-1, 3)]
    weights = reach_weights(pairs[0][1])
    desired = Desired(np.stack([d.theta_d for d, _ in pairs]), np.stack([d.x_d for d, _ in pairs]))
    B, N, m = desired.x_d.shape
    must = np.broadcast_to(pairs[0][1].w_x >= 0.5, (N, m))
    after, tolerance = int(np.ceil(APPROACH * N)), tracker_tolerance(im)
    whole = reproduce_batch(im.robot, desired, weights, backend=im.backend, dt=im.dt)
    ended = run(im.robot, prepare(im.robot, desired, weights, im.backend, dt=im.dt), weights,
                Feasibility(), lockstep=True, stop=StayWithin(must, after, tolerance))
    lengths = []
    for b, (w, e) in enumerate(zip(whole, ended)):
        L = len(e.theta)
        np.testing.assert_array_equal(e.theta, w.theta[:L])
        np.testing.assert_array_equal(e.H_steps, w.H_steps[:L])
        misses = hand_misses(w.x, desired.x_d[b], must, after, tolerance).any()
        outside = np.flatnonzero((~(np.abs(w.x - desired.x_d[b]) <= tolerance) & must)[after:]
                                 .any(axis=1))
        assert L == (after + outside[0] + 1 if misses else N)
        lengths.append(L)
    assert min(lengths) < N and max(lengths) == N  # some end early, some run whole
