r"""The step as the paper states it: Eq. 8 subject to Eq. 7, as a CasADi QP in (theta_dot, x_dot).

The variables are :math:`z = (\dot\theta, \dot x)` and the cost is Eq. 8 (sign slip resolved,
see :mod:`.lagrange`) plus the damping of :func:`.lagrange.quadratic_form`:

.. math::
    \min_z\ \tfrac12 (\dot\theta + c)^T W^\theta (\dot\theta + c)
          + \tfrac12 (\dot x + d)^T W^x (\dot x + d) + \tfrac{\mu}{2}\lVert\dot\theta\rVert^2
    \quad\text{s.t.}\quad \dot x - J\dot\theta = 0 \ \text{(Eq. 7)}.

* **Without bounds** the stationarity conditions of the Lagrangian of Eq. 9 (Eqs. 10-11) form
  the linear KKT system

  .. math::
      \begin{pmatrix} W^\theta + \mu I & 0 & -J^T \\ 0 & W^x & I \\ -J & I & 0 \end{pmatrix}
      \begin{pmatrix} \dot\theta \\ \dot x \\ \lambda \end{pmatrix}
      = -\begin{pmatrix} W^\theta c \\ W^x d \\ 0 \end{pmatrix},

  built once as a CasADi function (QR linear solver). Eliminating :math:`\dot x` and
  :math:`\lambda = -W^x(J\dot\theta + d)` gives Eq. 12 and hence Eq. 13.
* **With bounds** on theta_dot it is the inequality-constrained QP, solved by CasADi's
  ``osqp`` conic plugin (built once, warm-started from the previous step with
  ``warm_start_primal``/``warm_start_dual``).
* **With inequality rows** :math:`G\dot\theta \le h` (a step that breaks one, see
  :mod:`.backends`) the rows are stacked below Eq. 7 in the conic's constraints,
  :math:`-\infty \le (G\ 0)\,z \le h`; one conic per number of rows, built when first
  needed.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import casadi
import numpy as np

from ..exceptions import SolverError
from .backends import StepSolver
from .lagrange import DEFAULT_DAMPING, CheckedStep
from .limits import Inequalities

#: Settings of the OSQP conic, overridable through ``make_solver("casadi", n, m, osqp={...})``.
#: Polishing is off for the reasons given in :mod:`.osqp_qp`.
DEFAULT_OSQP: dict[str, Any] = {"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": False,
                                "max_iter": 20000, "verbose": False}


def is_available(name: str) -> bool:
    """Whether CasADi has its ``osqp`` conic plugin here."""
    return bool(casadi.has_conic("osqp"))


class KKTSolution(NamedTuple):
    """Solution of the equality-constrained step (Eqs. 9-11).

    Attributes
    ----------
    theta_dot : array, shape (n,)
    x_dot : array, shape (m,)
        Equals J theta_dot (Eq. 7).
    lam : array, shape (m,)
        Lagrange multipliers lambda of Eq. 9.
    """

    theta_dot: np.ndarray
    x_dot: np.ndarray
    lam: np.ndarray


class CasadiSolver(StepSolver):
    """CasADi solver of the step in (theta_dot, x_dot) (see :mod:`.backends`)."""

    exact = False  # exact without bounds (a linear solve); with bounds OSQP's tolerance

    def __init__(self, name: str, n: int, m: int, damping: float = DEFAULT_DAMPING,
                 compiled: bool | None = None, osqp: dict[str, Any] | None = None) -> None:
        super().__init__(name, n, m, damping, compiled)
        J = casadi.MX.sym("J", m, n)
        W_theta = casadi.MX.sym("W_theta", n, n)
        W_x = casadi.MX.sym("W_x", m, m)
        c = casadi.MX.sym("c", n)
        d = casadi.MX.sym("d", m)
        K = casadi.blockcat([[W_theta + damping * casadi.MX.eye(n), casadi.MX(n, m), -J.T],
                             [casadi.MX(m, n), W_x, casadi.MX.eye(m)],
                             [-J, casadi.MX.eye(m), casadi.MX(m, m)]])
        # LAPACK's QR scales its Householder norms; CasADi's own "qr" squares entries and
        # returns NaN for weights below ~1e-154 (0/0 after underflow).
        z = casadi.solve(K, -casadi.vertcat(W_theta @ c, W_x @ d, casadi.MX(m, 1)), "lapackqr")
        self._kkt = casadi.Function("eq9_kkt", [J, c, d, W_theta, W_x],
                                    [z[:n], z[n:n + m], z[n + m:]])
        nz = n + m
        self._osqp = {**DEFAULT_OSQP, **(osqp or {})}
        self._qp = self._conic(0)
        self._row_qps: dict[int, casadi.Function] = {}
        # Constant parts of the QP data, filled in place per step.
        self._H = np.zeros((nz, nz))
        self._A = np.hstack([np.zeros((m, n)), np.eye(m)])
        self._g = np.zeros(nz)
        self._lbx = np.full(nz, -np.inf)
        self._ubx = np.full(nz, np.inf)
        self._warm: dict[str, Any] = {}

    def _conic(self, k: int) -> casadi.Function:
        """Build the OSQP conic in z = (theta_dot, x_dot): Eq. 7 and k inequality rows below it."""
        nz = self.n + self.m
        return casadi.conic(f"eq8_qp_{k}", "osqp",
                            {"h": casadi.Sparsity.dense(nz, nz),
                             "a": casadi.Sparsity.dense(self.m + k, nz)},
                            {"osqp": self._osqp, "warm_start_primal": True,
                             "warm_start_dual": True, "error_on_fail": False})

    def kkt(self, J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
            W_x: np.ndarray) -> KKTSolution:
        """Solve the KKT system of Eq. 9 (no bounds); shapes as in :meth:`StepSolver.solve`."""
        out = self._kkt(J, c, d, np.diag(W_theta), np.diag(W_x))
        return KKTSolution(*(np.asarray(v, dtype=float).ravel() for v in out))

    def _solve(self, step: CheckedStep) -> np.ndarray:
        J, c, d, W_theta, W_x, lower, upper = (step.J, step.c, step.d, step.W_theta, step.W_x,
                                               step.lower, step.upper)
        if (lower is None or upper is None
                or not (np.isfinite(lower).any() or np.isfinite(upper).any())):
            return self.kkt(J, c, d, W_theta, W_x).theta_dot
        self._fill(step, self.damping)
        try:
            out = self._qp(h=self._H, g=self._g, a=self._A, lba=0.0, uba=0.0, lbx=self._lbx,
                           ubx=self._ubx, **self._warm)
        except RuntimeError as exc:  # CasADi reports a plugin's failure this way
            self._warm = {}
            raise SolverError(self.name, str(exc).strip().splitlines()[-1]) from None
        self._warm = {}
        self._check(self._qp)
        self._warm = {"x0": out["x"], "lam_x0": out["lam_x"], "lam_a0": out["lam_a"]}
        return np.asarray(out["x"], dtype=float).ravel()[:self.n]

    def _solve_rows(self, step: CheckedStep, rows: Inequalities) -> np.ndarray:
        n, m, k = self.n, self.m, len(rows.h)
        damping = self.row_form(step)[2]
        qp = self._row_qps.get(k)
        if qp is None:
            qp = self._row_qps[k] = self._conic(k)
        self._fill(step, damping)
        A = np.vstack([self._A, np.hstack([rows.G, np.zeros((k, m))])])
        try:
            out = qp(h=self._H, g=self._g, a=A, lba=np.concatenate([np.zeros(m),
                                                                    np.full(k, -np.inf)]),
                     uba=np.concatenate([np.zeros(m), rows.h]), lbx=self._lbx, ubx=self._ubx)
        except RuntimeError as exc:
            raise SolverError(self.name, str(exc).strip().splitlines()[-1]) from None
        self._check(qp)
        return np.asarray(out["x"], dtype=float).ravel()[:n]

    def _fill(self, step: CheckedStep, damping: float) -> None:
        """Write the step's QP data (Tikhonov term ``damping``) into the constant arrays."""
        n = self.n
        self._H[:n, :n] = np.diag(step.W_theta + damping)
        self._H[n:, n:] = np.diag(step.W_x)
        self._A[:, :n] = -step.J
        self._g[:n] = step.W_theta * step.c
        self._g[n:] = step.W_x * step.d
        self._lbx[:n] = -np.inf if step.lower is None else step.lower
        self._ubx[:n] = np.inf if step.upper is None else step.upper

    def _check(self, qp: casadi.Function) -> None:
        """Raise :class:`SolverError` unless the conic ``qp`` succeeded."""
        stats = qp.stats()
        if not stats.get("success", False):
            raise SolverError(self.name, f"CasADi osqp conic status {stats.get('return_status')!r}")
