r"""Solver backends of the per-step controller (Sec. 2.4), chosen by name.

Every backend solves the same damped step problem as
:func:`oc_imitation.control.lagrange.quadratic_form`,

.. math::
    \min_{\dot\theta}\ \tfrac12 \dot\theta^T P \dot\theta + g^T \dot\theta
    \quad\text{s.t.}\quad \text{lower} \le \dot\theta \le \text{upper}\ \text{(optional)},

with :math:`P = W^\theta + J^T W^x J + \mu I` and :math:`g = J^T W^x d + W^\theta c`, which is
Eq. 8 subject to Eq. 7 with the sign slip of Eq. 8 resolved (see :mod:`.lagrange`). They
differ only in how the problem is solved:

* ``closed-form``: Eq. 13 (:func:`.lagrange.unconstrained_step`: Numba-compiled with the
  ``fast`` extra, else a LAPACK Cholesky solve); refuses bounds with a
  :class:`~oc_imitation.exceptions.BackendError`.
* ``casadi``: Eq. 8 s.t. Eq. 7 in (theta_dot, x_dot), the KKT system of the Lagrangian
  Eq. 9 (:mod:`.casadi_qp`); with bounds CasADi's ``osqp`` conic.
* ``osqp``: one persistent ``osqp.OSQP``, updated and warm-started per step (:mod:`.osqp_qp`).
* ``daqp``: Eq. 13 first, DAQP called directly only when a bound is violated (exact, the
  fastest bounded backend; :mod:`.daqp_qp`).
* ``proxqp``, ``quadprog``: ``qpsolvers`` dense, bounds as lb/ub (:mod:`.qpsolvers_qp`).

The contract of a backend is :class:`StepSolver`: an object built once for a problem size
(:func:`make_solver`), owned by its caller and re-solved every step with
:meth:`StepSolver.solve`, which returns a :class:`StepResult`. What every backend shares
is done once, by the base, around the backend's own :meth:`StepSolver._solve`:

1. the data are checked by the rules of :func:`.lagrange.check_step` (shapes, NaN or inf,
   negative weights, empty bounds), the same on every path, before any solver sees them:
   :class:`~oc_imitation.exceptions.StepDataError`;
2. Eq. 13 is solved (:func:`.lagrange.unconstrained_step`) and handed to ``_solve``: it is the
   answer when no bound is active, and tells whether one is (the step problem is strictly
   convex, so a bound is active exactly when Eq. 13's step leaves the box);
3. with inequality rows :math:`G \dot\theta \le h` (``rows``, e.g. the collision rows of
   :class:`~oc_imitation.control.collision.CollisionLimit`), the answer of step 2 is kept when
   it satisfies every row (it is then also the optimum with the rows: the problem is strictly
   convex); only when it breaks one is the step problem with the rows and the bounds solved,
   by the backend's own :meth:`StepSolver._solve_rows`, with the Tikhonov term
   :data:`ROW_DAMPING` added;
4. the answer must be finite (else
   :class:`~oc_imitation.exceptions.SolverError`, never ``None``) and is clipped into the
   bounds to remove an iterative solver's last rounding, so a bound is never exceeded.
"""

from __future__ import annotations

import abc
import importlib
import math
from typing import Any, ClassVar, NamedTuple

import numpy as np

from ..exceptions import BackendError, SolverError, StepDataError
from .lagrange import DEFAULT_DAMPING, OK, CheckedStep, Eq13, compiled_eq13, unconstrained_step
from .limits import Inequalities

#: Tikhonov term of a step with active inequality rows, relative to the mean of P's diagonal
#: (as the damping task of mink and pink): where the weights leave joints free (the null
#: space of J when no joint is weighted), a row would otherwise drive them to their bounds
#: to win the last micrometre of the task.
ROW_DAMPING = 1e-2

#: name -> (module, class) of every backend this package knows. The
#: modules are imported on first use, so that ``import oc_imitation`` stays light.
_REGISTRY: dict[str, tuple[str, str]] = {
    "closed-form": (__name__, "ClosedFormSolver"),
    "casadi": ("oc_imitation.control.casadi_qp", "CasadiSolver"),
    "osqp": ("oc_imitation.control.osqp_qp", "OsqpSolver"),
    "daqp": ("oc_imitation.control.daqp_qp", "DaqpSolver"),
    "proxqp": ("oc_imitation.control.qpsolvers_qp", "ProxqpSolver"),
    "quadprog": ("oc_imitation.control.qpsolvers_qp", "QuadprogSolver"),
}


class StepResult(NamedTuple):
    """One solved control step (:meth:`StepSolver.solve`).

    Attributes
    ----------
    theta_dot : array, shape (n,)
        The step [rad per step], finite and within the bounds when bounds were given.
    bounds_active : bool
        Whether a bound is active at the solution, i.e. the step differs from Eq. 13's;
        ``theta_dot == lower`` and ``theta_dot == upper`` then give the active set (with
        active rows: whether the step ends on a bound).
    rows_active : bool
        Whether the step was solved with the inequality rows (the step without them broke
        one).
    """

    theta_dot: np.ndarray
    bounds_active: bool
    rows_active: bool = False


class StepSolver(abc.ABC):
    """The contract of a solver backend: one control step, for a fixed size (n joints, m rows).

    Subclasses declare their capabilities as class attributes and implement
    :meth:`_solve`; :meth:`solve` (not to be overridden) checks the data, solves Eq. 13 and
    checks the answer for all of them (see :mod:`.backends`). An instance may keep state
    between steps (a warm start): it belongs to the caller that built it.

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
    compiled : bool, optional
        Solve Eq. 13 with the Numba kernel (:func:`.lagrange.compiled_eq13`); default: when
        it is available. False forces the NumPy/LAPACK path.
    """

    #: Whether bounds on theta_dot are honoured (else :meth:`solve` refuses them).
    supports_bounds: ClassVar[bool] = True
    #: Whether answers are exact up to rounding (closed form, active-set solvers) rather
    #: than within an iterative solver's tolerance.
    exact: ClassVar[bool] = False

    def __init__(self, name: str, n: int, m: int, damping: float = DEFAULT_DAMPING,
                 compiled: bool | None = None) -> None:
        self.name = name
        self.n = int(n)
        self.m = int(m)
        if self.n < 1 or self.m < 0:
            raise StepDataError("J", f"a step needs n >= 1 joints and m >= 0 task rows, got "
                                f"n = {n}, m = {m}")
        self.damping = float(damping)
        self._kernel = compiled_eq13() if compiled is None or compiled else None
        if compiled and self._kernel is None:
            raise BackendError("backend", "the compiled Eq. 13 needs Numba (the 'fast' extra)")
        self._upper = np.full(self.n, np.inf)
        self._lower = -self._upper
        self._eq13 = Eq13(self.damping, self._kernel, self.name)

    @property
    def compiled(self) -> bool:
        """Whether Eq. 13 runs through the Numba kernel."""
        return self._kernel is not None

    def solve(self, J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
              W_x: np.ndarray, lower: np.ndarray | None = None,
              upper: np.ndarray | None = None, rows: Inequalities | None = None) -> StepResult:
        r"""One step theta_dot of Eq. 8 s.t. Eq. 7, optionally within bounds and rows.

        Parameters
        ----------
        J : array, shape (m, n)
            Task Jacobian (Eq. 7).
        c : array, shape (n,)
            theta(t-1) - theta_d(t) [rad].
        d : array, shape (m,)
            x(t-1) - x_d(t) [m].
        W_theta : array, shape (n,)
            Joint weights, the diagonal of Eq. 6 (>= 0).
        W_x : array, shape (m,)
            Task weights, the diagonal of Eq. 6 (>= 0).
        lower, upper : array, shape (n,), optional
            Bounds on theta_dot [rad per step]; a missing one (or an infinite entry) is no
            bound.
        rows : Inequalities, optional
            Rows :math:`G \dot\theta \le h`, G (k, n) and h (k,) (step 3 of
            :mod:`.backends`); None or k = 0: none.

        Returns
        -------
        StepResult
            ``theta_dot`` within the bounds when given, and within the rows up to the
            backend's tolerance when they were active.

        Raises
        ------
        BackendError
            Bounds were given to a backend that cannot honour them.
        StepDataError
            The data break a rule of :func:`.lagrange.check_step`, or the rows are not
            finite arrays of shapes (k, n) and (k,).
        SolverError
            No finite solution (with active rows: none that satisfies them within the
            bounds).
        """
        if rows is None:
            fast = self.fast_step(J, c, d, W_theta, W_x, lower, upper)
            if fast is not None:
                return StepResult(fast[0], fast[1])
        checked = None if rows is None or not len(rows.h) else _checked_rows(rows, self.n)
        rowed = checked is not None
        bounded = lower is not None or upper is not None
        if bounded:
            if not self.supports_bounds and not rowed:
                raise BackendError("backend", f"{self.name!r} cannot honour bounds on theta_dot; "
                                   f"choose one of {', '.join(bounded_backends())}")
            lower = self._lower if lower is None else lower
            upper = self._upper if upper is None else upper
        step = unconstrained_step(J, c, d, W_theta, W_x, lower, upper, self._eq13)
        theta_dot = self._solve(step) if step.inside or self.supports_bounds else None
        if checked is not None and (theta_dot is None or checked.violated_by(theta_dot)):
            theta_dot = self._solve_rows(step, checked)
            if theta_dot is None or not math.isfinite(theta_dot @ theta_dot):
                raise SolverError(self.name, "no finite solution with the inequality rows")
            if not bounded:
                return StepResult(theta_dot, False, True)
            np.clip(theta_dot, step.lower, step.upper, out=theta_dot)
            return StepResult(theta_dot, bool((theta_dot == step.lower).any()
                                              or (theta_dot == step.upper).any()), True)
        if theta_dot is step.theta_dot and step.inside:  # finite, checked within the bounds
            return StepResult(theta_dot, False)
        # One dot product tests every entry for NaN/inf (cheaper than isfinite().all()).
        if (theta_dot is None or np.shape(theta_dot) != (self.n,)
                or not math.isfinite(theta_dot @ theta_dot)):
            raise SolverError(self.name, "no finite solution")
        if bounded:
            # Iterative solvers stop within their tolerance; the clip removes that rounding.
            np.clip(theta_dot, step.lower, step.upper, out=theta_dot)
        return StepResult(theta_dot, not step.inside)

    def fast_step(self, J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                  W_x: np.ndarray, lower: np.ndarray | None,
                  upper: np.ndarray | None) -> tuple[np.ndarray, bool] | None:
        """Return the whole step without rows by one compiled call, or None (the base: None).

        A backend whose step (checks, Eq. 13 and its bounded solve) is one compiled kernel
        returns ``(theta_dot, bounds_active)`` as :meth:`solve` would; None hands the step to
        the common path of :meth:`solve` (data the kernel has no signature for, data the
        checks refuse, no solution: that path raises the error). Arguments as in
        :meth:`solve`.
        """
        return None

    @abc.abstractmethod
    def _solve(self, step: CheckedStep) -> np.ndarray:
        """Return the backend's step, from data already checked by :meth:`solve`.

        ``step`` holds the checked data (bounds None when none were given) and Eq. 13's step
        ``step.theta_dot``. Return ``step.theta_dot`` itself to answer with Eq. 13 (taken only
        when ``step.inside``), else a fresh array, shape (n,); raise
        :class:`~oc_imitation.exceptions.SolverError` on failure.
        """

    def _solve_rows(self, step: CheckedStep, rows: Inequalities) -> np.ndarray:
        r"""Return the backend's step with the rows :math:`G \dot\theta \le h` and the bounds.

        The problem is :meth:`row_form` of ``step``, subject to ``rows`` (G (k, n), h (k,),
        checked) and the bounds of ``step`` when it has them. Return a fresh array, shape
        (n,); raise :class:`~oc_imitation.exceptions.SolverError` when there is no solution.
        Every backend of the registry implements it; one that does not refuses rows.
        """
        raise BackendError("backend", f"{self.name!r} cannot honour inequality rows; choose "
                           f"one of {', '.join(available_backends())}")

    def row_form(self, step: CheckedStep) -> tuple[np.ndarray, np.ndarray, float]:
        """Return (P, g) of the step with rows and its Tikhonov term, shapes (n, n), (n,), [].

        :func:`.lagrange.quadratic_form` with the solver's damping plus :data:`ROW_DAMPING`
        times the mean of that P's diagonal (the third value is the whole term).
        """
        P, g = step.quadratic_form(self.damping)
        extra = ROW_DAMPING * float(P.trace()) / self.n
        P.flat[:: self.n + 1] += extra  # the diagonal
        return P, g, self.damping + extra


def _checked_rows(rows: Inequalities, n: int) -> Inequalities:
    """Return the rows as float arrays (k, n), (k,); a :class:`StepDataError` names ``rows``."""
    G, h = np.asarray(rows.G, dtype=float), np.asarray(rows.h, dtype=float)
    if G.shape != (len(h), n) or h.ndim != 1:
        raise StepDataError("rows", f"G has shape {G.shape} and h {h.shape}; expected (k, {n}) "
                            "and (k,)")
    if not math.isfinite(G.sum() + h.sum()):  # one sum: NaN or inf anywhere (or an overflow)
        raise StepDataError("rows", "NaN or inf in G or h; the rows must be finite")
    return Inequalities(G if G.flags.c_contiguous else np.ascontiguousarray(G), h)


class ClosedFormSolver(StepSolver):
    """Eq. 13 (:func:`.lagrange.unconstrained_step`); refuses bounds (use a QP backend).

    Eq. 13 has no inequalities: with rows (:meth:`StepSolver.solve`'s ``rows``) the bounds
    are accepted too, and a step that breaks a row or a bound is handed to the exact
    active-set path, DAQP (:class:`.daqp_qp.DaqpSolver`), which solves the step with the
    bounds and the rows. Eq. 13's step is kept whenever it is within both.
    """

    supports_bounds = False
    exact = True

    def __init__(self, name: str, n: int, m: int, damping: float = DEFAULT_DAMPING,
                 compiled: bool | None = None) -> None:
        super().__init__(name, n, m, damping, compiled)
        # a subclass with its own _solve takes the common path
        own = type(self)._solve is ClosedFormSolver._solve
        self._fast = self._kernel if own else None

    def fast_step(self, J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                  W_x: np.ndarray, lower: np.ndarray | None,
                  upper: np.ndarray | None) -> tuple[np.ndarray, bool] | None:
        """Eq. 13 by the compiled kernel alone when no bounds are given (else None)."""
        if self._fast is None or lower is not None or upper is not None:
            return None
        try:
            theta_dot, status = self._fast(J, c, d, W_theta, W_x, self.damping)
        except TypeError:  # data it has no signature for: the common path converts them
            return None
        return (theta_dot, False) if status == OK else None

    def _solve(self, step: CheckedStep) -> np.ndarray:
        return step.theta_dot  # no bounds (refused by solve): Eq. 13 is the answer

    def _solve_rows(self, step: CheckedStep, rows: Inequalities) -> np.ndarray:
        from .daqp_qp import qp_with_rows

        return qp_with_rows(self.name, step, self.row_form(step)[:2], rows)


def backend_names() -> list[str]:
    """Return the names of every known backend.

    Names of every backend this package knows, installed or not, ``closed-form`` first
    (no backend module is imported).
    """
    return list(_REGISTRY)


def backend_installed(name: str) -> bool:
    """Whether the backend ``name`` is known and can run here; imports its module only."""
    if name not in _REGISTRY:
        return False
    if name == "closed-form":
        return True
    try:
        module = importlib.import_module(_REGISTRY[name][0])
    except ImportError:
        return False
    return bool(getattr(module, "is_available", lambda _n: True)(name))


def available_backends() -> list[str]:
    """Return the names of the backends that can run here.

    Names of the backends that can run here, ``closed-form`` first (imports every backend
    module; to check one name, :func:`backend_installed`).
    """
    return [name for name in _REGISTRY if backend_installed(name)]


def bounded_backends() -> list[str]:
    """Names of the installed backends that honour bounds on theta_dot."""
    return [name for name in available_backends() if name != "closed-form"]


def make_solver(name: str, n: int, m: int, **options: Any) -> StepSolver:
    """Build the solver ``name`` for n joints and m task rows; the caller owns it.

    Parameters
    ----------
    name : str
        One of :func:`available_backends`.
    n, m : int
        Problem size.
    **options
        ``damping``, ``compiled`` (see :class:`StepSolver`) and backend-specific settings
        (e.g. ``eps_abs`` for OSQP).

    Raises
    ------
    BackendError
        ``name`` is unknown or not installed; the message lists the available ones.
    """
    if not backend_installed(name):
        why = "is not installed" if name in _REGISTRY else "is unknown"
        raise BackendError("backend", f"solver backend {name!r} {why}; available: "
                           f"{', '.join(available_backends())}")
    module, cls = _REGISTRY[name]
    solver_cls = getattr(importlib.import_module(module), cls)
    return solver_cls(name, n, m, **options)


def solve_step(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
               W_x: np.ndarray, backend: str = "closed-form", lower: np.ndarray | None = None,
               upper: np.ndarray | None = None) -> np.ndarray:
    """One control step theta_dot (Sec. 2.4) with the named backend, array, shape (n,).

    A convenience for a single step: it builds a fresh solver (no state is shared with any
    other call, no warm start). A control loop builds one with :func:`make_solver` and
    calls its :meth:`StepSolver.solve`. Arguments, errors and result as there;
    c = theta(t-1) - theta_d(t) and d = x(t-1) - x_d(t).
    """
    shape = np.shape(J)
    if len(shape) != 2:
        raise StepDataError("J", f"has shape {shape}; expected a matrix (m, n)")
    m, n = shape
    return make_solver(backend, n, m).solve(J, c, d, W_theta, W_x, lower, upper).theta_dot
