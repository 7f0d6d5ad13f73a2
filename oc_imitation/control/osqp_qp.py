"""The step QP through one persistent ``osqp.OSQP`` solver, updated and warm-started per step.

qpsolvers' OSQP path rebuilds the solver and converts to sparse on every call; this backend
sets OSQP up once with the full dense upper-triangular pattern of P and an identity
constraint matrix for the bounds, then only changes the numbers
(``update(Px=..., q=..., l=..., u=...)``) and warm-starts from the previous step. Tolerances are tight (1e-10) because at OSQP's defaults a joint can end
1.3e-4 past a limit (pink #163). Solution polishing is off by default: at these tolerances
the ADMM iterate is already within 1e-11 of the closed form, and OSQP 1.x polishing both
prints an unguarded line on every solve with no active bound (osqp #785) and can accept a
polished point far outside tolerance (osqp #790).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from ..exceptions import SolverError
from .backends import StepSolver
from .lagrange import DEFAULT_DAMPING, CheckedStep
from .limits import Inequalities

#: OSQP settings used unless overridden through ``make_solver("osqp", n, m, **settings)``.
DEFAULT_SETTINGS: dict[str, Any] = {"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": False,
                                    "max_iter": 20000, "verbose": False, "warm_starting": True}


class OsqpSolver(StepSolver):
    """Persistent OSQP solver of the step QP in theta_dot (see :mod:`.backends`)."""

    exact = False

    def __init__(self, name: str, n: int, m: int, damping: float = DEFAULT_DAMPING,
                 compiled: bool | None = None, **settings: Any) -> None:
        super().__init__(name, n, m, damping, compiled)
        self._pattern = sp.csc_matrix(np.triu(np.ones((n, n))))
        # Px must follow the CSC order of the upper triangle: column by column.
        cols = np.repeat(np.arange(n), np.diff(self._pattern.indptr))
        self._triu = (self._pattern.indices, cols)
        self._free = np.full(n, np.inf)
        self._settings = {**DEFAULT_SETTINGS, **settings}
        self._solver = self._setup(np.ones(len(cols)), np.zeros(n), -self._free, self._free)

    def _setup(self, Px: np.ndarray, q: np.ndarray, lower: np.ndarray,
               upper: np.ndarray, rows: np.ndarray | None = None) -> osqp.OSQP:
        """Set up a new OSQP solver of one step QP (P's upper triangle ``Px`` in CSC order).

        Its constraints are the identity (the bounds ``lower``, ``upper``), then the rows G
        (k, n) when given (``lower``, ``upper`` then have n + k entries).
        """
        P = self._pattern.copy()
        P.data = np.asarray(Px, dtype=float)
        A = sp.identity(self.n, format="csc")
        if rows is not None:
            A = sp.vstack([A, sp.csc_matrix(rows)], format="csc")
        solver = osqp.OSQP()
        solver.setup(P, q, A, lower, upper, **self._settings)
        return solver

    def _solve_rows(self, step: CheckedStep, rows: Inequalities) -> np.ndarray:
        """Solve with a fresh OSQP solver, the rows below the bounds (their number varies)."""
        P, g, _ = self.row_form(step)
        k = len(rows.h)
        lower = np.concatenate([-self._free if step.lower is None else step.lower,
                                np.full(k, -np.inf)])
        upper = np.concatenate([self._free if step.upper is None else step.upper, rows.h])
        result = self._setup(P[self._triu], g, lower, upper, rows.G).solve(raise_error=False)
        if result.info.status_val != 1 or result.x is None:
            raise SolverError(self.name, f"OSQP status {result.info.status!r} with {k} "
                              "inequality rows")
        return np.array(result.x, dtype=float)

    def _solve(self, step: CheckedStep) -> np.ndarray:
        P, g = step.quadratic_form(self.damping)
        lower = -self._free if step.lower is None else step.lower
        upper = self._free if step.upper is None else step.upper
        self._solver.update(Px=P[self._triu], q=g, l=lower, u=upper)
        result = self._solver.solve(raise_error=False)  # the status is checked below
        if result.info.status_val != 1 or result.x is None:
            # A warm start from another problem's iterate, and the step size rho that ADMM
            # adapted to earlier problems (the previous step's, or another row's in a lockstep
            # batch), can stall it at these tolerances: solve again with a fresh solver.
            self._solver = self._setup(P[self._triu], g, lower, upper)
            result = self._solver.solve(raise_error=False)
        if result.info.status_val != 1 or result.x is None:
            # Do not warm-start the next step from a failed iterate.
            self._solver.warm_start(x=np.zeros(self.n), y=np.zeros(self.n))
            raise SolverError(self.name, f"OSQP status {result.info.status!r}")
        return np.array(result.x, dtype=float)
