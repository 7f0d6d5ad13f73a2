r"""Solver backends of the per-step controller (Sec. 2.4), chosen by name.

Every backend solves the same damped step problem as
:func:`oc_imitation.control.lagrange.quadratic_form`,

.. math::
    \min_{\dot\theta}\ \tfrac12 \dot\theta^T P \dot\theta + g^T \dot\theta
    \quad\text{s.t.}\quad \text{lower} \le \dot\theta \le \text{upper}\ \text{(optional)},

with :math:`P = W^\theta + J^T W^x J + \mu I` and :math:`g = J^T W^x d + W^\theta c`, which is
Eq. 8 subject to Eq. 7 with the sign slip of Eq. 8 resolved (see :mod:`.lagrange`). They
differ only in how the problem is solved:

* ``closed-form``: Eq. 13 (:meth:`.lagrange.StepForm.solve`: Numba-compiled with the ``fast``
  extra, else a LAPACK Cholesky solve); refuses bounds with a
  :class:`~oc_imitation.exceptions.BackendError`.
* ``casadi``: Eq. 8 s.t. Eq. 7 in (theta_dot, x_dot), the KKT system of the Lagrangian
  Eq. 9 (:mod:`.casadi_qp`); with bounds CasADi's ``osqp`` conic.
* ``osqp``: one persistent ``osqp.OSQP``, updated and warm-started per step (:mod:`.osqp_qp`).
* ``daqp``: Eq. 13 first, DAQP called directly only when a bound is violated (exact, the
  fastest bounded backend; :mod:`.daqp_qp`).
* ``proxqp``, ``quadprog``: ``qpsolvers`` dense, bounds as lb/ub (:mod:`.qpsolvers_qp`).

A backend is an object built once for a problem size (:func:`make_solver`) and re-solved
every step with :meth:`StepSolver.solve`; nothing is rebuilt per call. The bounded
solution is clipped into the bounds to remove the solvers' last rounding, so a bound is
never exceeded. A failed solve raises :class:`~oc_imitation.exceptions.SolverError`; it never
returns ``None``.
"""

from __future__ import annotations

import importlib
import math
from typing import Any

import numpy as np

from ..exceptions import BackendError, SolverError
from .lagrange import DEFAULT_DAMPING, StepForm

#: name -> (module, class) of every backend this package knows. The
#: modules are imported on first use, so that ``import oc_imitation`` stays light.
_REGISTRY: dict[str, tuple[str, str]] = {
    "closed-form": (__name__, "ClosedFormSolver"),
    "casadi": ("oc_imitation.control.casadi_qp", "CasadiSolver"),
    "osqp": ("oc_imitation.control.osqp_qp", "OsqpSolver"),
    "daqp": ("oc_imitation.control.daqp_qp", "DaqpSolver"),
    "proxqp": ("oc_imitation.control.qpsolvers_qp", "QpsolversSolver"),
    "quadprog": ("oc_imitation.control.qpsolvers_qp", "QpsolversSolver"),
}


class StepSolver:
    """A persistent solver of one control step, for a fixed size (n joints, m task rows).

    Subclasses implement :meth:`_solve`; :meth:`solve` adds the checks shared by all.

    Parameters
    ----------
    name : str
        Registry name (one class may serve several, e.g. the ``qpsolvers`` ones).
    n : int
        Number of joints.
    m : int
        Number of task rows (3 per end effector).
    damping : float
        Tikhonov term mu of :func:`.lagrange.quadratic_form`.
    """

    #: Whether bounds on theta_dot are honoured.
    supports_bounds: bool = True
    #: Set by ``_solve`` when its answer is exactly within the bounds (no clip needed).
    _inside: bool = False

    def __init__(self, name: str, n: int, m: int, damping: float = DEFAULT_DAMPING):
        self.name = name
        self.n = int(n)
        self.m = int(m)
        self.damping = float(damping)

    def solve(self, J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
              W_x: np.ndarray, lower: np.ndarray | None = None,
              upper: np.ndarray | None = None) -> np.ndarray:
        """One step theta_dot of Eq. 8 s.t. Eq. 7, optionally within bounds.

        Parameters
        ----------
        J : array, shape (m, n)
            Task Jacobian (Eq. 7).
        c : array, shape (n,)
            theta(t-1) - theta_d(t) [rad].
        d : array, shape (m,)
            x(t-1) - x_d(t) [m].
        W_theta : array, shape (n,) or (n, n)
            Joint weights.
        W_x : array, shape (m,) or (m, m)
            Task weights.
        lower, upper : array, shape (n,), optional
            Bounds on theta_dot [rad per step]; both or neither.

        Returns
        -------
        theta_dot : array, shape (n,)
            [rad per step], within the bounds when given.

        Raises
        ------
        BackendError
            Bounds were given to a backend that cannot honour them.
        SolverError
            The solver did not return a finite solution.
        """
        bounded = lower is not None or upper is not None
        if bounded:
            if not self.supports_bounds:
                raise BackendError("backend", f"{self.name!r} cannot honour bounds on theta_dot; "
                                   f"choose one of {', '.join(bounded_backends())}")
            lower = np.full(self.n, -np.inf) if lower is None else np.asarray(lower, dtype=float)
            upper = np.full(self.n, np.inf) if upper is None else np.asarray(upper, dtype=float)
        theta_dot = self._solve(J, c, d, W_theta, W_x, lower, upper)
        # One dot product tests every entry for NaN/inf (cheaper than isfinite().all()).
        if theta_dot is None or not math.isfinite(theta_dot @ theta_dot):
            raise SolverError(self.name, "no finite solution")
        if bounded and not self._inside:
            # The solvers stop within their tolerance; the clip removes that last rounding.
            np.clip(theta_dot, lower, upper, out=theta_dot)
        return theta_dot

    def _solve(self, J, c, d, W_theta, W_x, lower, upper) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def _require_finite(self, *arrays: np.ndarray) -> None:
        """Refuse NaN/inf problem data before an iterative solver sees it.

        OSQP rejects such an update with a printed error and then solves the stale
        problem; ProxQP iterates to its iteration limit (seconds). Both must fail at once.
        """
        if not all(np.isfinite(a).all() for a in arrays):
            raise SolverError(self.name, "non-finite problem data (NaN or inf in J, c, d or W)")


class ClosedFormSolver(StepSolver):
    """Eq. 13 (:meth:`.lagrange.StepForm.solve`); refuses bounds (use a QP backend for those)."""

    supports_bounds = False

    def __init__(self, name: str, n: int, m: int, damping: float = DEFAULT_DAMPING):
        super().__init__(name, n, m, damping)
        self._form = StepForm(self.n, self.m, self.damping)

    def solve(self, J, c, d, W_theta, W_x, lower=None, upper=None) -> np.ndarray:
        # The control loop's hot path: straight to Eq. 13, which checks finiteness itself.
        if lower is None and upper is None:
            return self._eq13(J, c, d, W_theta, W_x)
        return super().solve(J, c, d, W_theta, W_x, lower, upper)

    def _solve(self, J, c, d, W_theta, W_x, lower, upper) -> np.ndarray:
        return self._eq13(J, c, d, W_theta, W_x)  # bounds were refused before this point

    def _eq13(self, J, c, d, W_theta, W_x) -> np.ndarray:
        """Eq. 13, finite, or a :class:`SolverError` naming this backend."""
        try:
            return self._form.solve(J, c, d, W_theta, W_x)
        except np.linalg.LinAlgError as exc:  # P singular, or NaN/inf in J, c, d or W
            raise SolverError(self.name, f"Eq. 13 failed: {exc}") from None


def _installed(name: str) -> bool:
    if name == "closed-form":
        return True
    try:
        module = importlib.import_module(_REGISTRY[name][0])
    except ImportError:
        return False
    return bool(getattr(module, "is_available", lambda _n: True)(name))


def available_backends() -> list[str]:
    """Names of the backends that can run here, ``closed-form`` first."""
    return [name for name in _REGISTRY if _installed(name)]


def bounded_backends() -> list[str]:
    """Names of the installed backends that honour bounds on theta_dot."""
    return [name for name in available_backends() if name != "closed-form"]


def make_solver(name: str, n: int, m: int, **options: Any) -> StepSolver:
    """Build the persistent solver ``name`` for n joints and m task rows.

    Parameters
    ----------
    name : str
        One of :func:`available_backends`.
    n, m : int
        Problem size.
    **options
        ``damping`` and backend-specific settings (e.g. ``eps_abs`` for OSQP).

    Raises
    ------
    BackendError
        ``name`` is unknown or not installed; the message lists the available ones.
    """
    if name not in _REGISTRY or not _installed(name):
        why = "is not installed" if name in _REGISTRY else "is unknown"
        raise BackendError("backend", f"solver backend {name!r} {why}; available: "
                           f"{', '.join(available_backends())}")
    module, cls = _REGISTRY[name]
    solver_cls = getattr(importlib.import_module(module), cls)
    return solver_cls(name, n, m, **options)


_CACHE: dict[tuple[str, int, int], StepSolver] = {}


def solve_step(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
               W_x: np.ndarray, backend: str = "closed-form", lower: np.ndarray | None = None,
               upper: np.ndarray | None = None) -> np.ndarray:
    """One control step theta_dot (Sec. 2.4) with the named backend.

    A convenience over :func:`make_solver`: solver objects are cached per
    (backend, n, m), so repeated calls re-solve rather than rebuild. Arguments and
    result as in :meth:`StepSolver.solve`; c = theta(t-1) - theta_d(t) and
    d = x(t-1) - x_d(t).
    """
    m, n = np.shape(J)
    key = (backend, n, m)
    solver = _CACHE.get(key)
    if solver is None:
        solver = _CACHE[key] = make_solver(backend, n, m)
    return solver.solve(J, c, d, W_theta, W_x, lower, upper)
