"""Inequality rows through every step backend: the same step on a case where rows bind, by KKT.

Each backend's answer is checked on its own by the KKT conditions of the step problem with the
rows (stationarity with non-negative multipliers of the active rows and bounds, found by
non-negative least squares), and against DAQP's; where no row binds the answer is the
backend's step without rows, to the last bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import nnls

from oc_imitation import StepDataError
from oc_imitation.control.backends import ROW_DAMPING, available_backends, make_solver
from oc_imitation.control.collision import step_within_rows
from oc_imitation.control.lagrange import DEFAULT_DAMPING, quadratic_form
from oc_imitation.control.limits import Inequalities, StepBounds

N, M = 7, 3


def _problem(seed: int) -> dict[str, np.ndarray]:
    """Return a bounded step and five rows that cut the step without them by 1-10 cm."""
    rng = np.random.default_rng(seed)
    p = {"J": rng.normal(size=(M, N)), "c": 0.1 * rng.normal(size=N), "d": rng.normal(size=M),
         "W_theta": rng.uniform(0.1, 1.0, N), "W_x": np.full(M, 25.0),
         "lower": np.full(N, -0.3), "upper": np.full(N, 0.3)}
    free = make_solver("daqp", N, M).solve(*_data(p), p["lower"], p["upper"]).theta_dot
    G = rng.normal(size=(5, N))
    p["G"], p["h"] = G, G @ free - rng.uniform(0.01, 0.1, 5)
    return p


def _data(p: dict[str, np.ndarray]) -> tuple[np.ndarray, ...]:
    return p["J"], p["c"], p["d"], p["W_theta"], p["W_x"]


def _kkt_residual(p: dict[str, np.ndarray], x: np.ndarray, tol: float) -> float:
    """Stationarity residual of the damped step with rows at x, multipliers >= 0 by NNLS."""
    P, g = quadratic_form(*_data(p), DEFAULT_DAMPING)
    P = P + ROW_DAMPING * np.trace(P) / N * np.eye(N)
    eye = np.eye(N)
    active = ([p["G"][i] for i in np.flatnonzero(p["G"] @ x >= p["h"] - tol)]
              + [eye[i] for i in np.flatnonzero(x >= p["upper"] - tol)]
              + [-eye[i] for i in np.flatnonzero(x <= p["lower"] + tol)])
    A = np.array(active).reshape(-1, N)
    _, residual = nnls(A.T, -(P @ x + g))
    return float(residual)


@pytest.mark.parametrize("backend", available_backends())
@pytest.mark.parametrize("seed", range(3))
def test_every_backend_solves_the_step_with_active_rows(backend: str, seed: int) -> None:
    """Each backend's step meets the rows, the bounds and the KKT conditions, as DAQP's."""
    p = _problem(seed)
    solver = make_solver(backend, N, M)
    result = solver.solve(*_data(p), p["lower"], p["upper"], Inequalities(p["G"], p["h"]))
    x = result.theta_dot
    tol = 1e-9 if solver.exact else 1e-6
    assert result.rows_active
    assert np.all(p["G"] @ x <= p["h"] + tol)
    assert np.all((p["lower"] <= x) & (x <= p["upper"]))
    assert _kkt_residual(p, x, tol) < 10 * tol
    reference = make_solver("daqp", N, M).solve(*_data(p), p["lower"], p["upper"],
                                                Inequalities(p["G"], p["h"])).theta_dot
    assert np.abs(x - reference).max() < 10 * tol
    # the rows did change the step: it is not the step without them
    free = make_solver("daqp", N, M).solve(*_data(p), p["lower"], p["upper"]).theta_dot
    assert np.abs(x - free).max() > 1e-3


@pytest.mark.parametrize("backend", available_backends())
def test_rows_that_no_step_breaks_leave_the_step_bit_identical(backend: str) -> None:
    """Rows the step without them satisfies change nothing, to the last bit."""
    p = _problem(0)
    solver = make_solver(backend, N, M)
    bounds = (p["lower"], p["upper"]) if solver.supports_bounds else ()
    plain = solver.solve(*_data(p), *bounds)
    slack = Inequalities(p["G"], p["G"] @ plain.theta_dot + 0.05)
    again = make_solver(backend, N, M).solve(*_data(p), *bounds, rows=slack)
    assert not again.rows_active
    assert np.array_equal(plain.theta_dot, again.theta_dot)


def test_closed_form_takes_bounds_with_rows_and_hands_the_step_to_daqp() -> None:
    """closed-form with active rows gives DAQP's step with the rows and the bounds."""
    p = _problem(1)
    rows = Inequalities(p["G"], p["h"])
    closed = make_solver("closed-form", N, M).solve(*_data(p), p["lower"], p["upper"], rows)
    exact = make_solver("daqp", N, M).solve(*_data(p), p["lower"], p["upper"], rows)
    assert closed.rows_active and np.array_equal(closed.theta_dot, exact.theta_dot)


@pytest.mark.parametrize("bad", ["nan", "shape"])
def test_unusable_rows_are_refused_by_name(bad: str) -> None:
    """NaN in G, or G of the wrong width, is a StepDataError naming the rows."""
    p = _problem(0)
    G, h = p["G"].copy(), p["h"]
    if bad == "nan":
        G[0, 0] = np.nan
    else:
        G = G[:, :-1]
    with pytest.raises(StepDataError, match="^rows: "):
        make_solver("daqp", N, M).solve(*_data(p), p["lower"], p["upper"], Inequalities(G, h))


@pytest.mark.parametrize("backend", available_backends())
def test_rows_no_step_can_meet_are_relaxed_to_hold_the_pair(backend: str) -> None:
    """A row asking for more than the bounds allow (a pair deep inside its margin): held."""
    p = _problem(2)
    G = np.zeros((1, N))
    G[0, 0] = -1.0
    rows = Inequalities(G, np.array([-1.0]))  # theta_dot[0] >= 1 rad, the bound is 0.3
    step = step_within_rows(make_solver(backend, N, M), *_data(p),
                            StepBounds(p["lower"], p["upper"]), rows)
    assert -step[0] <= 1e-6  # G theta_dot <= max(h, 0) = 0
    assert np.all((p["lower"] <= step) & (step <= p["upper"]))
