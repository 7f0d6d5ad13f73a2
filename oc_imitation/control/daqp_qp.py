r"""The bounded step QP by DAQP called directly, after the exact closed-form shortcut.

The step problem (see :mod:`.backends`) is strictly convex, so its unique minimiser is the
unconstrained one of Eq. 13 whenever that already satisfies the bounds. Each step therefore
solves Eq. 13 first (:meth:`.lagrange.StepForm.solve`, 1-2 us) and calls DAQP, an exact
active-set solver, only when a bound is violated. This is not an approximation: both branches
return the QP's unique solution.

DAQP is called through ``daqp.solve`` with the joint bounds as its simple bounds (no
constraint rows); the ``qpsolvers`` wrapper would add about as much time as the solve itself.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import SolverError
from .backends import ClosedFormSolver
from .lagrange import DEFAULT_DAMPING

def is_available(name: str) -> bool:
    """Whether the ``daqp`` module imports (it is a dependency, so normally True)."""
    try:
        import daqp  # noqa: F401
    except ImportError:
        return False
    return True


class DaqpSolver(ClosedFormSolver):
    """Box-bounded step QP: Eq. 13 (the closed form's) when inside the bounds, else
    ``daqp.solve``.

    Parameters as in :class:`.backends.StepSolver`.
    """

    supports_bounds = True

    def __init__(self, name: str, n: int, m: int, damping: float = DEFAULT_DAMPING):
        super().__init__(name, n, m, damping)
        import daqp
        self._daqp_solve = daqp.solve
        self._A = np.zeros((0, self.n))
        self._sense = np.zeros(self.n, dtype=np.int32)
        #: How many solves went to DAQP (the rest were inside the bounds).
        self.n_qp = 0

    def _solve(self, J, c, d, W_theta, W_x, lower, upper) -> np.ndarray:
        self._inside = lower is None
        theta_dot = self._eq13(J, c, d, W_theta, W_x)  # finite, or a SolverError
        if lower is None:
            return theta_dot
        # theta_dot in [lower, upper] iff clipping leaves it unchanged: one comparison pass.
        self._inside = bool((np.clip(theta_dot, lower, upper) == theta_dot).all())
        if self._inside:
            return theta_dot
        return self.qp(*self._form(J, c, d, W_theta, W_x), lower, upper)

    def qp(self, P: np.ndarray, g: np.ndarray, lower: np.ndarray,
           upper: np.ndarray) -> np.ndarray:
        """DAQP on min 1/2 x^T P x + g^T x s.t. lower <= x <= upper, shapes (n, n), (n,).

        ``P`` and ``g`` must be finite (the callers have solved Eq. 13 with them first);
        infinite bounds are fine, DAQP reads anything beyond 1e30 as no bound.
        """
        self.n_qp += 1
        x, _, exitflag, _ = self._daqp_solve(P, g, self._A, upper, lower, self._sense)
        if exitflag < 1:
            raise SolverError(self.name, f"DAQP exit flag {exitflag}")
        return np.asarray(x, dtype=float)
