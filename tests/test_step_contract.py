"""The solver contract (issue 13): every backend checks a step's data by the same rules, raises
the project's errors only, and never returns a non-finite step or one outside its bounds."""

from __future__ import annotations

import numpy as np
import pytest

from oc_imitation import BackendError, OcImitationError, StepDataError, solve_step
from oc_imitation.control.backends import (
    ClosedFormSolver,
    StepSolver,
    available_backends,
    bounded_backends,
    make_solver,
)
from oc_imitation.control.lagrange import compiled_eq13

N_JOINTS, N_ROWS = 4, 3
ARGUMENTS = ("J", "c", "d", "W_theta", "W_x", "lower", "upper")


def _problem(seed: int = 0) -> dict[str, np.ndarray]:
    """A well-posed bounded step; Eq. 13's step (about 1 rad) crosses the bounds (0.1)."""
    rng = np.random.default_rng(seed)
    return {"J": rng.normal(size=(N_ROWS, N_JOINTS)), "c": rng.normal(size=N_JOINTS),
            "d": rng.normal(size=N_ROWS), "W_theta": rng.uniform(0.1, 1.0, N_JOINTS),
            "W_x": rng.uniform(0.1, 1.0, N_ROWS), "lower": np.full(N_JOINTS, -0.1),
            "upper": np.full(N_JOINTS, 0.1)}


def _paths() -> list[tuple[str, bool]]:
    """Every backend, through the compiled Eq. 13 where Numba is here and through NumPy."""
    compiled = [True, False] if compiled_eq13() is not None else [False]
    return [(b, k) for b in available_backends() for k in compiled
            if k or b in ("closed-form", "daqp")]  # the others share one Eq. 13 with them


def _solve(backend: str, compiled: bool, p: dict[str, np.ndarray]):
    solver = make_solver(backend, N_JOINTS, N_ROWS, compiled=compiled)
    bounds = (p["lower"], p["upper"]) if solver.supports_bounds else ()
    return solver.solve(p["J"], p["c"], p["d"], p["W_theta"], p["W_x"], *bounds)


@pytest.mark.parametrize("backend, compiled", _paths())
@pytest.mark.parametrize("where", ARGUMENTS)
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_or_inf_in_any_input_is_refused_by_name(backend: str, compiled: bool, where: str,
                                                   bad: float) -> None:
    if where in ("lower", "upper") and (backend == "closed-form" or bad == np.inf):
        pytest.skip("closed-form takes no bounds; an infinite bound is no bound")
    p = _problem()
    p[where] = p[where].copy()
    p[where].flat[1] = bad
    with pytest.raises(StepDataError, match=f"^{where}: NaN"):
        _solve(backend, compiled, p)


@pytest.mark.parametrize("backend, compiled", _paths())
@pytest.mark.parametrize("where", ["W_theta", "W_x"])
def test_negative_weights_are_refused_on_every_path(backend: str, compiled: bool,
                                                    where: str) -> None:
    # The compiled kernel used to return a step here and the LAPACK path a SolverError.
    p = _problem()
    p[where] = p[where].copy()
    p[where][0] = -0.01
    with pytest.raises(StepDataError, match=f"^{where}: negative weight.* at \\[0\\]"):
        _solve(backend, compiled, p)


@pytest.mark.parametrize("backend, compiled", [(b, k) for b, k in _paths()
                                               if b != "closed-form"])
@pytest.mark.parametrize("box", ["crossed", "lower at +inf", "upper at -inf"])
def test_bounds_that_leave_no_step_are_refused_before_any_solver_runs(backend: str,
                                                                      compiled: bool,
                                                                      box: str) -> None:
    # osqp used to print a C error and return a step outside the bounds; proxqp took a minute.
    p = _problem()
    if box == "crossed":
        p["lower"], p["upper"] = p["upper"].copy(), p["lower"].copy()
    elif box == "lower at +inf":
        p["lower"] = np.where(np.arange(N_JOINTS) == 2, np.inf, p["lower"])
        p["upper"] = np.full(N_JOINTS, np.inf)
    else:
        p["upper"] = np.where(np.arange(N_JOINTS) == 2, -np.inf, p["upper"])
        p["lower"] = np.full(N_JOINTS, -np.inf)
    with pytest.raises(StepDataError, match="^lower, upper: the bounds leave no step"):
        _solve(backend, compiled, p)


@pytest.mark.parametrize("backend, compiled", _paths())
@pytest.mark.parametrize("where, value", [
    ("J", np.ones((N_ROWS + 1, N_JOINTS))), ("J", np.ones(N_JOINTS)), ("c", np.ones(N_JOINTS + 1)),
    ("d", np.ones(N_ROWS - 1)), ("W_theta", np.eye(N_JOINTS)), ("W_x", np.ones(N_ROWS + 2)),
    ("lower", np.ones(N_JOINTS - 1)), ("c", "not a number"), ("J", None)])
def test_wrong_shapes_and_types_raise_the_projects_error(backend: str, compiled: bool, where: str,
                                                         value: object) -> None:
    # These used to be bare ValueErrors and AttributeErrors from NumPy or a solver.
    p: dict = _problem()
    p[where] = value
    if where in ("lower", "upper") and backend == "closed-form":
        pytest.skip("closed-form takes no bounds")
    with pytest.raises(StepDataError, match=f"^({where}|step): "):
        _solve(backend, compiled, p)


@pytest.mark.parametrize("backend", available_backends())
@pytest.mark.parametrize("J", [np.ones(N_JOINTS), "x", None, np.ones((N_ROWS, 0))])
def test_solve_step_refuses_a_jacobian_that_is_no_matrix(backend: str, J: object) -> None:
    # osqp used to fail in its C setup (an OSQPException and two printed lines) on such a J.
    p = _problem()
    with pytest.raises(StepDataError, match="^J: "):
        solve_step(J, p["c"], p["d"], p["W_theta"], p["W_x"], backend=backend,
                   **({} if backend == "closed-form" else {"lower": p["lower"],
                                                           "upper": p["upper"]}))


@pytest.mark.parametrize("backend", bounded_backends())
def test_every_bounded_step_is_finite_and_within_its_bounds(backend: str) -> None:
    rng = np.random.default_rng(1)
    for seed in range(10):
        p = _problem(seed)
        a, b = rng.uniform(-0.2, 0.2, (2, N_JOINTS))
        p["lower"], p["upper"] = np.minimum(a, b), np.maximum(a, b)
        p["upper"][0] = p["lower"][0]  # a joint pinned at a limit
        result = _solve(backend, False, p)
        assert np.isfinite(result.theta_dot).all()
        assert np.all(result.theta_dot >= p["lower"]) and np.all(result.theta_dot <= p["upper"])


def test_compiled_and_numpy_paths_give_the_same_errors_and_steps() -> None:
    if compiled_eq13() is None:
        pytest.skip("Numba is not installed or disabled")
    p = _problem(3)
    fast = _solve("daqp", True, p)
    slow = _solve("daqp", False, p)
    np.testing.assert_allclose(fast.theta_dot, slow.theta_dot, rtol=1e-12, atol=1e-14)
    assert fast.bounds_active and slow.bounds_active
    free = {**p, "lower": np.full(N_JOINTS, -10.0), "upper": np.full(N_JOINTS, 10.0)}
    assert not _solve("daqp", True, free).bounds_active
    assert not _solve("daqp", False, free).bounds_active


def test_solve_step_shares_no_solver_state_between_calls() -> None:
    # It used to keep one warm-started solver per (backend, n, m) for every caller: an OSQP
    # answer then depended on the unrelated problems solved before it.
    first, second = _problem(4), _problem(5)
    args = [(p["J"], p["c"], p["d"], p["W_theta"], p["W_x"]) for p in (first, second)]
    bounds = {"lower": second["lower"], "upper": second["upper"]}
    alone = solve_step(*args[1], backend="osqp", **bounds)
    solve_step(*args[0], backend="osqp", lower=first["lower"], upper=first["upper"])
    np.testing.assert_array_equal(solve_step(*args[1], backend="osqp", **bounds), alone)


def test_a_backend_answering_nan_raises_instead() -> None:
    class Broken(StepSolver):
        def _solve(self, step):
            return np.full(N_JOINTS, np.nan)

    p = _problem()
    with pytest.raises(OcImitationError, match="'broken' failed: no finite solution"):
        Broken("broken", N_JOINTS, N_ROWS).solve(*p.values())


def test_capabilities_are_declared_on_the_classes() -> None:
    assert ClosedFormSolver.supports_bounds is False and ClosedFormSolver.exact is True
    for name in bounded_backends():
        solver = make_solver(name, N_JOINTS, N_ROWS)
        assert type(solver).supports_bounds is True
        assert type(solver).exact == (name in ("daqp", "quadprog"))
    with pytest.raises(TypeError):
        StepSolver("abstract", N_JOINTS, N_ROWS)  # type: ignore[abstract]
    with pytest.raises(BackendError, match="cannot honour bounds"):
        make_solver("closed-form", N_JOINTS, N_ROWS).solve(*_problem().values())
