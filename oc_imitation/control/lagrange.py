r"""The optimal controller of Sec. 2.4: one step of Eq. 8 subject to Eq. 7, solved by Eq. 13.

With :math:`c = \theta(t-1) - \theta^d(t)` and :math:`d = x(t-1) - x^d(t)`, the step
:math:`\dot\theta` minimises

.. math::
    H(\dot\theta, \dot x) = \tfrac12 (\dot\theta + c)^T W^\theta (\dot\theta + c)
                          + \tfrac12 (\dot x + d)^T W^x (\dot x + d)
    \quad\text{s.t.}\quad \dot x = J \dot\theta,

whose Lagrange solution (Eqs. 9-12) is Eq. 13:

.. math::
    \dot\theta^* = -(W^\theta + J^T W^x J)^{-1} (J^T W^x d + W^\theta c).

Printed slips resolved here:

* Eq. 8 prints :math:`(\dot\theta - c)` and :math:`(\dot x - d)`. Since
  :math:`\theta(t) - \theta^d(t) = \dot\theta + c`, the consistent terms carry a plus sign,
  which is what Eqs. 12 and 13 use; this module follows Eqs. 12-13.
* Sec. 2.4 calls J "a 4 x 3 matrix"; for n = 4 joints and a 3-D hand it is 3 x 4
  (m x n, rows are task coordinates), as everywhere in this package.

A damping term :math:`\tfrac{\mu}{2}\lVert\dot\theta\rVert^2` (``damping``, default
:data:`DEFAULT_DAMPING`) is added to the cost so that the Hessian stays positive definite when
some joint weights are zero at a singular configuration. It is a plain (not squared) Tikhonov
term, small enough not to move any well-posed solution beyond 1e-8 relative. Every backend of
:mod:`oc_imitation.control` solves this same damped problem, so they can be compared exactly.

The weights are the diagonals of Eq. 6 (:func:`~oc_imitation.metric.cost.controller_weights`),
given as vectors. Eq. 12 is written once per representation: :func:`_eq12_sums` for one step
(compiled by Numba for :func:`quadratic_form`, which the QP backends use, and inside the Eq. 13
kernel) and :func:`quadratic_form_batch` for many steps at once (the lockstep path of
:mod:`.batched`, and :func:`quadratic_form` without Numba). The rules a step's data must
follow are written once too, in :func:`check_step`. :func:`eq13_step` runs as plain NumPy or,
with the ``fast`` extra, compiled by Numba from the same source (:func:`compiled_eq13`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

from ..exceptions import SolverError, StepDataError
from ..fast import numba_module as _numba

#: Tikhonov damping mu added to the Hessian (units of the joint weights, per rad^2).
DEFAULT_DAMPING = 1e-9

#: The step data in the order :func:`check_step` numbers them.
STEP_ARGUMENTS = ("J", "c", "d", "W_theta", "W_x", "lower", "upper")

# Status codes of check_step and eq13_step (small ints: the compiled kernel returns them).
OK = 0            #: valid data; Eq. 13's step is within the bounds
OUTSIDE = 1       #: valid data; Eq. 13's step leaves the bounds (a bounded QP is needed)
NO_SOLUTION = 2   #: valid data but Eq. 13 has no finite solution
SHAPES = 3        #: the shapes do not match
NON_FINITE = 10   #: + index into STEP_ARGUMENTS: NaN or inf (bounds: NaN)
NEGATIVE = 20     #: + index into STEP_ARGUMENTS: a negative weight
EMPTY_BOX = 30    #: lower > upper somewhere, or a bound at the wrong infinity


def quadratic_form(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                   W_x: np.ndarray, damping: float = DEFAULT_DAMPING) -> tuple[np.ndarray, np.ndarray]:
    r"""Eq. 12 for one step: the step's cost as a QP in :math:`\dot\theta` alone.

    :math:`H(\dot\theta) = \tfrac12 \dot\theta^T P \dot\theta + g^T \dot\theta + \text{const}` with
    :math:`P = W^\theta + J^T W^x J + \mu I` and :math:`g = J^T W^x d + W^\theta c`.

    The sums are written once, in :func:`_eq12_sums`, which Numba compiles (the kernel of
    :func:`eq13_step` runs the same code); without Numba this is the batch form
    :func:`quadratic_form_batch` for one step. The data are not checked here
    (:func:`check_step` does that).

    Parameters
    ----------
    J : array, shape (m, n)
        Task Jacobian (Eq. 7).
    c : array, shape (n,)
        :math:`\theta(t-1) - \theta^d(t)` [rad].
    d : array, shape (m,)
        :math:`x(t-1) - x^d(t)` [m].
    W_theta : array, shape (n,)
        Diagonal of the joint weights (Eq. 6) [rad^-2].
    W_x : array, shape (m,)
        Diagonal of the task weights (Eq. 6) [m^-2].
    damping : float
        Tikhonov term mu added to the diagonal of P.

    Returns
    -------
    P : array, shape (n, n)
        Symmetric positive-definite Hessian.
    g : array, shape (n,)
        Linear term.
    """
    compiled = _compiled_eq12()
    if compiled is not None:
        return compiled(J, c, d, W_theta, W_x, damping)
    P, g = quadratic_form_batch(J[None], c[None], d[None], W_theta, W_x, damping)
    return P[0], g[0]


def _eq12_sums(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
               W_x: np.ndarray, damping: float = DEFAULT_DAMPING) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 12's P and g as explicit sums, for Numba (on 8 x 8 a loop beats a BLAS call)."""
    m, n = J.shape
    P = np.empty((n, n))
    g = np.empty(n)
    for i in range(n):
        s = W_theta[i] * c[i]
        for k in range(m):
            s += J[k, i] * W_x[k] * d[k]
        g[i] = s
        for j in range(i + 1):
            s = 0.0
            for k in range(m):
                s += J[k, i] * W_x[k] * J[k, j]
            P[i, j] = s
            P[j, i] = s
        P[i, i] += W_theta[i] + damping
    return P, g


def quadratic_form_batch(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                         W_x: np.ndarray,
                         damping: float = DEFAULT_DAMPING) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 12 for B steps at once (:func:`quadratic_form` with a leading batch axis).

    Parameters
    ----------
    J : array, shape (B, m, n)
    c : array, shape (B, n)
    d : array, shape (B, m)
    W_theta : array, shape (n,)
        Shared by the B steps.
    W_x : array, shape (m,)
    damping : float

    Returns
    -------
    P : array, shape (B, n, n)
    g : array, shape (B, n)
    """
    JW = np.swapaxes(J, 1, 2) * W_x
    P = JW @ J
    P += np.diag(W_theta + damping)
    g = (JW @ d[:, :, None])[:, :, 0]
    g += W_theta * c
    return P, g


def check_step(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
               W_x: np.ndarray, lower: np.ndarray | None = None,
               upper: np.ndarray | None = None) -> int:
    """Check a step's data by the rules of every backend; a status code (:data:`OK` if met).

    Shapes (m, n), (n,), (m,), (n,), (m,), (n,), (n,); every entry of J, c, d and the weights
    finite; weights >= 0; bounds (both or neither) not NaN, ``lower <= upper``,
    ``lower < inf`` and ``upper > -inf`` (an infinite bound on the open side means no bound).
    Written for NumPy and Numba alike (the compiled kernel runs this same code; without
    bounds it compiles without their checks); :func:`step_data_error` turns a code into the
    error.
    """
    m, n = J.shape
    if c.shape[0] != n or d.shape[0] != m or W_theta.shape[0] != n or W_x.shape[0] != m:
        return SHAPES
    if lower is not None and upper is not None and (lower.shape[0] != n or upper.shape[0] != n):
        return SHAPES
    # The common case in a few reductions (loops when compiled): a NaN or inf anywhere makes
    # the sum non-finite, a NaN bound or an empty box makes min(upper - lower) NaN or
    # negative. Only when that fails (or a sum overflows) are the arguments told apart.
    if n == 0 or (np.isfinite(J.sum() + c.sum() + d.sum() + W_theta.sum() + W_x.sum())
                  and W_theta.min() >= 0.0 and (m == 0 or W_x.min() >= 0.0)
                  and (lower is None or upper is None or (upper - lower).min() >= 0.0)):
        return OK
    if not np.isfinite(J).all():
        return NON_FINITE
    if not np.isfinite(c).all():
        return NON_FINITE + 1
    if not np.isfinite(d).all():
        return NON_FINITE + 2
    if not np.isfinite(W_theta).all():
        return NON_FINITE + 3
    if not np.isfinite(W_x).all():
        return NON_FINITE + 4
    if lower is not None and upper is not None:
        if np.isnan(lower).any():
            return NON_FINITE + 5
        if np.isnan(upper).any():
            return NON_FINITE + 6
    if (W_theta < 0.0).any():
        return NEGATIVE + 3
    if (W_x < 0.0).any():
        return NEGATIVE + 4
    if lower is not None and upper is not None and not (
            np.all(lower <= upper) and np.all(lower < np.inf) and np.all(upper > -np.inf)):
        return EMPTY_BOX
    return OK


def _spd_solve(P: np.ndarray, g: np.ndarray) -> np.ndarray:
    """:math:`P^{-1} g` by LAPACK ``dposv`` (Cholesky), overwriting ``P`` and ``g``.

    ``dposv`` straight from LAPACK skips the Python-level checks of
    ``scipy.linalg.cho_factor`` + ``cho_solve``, which cost more than the solve. Compiled,
    Numba's ``np.linalg.solve`` takes its place (see :func:`compiled_eq13`).

    Raises
    ------
    numpy.linalg.LinAlgError
        ``P`` is not positive definite.
    """
    _, x, info = _dposv(P, g, 0, 1, 1)  # lower=0, overwrite_a, overwrite_b, positional (keywords cost time)
    if info != 0:
        raise np.linalg.LinAlgError(f"dposv info={info}: P is not positive definite")
    return x


def eq13_step(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
              W_x: np.ndarray, damping: float, lower: np.ndarray | None = None,
              upper: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Eq. 13 on checked data: :func:`check_step`, :func:`quadratic_form`, one SPD solve.

    Arguments as in :func:`quadratic_form`, with the bounds ``lower``, ``upper`` (n,)
    [rad per step], both or neither. Written for NumPy and Numba alike.

    Returns
    -------
    theta_dot : array, shape (n,)
        Eq. 13's step [rad per step] (meaningful for :data:`OK` and :data:`OUTSIDE`).
    status : int
        :data:`OK` (within the bounds), :data:`OUTSIDE`, :data:`NO_SOLUTION` or the
        :func:`check_step` code of the data's problem.

    Raises
    ------
    numpy.linalg.LinAlgError
        ``P`` is singular (e.g. zero weights and no damping).
    """
    status = check_step(J, c, d, W_theta, W_x, lower, upper)
    if status != OK:
        return np.zeros(0), status
    P, g = quadratic_form(J, c, d, W_theta, W_x, damping)
    theta_dot = -_spd_solve(P, g)
    if not np.isfinite(theta_dot.sum()):  # NaN, inf, or entries so large their sum overflows
        return theta_dot, NO_SOLUTION
    if (lower is not None and upper is not None and theta_dot.shape[0]
            and not ((theta_dot - lower).min() >= 0.0 and (upper - theta_dot).min() >= 0.0)):
        return theta_dot, OUTSIDE
    return theta_dot, OK


class CheckedStep(NamedTuple):
    """A step's data that passed :func:`check_step`, with Eq. 13's step (:func:`unconstrained_step`).

    Attributes
    ----------
    J : array, shape (m, n)
    c, W_theta : array, shape (n,)
    d, W_x : array, shape (m,)
        As in :func:`quadratic_form`, as float arrays.
    lower, upper : array, shape (n,), or None
        Bounds on theta_dot [rad per step] (+-inf entries: no bound there); None without bounds.
    theta_dot : array, shape (n,)
        Eq. 13's unconstrained minimiser [rad per step], finite.
    inside : bool
        ``theta_dot`` is within the bounds, hence also the bounded QP's unique solution (the
        step problem is strictly convex); when False a bound is active at that solution.
    """

    J: np.ndarray
    c: np.ndarray
    d: np.ndarray
    W_theta: np.ndarray
    W_x: np.ndarray
    lower: np.ndarray | None
    upper: np.ndarray | None
    theta_dot: np.ndarray
    inside: bool

    def quadratic_form(self, damping: float) -> tuple[np.ndarray, np.ndarray]:
        """(P, g) of Eq. 12 for these data (:func:`quadratic_form`)."""
        return quadratic_form(self.J, self.c, self.d, self.W_theta, self.W_x, damping)


def step_data_error(status: int, arrays: tuple[np.ndarray | None, ...]) -> StepDataError:
    """Return the error of a :func:`check_step` code, naming the argument and the entries at fault.

    ``arrays`` are the step data in the order of :data:`STEP_ARGUMENTS`.
    """
    if status == SHAPES:
        got = ", ".join(f"{a} {None if x is None else np.shape(x)}"
                        for a, x in zip(STEP_ARGUMENTS, arrays, strict=True))
        return StepDataError("step", f"shapes do not match: {got}; expected J (m, n), "
                             "c, W_theta, lower and upper (n,), d and W_x (m,)")
    if status == EMPTY_BOX:
        lower, upper = np.asarray(arrays[5]), np.asarray(arrays[6])
        bad = np.flatnonzero((lower > upper) | (lower == np.inf) | (upper == -np.inf))
        return StepDataError("lower, upper", f"the bounds leave no step for joint(s) "
                             f"{bad.tolist()} (lower {lower[bad].tolist()}, upper "
                             f"{upper[bad].tolist()}); each needs lower <= upper")
    name = STEP_ARGUMENTS[status % 10]
    x = np.asarray(arrays[status % 10])
    if status >= NEGATIVE:
        bad = np.flatnonzero(x.ravel() < 0)
        return StepDataError(name, f"negative weight(s) at {bad.tolist()}; weights must be "
                             ">= 0")
    bad = np.flatnonzero(~np.isfinite(x.ravel()) if status % 10 < 5 else np.isnan(x.ravel()))
    what = "NaN" if status % 10 >= 5 else "NaN or inf"
    return StepDataError(name, f"{what} at flat index {bad[:5].tolist()}"
                         f"{' ...' if len(bad) > 5 else ''}; the step data must be finite")


def as_step_arrays(J: object, c: object, d: object, W_theta: object, W_x: object,
                   lower: object, upper: object) -> tuple:
    """Convert the step data to float arrays.

    Return the step data as float arrays of the right dimensions (bounds may stay None), or a
    :class:`StepDataError`.
    """
    arrays: list = []
    for name, x, ndim in zip(STEP_ARGUMENTS, (J, c, d, W_theta, W_x, lower, upper),
                             (2, 1, 1, 1, 1, 1, 1), strict=True):
        if x is None and name in ("lower", "upper"):  # no bounds
            arrays.append(None)
            continue
        try:
            a = np.asarray(x, dtype=float)
        except (TypeError, ValueError) as exc:
            raise StepDataError(name, f"not an array of numbers ({exc})") from None
        if a.ndim != ndim:
            kind = "a matrix (m, n)" if ndim == 2 else (
                "a vector (the diagonal of Eq. 6)" if name.startswith("W") else "a vector")
            raise StepDataError(name, f"has shape {a.shape}; expected {kind}")
        arrays.append(a)
    return tuple(arrays)


class Eq13(NamedTuple):
    """How :func:`unconstrained_step` solves Eq. 13, fixed for a solver's life.

    Attributes
    ----------
    damping : float
        Tikhonov term mu of :func:`quadratic_form`.
    kernel : callable, optional
        :func:`compiled_eq13`'s kernel; None runs :func:`eq13_step` as NumPy.
    backend : str
        Named by a :class:`SolverError`.
    """

    damping: float = DEFAULT_DAMPING
    kernel: Callable | None = None
    backend: str = "closed-form"


#: Eq. 13 with the default damping, by NumPy (no kernel).
NUMPY_EQ13 = Eq13()


def unconstrained_step(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                       W_x: np.ndarray, lower: np.ndarray | None = None,
                       upper: np.ndarray | None = None, how: Eq13 = NUMPY_EQ13) -> CheckedStep:
    """Eq. 13 on any step data: checked by :func:`check_step`, solved, tested against the bounds.

    Parameters
    ----------
    J, c, d, W_theta, W_x
        As in :func:`quadratic_form`.
    lower, upper : array, shape (n,), or None
        Bounds on theta_dot [rad per step], both or neither (+-inf entries: no bound there).
    how : Eq13
        The damping, the kernel and the backend's name.

    Raises
    ------
    StepDataError
        The data break a rule of :func:`check_step`.
    SolverError
        Eq. 13 has no finite solution (P singular, or an overflow).
    """
    damping, kernel, backend = how
    try:
        if kernel is not None:
            try:
                theta_dot, status = (kernel(J, c, d, W_theta, W_x, damping) if lower is None
                                     else kernel(J, c, d, W_theta, W_x, damping, lower, upper))
            except TypeError:  # data it has no signature for (lists, ints, matrices, views)
                kernel = None
        if kernel is None:
            J, c, d, W_theta, W_x, lower, upper = as_step_arrays(J, c, d, W_theta, W_x,
                                                                 lower, upper)
            with np.errstate(invalid="ignore"):  # inf - inf in bad data: reported below
                theta_dot, status = eq13_step(J, c, d, W_theta, W_x, damping, lower, upper)
    except np.linalg.LinAlgError as exc:
        raise SolverError(backend, f"Eq. 13 failed: {exc}") from None
    if status <= OUTSIDE:
        return CheckedStep(J, c, d, W_theta, W_x, lower, upper, theta_dot, status == OK)
    if status == NO_SOLUTION:
        raise SolverError(backend, "Eq. 13 has no finite solution")
    raise step_data_error(status, (J, c, d, W_theta, W_x, lower, upper))


def _spd_solve_compiled(P: Any, g: Any) -> Callable:
    """Numba's overload of :func:`_spd_solve` (the same argument names and annotations)."""
    def solve(P: Any, g: Any) -> Any:
        return np.linalg.solve(P, g)
    return solve


def compiled(function: Callable, *called: Callable) -> Callable:
    """Return ``function`` compiled by Numba (cached on disk), else ``function`` itself.

    ``called`` are the functions of this package it calls, compiled into it. The source is
    written for NumPy and Numba alike, so both give the same results up to rounding.
    """
    numba = _numba()
    if numba is None:
        return function
    from numba.extending import register_jitable
    for f in called:
        register_jitable(f)
    return numba.njit(cache=True, nogil=True)(function)


@functools.cache
def _compiled_eq12() -> Callable | None:
    """:func:`_eq12_sums` compiled (cached on disk), or None without Numba."""
    numba = _numba()
    return None if numba is None else numba.njit(cache=True, nogil=True)(_eq12_sums)


@functools.cache
def compiled_eq13() -> Callable | None:
    """:func:`eq13_step` compiled by Numba, or None when Numba is missing or disabled.

    Numba is the optional ``fast`` extra (``pip install "oc-imitation[fast]"``). The kernel is
    the same source as the NumPy path: :func:`check_step` is compiled into it
    (``register_jitable``), :func:`quadratic_form` becomes its sums :func:`_eq12_sums`, the
    Cholesky solve Numba's ``np.linalg.solve``. Its signatures are fixed (float arrays, J C- or
    Fortran-ordered, vectors contiguous), so any other input raises ``TypeError`` and takes the
    NumPy path (:func:`unconstrained_step`). Compiled on first use and cached on disk
    (``cache=True``). ``OC_IMITATION_NUMBA=0`` disables it.
    """
    numba = _numba()
    if numba is None:
        return None
    from numba.extending import overload, register_jitable
    register_jitable(check_step)
    overload(quadratic_form, strict=False)(lambda *types: _eq12_sums)
    overload(_spd_solve)(_spd_solve_compiled)
    vector = numba.float64[::1]
    result = numba.types.Tuple((vector, numba.int64))
    no_bound = numba.types.Omitted(None)
    signatures = [result(J, vector, vector, vector, vector, numba.float64, *bounds)
                  for J in (numba.float64[:, ::1], numba.float64[::1, :])
                  for bounds in ((vector, vector), (no_bound, no_bound))]
    return numba.njit(signatures, cache=True, nogil=True)(eq13_step)


def solve_closed_form(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                      W_x: np.ndarray, damping: float = DEFAULT_DAMPING) -> np.ndarray:
    r"""Eq. 13: :math:`\dot\theta^* = -(W^\theta + J^T W^x J + \mu I)^{-1}(J^T W^x d + W^\theta c)`.

    Solved by a Cholesky factorisation, never an explicit inverse, on data checked by
    :func:`check_step`. Shapes as in :func:`quadratic_form`; returns theta_dot, array,
    shape (n,) [rad per step].

    Raises
    ------
    StepDataError
        The data break a rule of :func:`check_step`.
    SolverError
        Eq. 13 has no finite solution.
    """
    return unconstrained_step(J, c, d, W_theta, W_x, None, None,
                              Eq13(damping, compiled_eq13())).theta_dot
