r"""The bounded step QP by DAQP called directly, after the exact closed-form shortcut.

The step problem (see :mod:`.backends`) is strictly convex, so its unique minimiser is the
unconstrained one of Eq. 13 whenever that already satisfies the bounds. Each step therefore
uses Eq. 13's step, which :meth:`.backends.StepSolver.solve` has solved and tested against the
bounds already (:func:`.lagrange.unconstrained_step`), and calls DAQP, an exact
active-set solver, only when a bound is violated. This is not an approximation: both branches
return the QP's unique solution.

DAQP is called by :func:`quadprog`, with the joint bounds as its simple bounds and the
inequality rows of :meth:`.backends.StepSolver.solve` (when a step breaks one) as its
constraint rows. With the ``fast`` extra and a ``daqp`` release whose C structs
:mod:`.daqp_c` knows (:data:`C_LAYOUT_VERSIONS`), compiled code calls DAQP's C entry point
directly, and a whole step (Eq. 13, then DAQP where a bound is active) is one compiled call
(:func:`c_kernels`); elsewhere ``daqp.solve``, whose answers are the same. The ``qpsolvers``
wrapper would add about as much time as the solve itself.
"""

from __future__ import annotations

import functools
import importlib.metadata
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from ..exceptions import SolverError
from ..fast import numba_module
from .backends import StepSolver
from .lagrange import OK, OUTSIDE, CheckedStep
from .limits import Inequalities

#: ``daqp`` releases whose ``DAQPProblem`` and ``DAQPResult`` (``types.h``, ``api.h``) have
#: the layout :mod:`.daqp_c` writes; on any other :func:`c_kernels` is None.
C_LAYOUT_VERSIONS = ("0.11.0",)

#: Random problems :func:`c_kernels` solves both ways before it trusts the C call.
SELF_CHECKS = 6


def is_available(name: str) -> bool:
    """Whether the ``daqp`` module imports (it is a dependency, so normally True)."""
    try:
        import daqp  # noqa: F401
    except ImportError:
        return False
    return True


class CKernels(NamedTuple):
    """The compiled DAQP calls of :mod:`.daqp_c` (see :func:`c_kernels`).

    Attributes
    ----------
    quadprog : callable
        ``quadprog(P, g, A, upper, lower) -> (x, exitflag)``, as ``daqp.solve``'s first and
        third results; C-contiguous float64 arrays.
    step : callable
        The whole step of :class:`DaqpSolver`, ``step(J, c, d, W_theta, W_x, damping, lower,
        upper) -> (theta_dot, status)`` (:func:`.daqp_c._daqp_step`).
    failed : int
        The status of ``step`` when DAQP found no solution.
    """

    quadprog: Callable
    step: Callable
    failed: int


@functools.cache
def c_kernels() -> CKernels | None:
    """Return DAQP's C call compiled by Numba, or None where ``daqp.solve`` must be used.

    None without Numba (the ``fast`` extra, :mod:`oc_imitation.fast`), with a ``daqp`` release
    not in :data:`C_LAYOUT_VERSIONS`, or when the compiled call disagrees with ``daqp.solve``
    on any of :data:`SELF_CHECKS` random box QPs with rows (answers and exit flags compared
    exactly): a wrong layout never gives an answer.
    """
    if numba_module() is None or not is_available("daqp"):
        return None
    try:
        version = importlib.metadata.version("daqp")
    except importlib.metadata.PackageNotFoundError:
        return None
    if version not in C_LAYOUT_VERSIONS:
        return None
    import daqp

    from . import daqp_c

    quadprog, step = daqp_c.kernels()
    rng = np.random.default_rng(0)
    for trial in range(SELF_CHECKS):
        n, k = 3 + trial, trial % 3
        M = rng.standard_normal((n, n))
        P, g = M @ M.T + np.eye(n), 3.0 * rng.standard_normal(n)
        A = rng.standard_normal((k, n))
        upper = np.concatenate([0.5 * rng.random(n), rng.random(k)])
        lower = np.concatenate([-0.5 * rng.random(n), np.full(k, -np.inf)])
        x, flag = quadprog(P, g, A, upper, lower)
        x_ref, _, flag_ref, _ = daqp.solve(P, g, A, upper, lower, np.zeros(n + k, np.int32))
        if flag != flag_ref or not np.array_equal(x, x_ref):
            return None
    return CKernels(quadprog, step, daqp_c.DAQP_FAILED)


def quadprog(P: np.ndarray, g: np.ndarray, lower: np.ndarray, upper: np.ndarray,
             rows: Inequalities | None = None) -> tuple[np.ndarray, int]:
    r"""DAQP on :math:`\min \tfrac12 x^T P x + g^T x` s.t. the bounds and :math:`G x \le h`.

    The compiled C call of :func:`c_kernels` where it applies, else ``daqp.solve``; both
    return the same answer.

    Parameters
    ----------
    P : array, shape (n, n)
        Symmetric positive definite.
    g : array, shape (n,)
    lower, upper : array, shape (n,)
        Simple bounds on x; entries beyond 1e30 in magnitude (inf) are no bound.
    rows : Inequalities, optional
        Rows G (k, n), h (k,) of :math:`G x \le h` (finite); None: none.

    Returns
    -------
    x : array, shape (n,)
        DAQP's primal solution (meaningful when the flag is 1).
    exitflag : int
        DAQP's exit flag: 1 optimal, < 1 no solution (e.g. -1 infeasible).
    """
    n = len(g)
    if rows is None or not len(rows.h):
        A, bu, bl = np.zeros((0, n)), upper, lower
    else:
        A = rows.G
        bu = np.concatenate([upper, rows.h])
        bl = np.concatenate([lower, np.full(len(rows.h), -np.inf)])
    kernels = c_kernels()
    if kernels is not None:
        c = np.ascontiguousarray
        return kernels.quadprog(c(P, dtype=float), c(g, dtype=float), c(A, dtype=float),
                                c(bu, dtype=float), c(bl, dtype=float))
    import daqp

    x, _, exitflag, _ = daqp.solve(P, g, A, bu, bl, np.zeros(len(bu), dtype=np.int32))
    return np.asarray(x, dtype=float), int(exitflag)


class DaqpSolver(StepSolver):
    """Box-bounded step QP: Eq. 13's step when it is within the bounds, else DAQP.

    With :func:`c_kernels`, a step with bounds and no rows is one compiled call (Eq. 13, and
    DAQP when a bound is active: :meth:`fast_step`); anything else, and every error, takes
    the common path of :meth:`.backends.StepSolver.solve`. Parameters as in
    :class:`.backends.StepSolver`.
    """

    supports_bounds = True
    exact = True

    def __init__(self, name: str, n: int, m: int, **options: Any) -> None:
        super().__init__(name, n, m, **options)
        kernels = c_kernels() if self.compiled else None
        own = type(self)._solve is DaqpSolver._solve  # a subclass's own _solve: the common path
        self._step = None if kernels is None or not own else kernels.step

    def fast_step(self, J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                  W_x: np.ndarray, lower: np.ndarray | None,
                  upper: np.ndarray | None) -> tuple[np.ndarray, bool] | None:
        """Return the step by one compiled call, (theta_dot, bounds_active), or None.

        None where the common path must take it: no compiled kernel, a missing bound, data
        it has no signature for, data the checks refuse, or no solution (the common path
        then raises the error). Arguments as in :meth:`.backends.StepSolver.solve`.
        """
        if self._step is None or lower is None or upper is None:
            return None
        try:
            theta_dot, status = self._step(J, c, d, W_theta, W_x, self.damping, lower, upper)
        except TypeError:  # lists, ints, views: the common path converts them
            return None
        if status == OK or status == OUTSIDE:
            return theta_dot, status == OUTSIDE
        return None

    def _solve(self, step: CheckedStep) -> np.ndarray:
        if step.inside or step.lower is None or step.upper is None:  # unbounded: always inside
            return step.theta_dot
        x, exitflag = quadprog(*step.quadratic_form(self.damping), step.lower, step.upper)
        if exitflag < 1:
            raise SolverError(self.name, f"DAQP exit flag {exitflag}")
        return x

    def _solve_rows(self, step: CheckedStep, rows: Inequalities) -> np.ndarray:
        return qp_with_rows(self.name, step, self.row_form(step)[:2], rows)


def qp_with_rows(name: str, step: CheckedStep, form: tuple[np.ndarray, np.ndarray],
                 rows: Inequalities) -> np.ndarray:
    r"""DAQP on min 1/2 x^T P x + g^T x (``form``) s.t. the rows and the bounds of ``step``.

    :func:`quadprog`: the bounds are DAQP's simple bounds, the rows its constraints
    :math:`-\infty \le G \dot\theta \le h`.

    Raises
    ------
    SolverError
        Naming ``name``: DAQP found no solution (the rows and bounds leave no step).
    """
    P, g = form
    free = np.full(len(g), np.inf)
    x, exitflag = quadprog(P, g, -free if step.lower is None else step.lower,
                           free if step.upper is None else step.upper, rows)
    if exitflag < 1:
        raise SolverError(name, f"DAQP exit flag {exitflag} with {len(rows.h)} inequality rows")
    return x
