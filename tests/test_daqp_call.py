"""DAQP's C call from compiled code (``daqp_qp.c_kernels``): the same answers as ``daqp.solve``.

Every answer is compared with ``daqp.solve`` exactly (the same C solver with the same
settings) and with a second solver (OSQP, polished, through ``qpsolvers``) on random box QPs
and QPs with rows, with bounds and rows active and inactive; where the compiled call cannot
be trusted, ``daqp.solve`` answers instead.
"""

from __future__ import annotations

import warnings

import daqp
import numpy as np
import pytest
import qpsolvers
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from oc_imitation.control import daqp_qp
from oc_imitation.control.backends import make_solver
from oc_imitation.control.limits import Inequalities

KERNELS = daqp_qp.c_kernels()
needs_kernels = pytest.mark.skipif(KERNELS is None, reason="no compiled DAQP call here "
                                   "(no Numba, or a daqp release of unknown layout)")


def _qp(rng: np.random.Generator, n: int, k: int, active: bool):
    """A random strictly convex QP with a box (tight when ``active``) and k rows G x <= h."""
    M = rng.standard_normal((n, n))
    P = M @ M.T + 0.1 * np.eye(n)
    g = rng.standard_normal(n) * (3.0 if active else 0.01)
    width = 0.05 if active else 10.0
    lower, upper = -width * rng.random(n), width * rng.random(n)
    lower[rng.random(n) < 0.2] = -np.inf  # some joints unbounded on one side
    G = rng.standard_normal((k, n))
    h = rng.random(k) * (0.01 if active else 10.0)  # x = 0 is feasible: the QP has a solution
    return P, g, lower, upper, Inequalities(G, h)


def _by_daqp_solve(P, g, lower, upper, rows):
    k = len(rows.h)
    x, _, flag, _ = daqp.solve(P, g, rows.G, np.concatenate([upper, rows.h]),
                               np.concatenate([lower, np.full(k, -np.inf)]),
                               np.zeros(len(g) + k, dtype=np.int32))
    return x, flag


def _by_osqp(P, g, lower, upper, rows):
    G = rows.G if len(rows.h) else None
    h = rows.h if len(rows.h) else None
    with warnings.catch_warnings():  # qpsolvers converts G for OSQP: not what is tested
        warnings.simplefilter("ignore")
        return qpsolvers.solve_qp(P, g, G, h, lb=np.maximum(lower, -1e20),
                                  ub=np.minimum(upper, 1e20), solver="osqp", eps_abs=1e-10,
                                  eps_rel=0.0, max_iter=100000, polish=True)


@needs_kernels
@pytest.mark.parametrize("k", [0, 3])
@pytest.mark.parametrize("active", [False, True])
def test_the_compiled_call_answers_as_daqp_solve_and_a_second_solver(k: int, active: bool):
    rng = np.random.default_rng(7 + k + 10 * active)
    hit = 0
    for _ in range(40):
        problem = _qp(rng, int(rng.integers(2, 10)), k, active)
        x, flag = daqp_qp.quadprog(*problem[:4], problem[4])
        x_ref, flag_ref = _by_daqp_solve(*problem)
        assert flag == flag_ref == 1
        np.testing.assert_array_equal(x, x_ref)
        np.testing.assert_allclose(x, _by_osqp(*problem), atol=1e-8)
        P, g, lower, upper, rows = problem
        free = np.linalg.solve(P, -g)
        hit += not (np.all(free >= lower) and np.all(free <= upper)
                    and np.all(rows.G @ free <= rows.h))
    assert hit >= (30 if active else 0) and (active or hit <= 10)  # the cases asked for


@needs_kernels
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(1, 12), k=st.integers(0, 5), seed=st.integers(0, 2**32 - 1),
       active=st.booleans())
def test_any_box_and_rows_give_daqp_solves_answer_bit_for_bit(n, k, seed, active):
    problem = _qp(np.random.default_rng(seed), n, k, active)
    x, flag = daqp_qp.quadprog(*problem[:4], problem[4])
    x_ref, flag_ref = _by_daqp_solve(*problem)
    assert flag == flag_ref
    np.testing.assert_array_equal(x, x_ref)


def _steps(seed: int, tight: bool):
    rng = np.random.default_rng(seed)
    n, m = 8, 6
    bound = 0.01 if tight else 1.0
    return (rng.standard_normal((m, n)), 0.1 * rng.standard_normal(n),
            0.05 * rng.standard_normal(m), rng.random(n) * 20.0, np.full(m, 25.0),
            np.full(n, -bound), np.full(n, bound))


@needs_kernels
@pytest.mark.parametrize("tight", [False, True])
def test_a_step_by_one_compiled_call_is_the_common_paths_step(tight: bool):
    """DaqpSolver's fast step against the same solver's common path (Eq. 13, then daqp.solve)."""
    fast = make_solver("daqp", 8, 6)
    common = make_solver("daqp", 8, 6)
    common._step = None  # the common path of StepSolver.solve
    for seed in range(20):
        data = _steps(seed, tight)
        assert fast.fast_step(*data) is not None
        got, want = fast.solve(*data), common.solve(*data)
        np.testing.assert_array_equal(got.theta_dot, want.theta_dot)
        assert got.bounds_active == want.bounds_active == tight
        assert np.all(got.theta_dot >= data[5]) and np.all(got.theta_dot <= data[6])


def test_an_unknown_daqp_release_falls_back_to_daqp_solve(monkeypatch):
    monkeypatch.setattr(daqp_qp.importlib.metadata, "version", lambda _name: "0.0.1")
    daqp_qp.c_kernels.cache_clear()
    try:
        assert daqp_qp.c_kernels() is None
        problem = _qp(np.random.default_rng(3), 6, 2, True)
        x, flag = daqp_qp.quadprog(*problem[:4], problem[4])
        x_ref, flag_ref = _by_daqp_solve(*problem)
        assert flag == flag_ref == 1
        np.testing.assert_array_equal(x, x_ref)
        solver = make_solver("daqp", 8, 6)
        assert solver.fast_step(*_steps(0, True)) is None
        assert solver.solve(*_steps(0, True)).bounds_active
    finally:
        monkeypatch.undo()
        daqp_qp.c_kernels.cache_clear()


@needs_kernels
def test_a_compiled_call_that_disagrees_with_daqp_solve_is_not_used(monkeypatch):
    from oc_imitation.control import daqp_c

    quadprog, step = daqp_c.kernels()

    def off_by_a_little(P, g, A, upper, lower):
        x, flag = quadprog(P, g, A, upper, lower)
        return x + 1e-15, flag

    monkeypatch.setattr(daqp_c, "kernels", lambda: (off_by_a_little, step))
    daqp_qp.c_kernels.cache_clear()
    try:
        assert daqp_qp.c_kernels() is None
    finally:
        monkeypatch.undo()
        daqp_qp.c_kernels.cache_clear()
