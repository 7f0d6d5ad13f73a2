"""The step QP through ``qpsolvers``.

The step QP through the dense solvers of ``qpsolvers`` (proxqp, quadprog; ``daqp`` is
called directly by :mod:`.daqp_qp`), one class each so that each declares its capabilities.

Joint bounds go in as ``lb``/``ub``, not as +-I inequality rows (fewer
constraints for the same QP; the qpsolvers documentation recommends it). DAQP and
quadprog are active-set solvers and exact up to rounding; ProxQP gets tight tolerances.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import qpsolvers

from ..exceptions import SolverError
from .backends import StepSolver
from .lagrange import DEFAULT_DAMPING, CheckedStep
from .limits import Inequalities

#: Per-solver settings used unless overridden through ``make_solver(name, n, m, **settings)``.
DEFAULT_SETTINGS: dict[str, dict[str, Any]] = {
        "proxqp": {"eps_abs": 1e-11, "eps_rel": 0.0, "backend": "dense"},
    "quadprog": {},
}


def is_available(name: str) -> bool:
    """Whether qpsolvers can run the dense solver ``name`` here."""
    return name in qpsolvers.available_solvers and name in qpsolvers.dense_solvers


class QpsolversSolver(StepSolver):
    """Dense qpsolvers solver ``name`` of the step QP in theta_dot (see :mod:`.backends`)."""

    def __init__(self, name: str, n: int, m: int, damping: float = DEFAULT_DAMPING,
                 compiled: bool | None = None, **settings: Any) -> None:
        super().__init__(name, n, m, damping, compiled)
        self._settings = {**DEFAULT_SETTINGS.get(name, {}), **settings}

    def _solve(self, step: CheckedStep) -> np.ndarray:
        return self._qp(step, step.quadratic_form(self.damping), None)

    def _solve_rows(self, step: CheckedStep, rows: Inequalities) -> np.ndarray:
        return self._qp(step, self.row_form(step)[:2], rows)

    def _qp(self, step: CheckedStep, form: tuple[np.ndarray, np.ndarray],
            rows: Inequalities | None) -> np.ndarray:
        """Solve min 1/2 x^T P x + g^T x (``form``) within the bounds and the rows if any."""
        P, g = form
        # Unbounded: no lb/ub at all (infinite bounds are read as numbers by some solvers).
        bounded = (step.lower is not None and step.upper is not None
                   and (np.isfinite(step.lower).any() or np.isfinite(step.upper).any()))
        problem = qpsolvers.Problem(P, g, None if rows is None else rows.G,
                                    None if rows is None else rows.h,
                                    lb=step.lower if bounded else None,
                                    ub=step.upper if bounded else None)
        try:
            solution = qpsolvers.solve_problem(problem, solver=self.name, **self._settings)
        except Exception as exc:  # the wrapped solvers raise their own types
            raise SolverError(self.name, f"{type(exc).__name__}: {exc}") from exc
        if not solution.found or solution.x is None:
            raise SolverError(self.name, "no solution found")
        return np.array(solution.x, dtype=float)


class ProxqpSolver(QpsolversSolver):
    """ProxQP (dense), an augmented-Lagrangian solver: answers within its tolerance."""

    exact = False


class QuadprogSolver(QpsolversSolver):
    """quadprog (Goldfarb-Idnani), an active-set solver: exact up to rounding."""

    exact = True
