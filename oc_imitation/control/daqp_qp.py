r"""The bounded step QP by DAQP called directly, after the exact closed-form shortcut.

The step problem (see :mod:`.backends`) is strictly convex, so its unique minimiser is the
unconstrained one of Eq. 13 whenever that already satisfies the bounds. Each step therefore
uses Eq. 13's step, which :meth:`.backends.StepSolver.solve` has solved and tested against the
bounds already (:func:`.lagrange.unconstrained_step`), and calls DAQP, an exact
active-set solver, only when a bound is violated. This is not an approximation: both branches
return the QP's unique solution.

DAQP is called through ``daqp.solve`` with the joint bounds as its simple bounds and the
inequality rows of :meth:`.backends.StepSolver.solve` (when a step breaks one) as its
constraint rows; the ``qpsolvers`` wrapper would add about as much time as the solve itself.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..exceptions import SolverError
from .backends import StepSolver
from .lagrange import CheckedStep
from .limits import Inequalities


def is_available(name: str) -> bool:
    """Whether the ``daqp`` module imports (it is a dependency, so normally True)."""
    try:
        import daqp  # noqa: F401
    except ImportError:
        return False
    return True


class DaqpSolver(StepSolver):
    """Box-bounded step QP: Eq. 13's step when it is within the bounds, else ``daqp.solve``.

    Parameters as in :class:`.backends.StepSolver`.
    """

    supports_bounds = True
    exact = True

    def __init__(self, name: str, n: int, m: int, **options: Any) -> None:
        super().__init__(name, n, m, **options)
        import daqp
        self._daqp_solve = daqp.solve
        self._A = np.zeros((0, self.n))
        self._sense = np.zeros(self.n, dtype=np.int32)

    def _solve(self, step: CheckedStep) -> np.ndarray:
        if step.inside or step.lower is None or step.upper is None:  # unbounded: always inside
            return step.theta_dot
        return self.qp(*step.quadratic_form(self.damping), step.lower, step.upper)

    def qp(self, P: np.ndarray, g: np.ndarray, lower: np.ndarray,
           upper: np.ndarray) -> np.ndarray:
        """DAQP on min 1/2 x^T P x + g^T x s.t. lower <= x <= upper, shapes (n, n), (n,).

        ``P`` and ``g`` must come from checked data (:func:`.lagrange.check_step`);
        infinite bounds are fine, DAQP reads anything beyond 1e30 as no bound.
        """
        x, _, exitflag, _ = self._daqp_solve(P, g, self._A, upper, lower, self._sense)
        if exitflag < 1:
            raise SolverError(self.name, f"DAQP exit flag {exitflag}")
        return np.asarray(x, dtype=float)

    def _solve_rows(self, step: CheckedStep, rows: Inequalities) -> np.ndarray:
        return qp_with_rows(self.name, step, self.row_form(step)[:2], rows)


def qp_with_rows(name: str, step: CheckedStep, form: tuple[np.ndarray, np.ndarray],
                 rows: Inequalities) -> np.ndarray:
    r"""DAQP on min 1/2 x^T P x + g^T x (``form``) s.t. the rows and the bounds of ``step``.

    The bounds are DAQP's simple bounds (the first n entries of its bound vectors), the rows
    its constraints :math:`-\infty \le G \dot\theta \le h`.

    Raises
    ------
    SolverError
        Naming ``name``: DAQP found no solution (the rows and bounds leave no step).
    """
    import daqp

    P, g = form
    n, k = len(g), len(rows.h)
    free = np.full(n, np.inf)
    upper = np.concatenate([free if step.upper is None else step.upper, rows.h])
    lower = np.concatenate([-free if step.lower is None else step.lower, np.full(k, -np.inf)])
    x, _, exitflag, _ = daqp.solve(P, g, rows.G, upper, lower, np.zeros(n + k, dtype=np.int32))
    if exitflag < 1:
        raise SolverError(name, f"DAQP exit flag {exitflag} with {k} inequality rows")
    return np.asarray(x, dtype=float)
