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
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

#: Tikhonov damping mu added to the Hessian (units of the joint weights, per rad^2).
DEFAULT_DAMPING = 1e-9

#: Set this environment variable to ``0`` to use the LAPACK path even where Numba is installed.
NUMBA_ENV = "OC_IMITATION_NUMBA"


def as_weight_matrix(w: np.ndarray, size: int) -> np.ndarray:
    """A weight given as a vector (the diagonal) or a matrix, as a matrix of shape (size, size)."""
    w = np.asarray(w, dtype=float)
    if w.ndim == 0:
        return np.eye(size) * float(w)
    if w.ndim == 1:
        if w.shape[0] != size:
            raise ValueError(f"weight vector has {w.shape[0]} entries, expected {size}")
        return np.diag(w)
    if w.shape != (size, size):
        raise ValueError(f"weight matrix has shape {w.shape}, expected ({size}, {size})")
    return w


def quadratic_form(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                   W_x: np.ndarray, damping: float = DEFAULT_DAMPING) -> tuple[np.ndarray, np.ndarray]:
    r"""The step's cost as a QP in :math:`\dot\theta` alone, from Eq. 12.

    :math:`H(\dot\theta) = \tfrac12 \dot\theta^T P \dot\theta + g^T \dot\theta + \text{const}` with
    :math:`P = W^\theta + J^T W^x J + \mu I` and :math:`g = J^T W^x d + W^\theta c`.

    Diagonal weights (vectors, the controller's Eq. 6 weights) take a fast path that never
    builds a weight matrix (a few microseconds a step); full matrices are accepted too.

    Parameters
    ----------
    J : array, shape (m, n)
        Task Jacobian (Eq. 7).
    c : array, shape (n,)
        :math:`\theta(t-1) - \theta^d(t)` [rad].
    d : array, shape (m,)
        :math:`x(t-1) - x^d(t)` [m].
    W_theta : array, shape (n,) or (n, n)
        Joint weights (diagonal or full).
    W_x : array, shape (m,) or (m, m)
        Task weights (diagonal or full).
    damping : float
        Tikhonov term mu added to the diagonal of P.

    Returns
    -------
    P : array, shape (n, n)
        Symmetric positive-definite Hessian.
    g : array, shape (n,)
        Linear term.
    """
    J = np.asarray(J, dtype=float)
    m, n = J.shape
    W_theta = np.asarray(W_theta, dtype=float)
    W_x = np.asarray(W_x, dtype=float)
    if W_theta.ndim <= 1 and W_x.ndim <= 1:
        if W_theta.size not in (1, n) or W_x.size not in (1, m):
            raise ValueError(f"weight vectors have {W_theta.size} and {W_x.size} entries, "
                             f"expected {n} and {m}")
        JW = J.T * W_x
        P = JW @ J
        P.flat[::n + 1] += W_theta + damping
        return P, JW @ d + W_theta * c
    W_theta = as_weight_matrix(W_theta, n)
    W_x = as_weight_matrix(W_x, m)
    JtW = J.T @ W_x
    P = W_theta + JtW @ J
    P = 0.5 * (P + P.T)
    P[np.diag_indices(n)] += damping
    g = JtW @ np.asarray(d, dtype=float) + W_theta @ np.asarray(c, dtype=float)
    return P, g


class StepForm:
    r""":func:`quadratic_form` for a control loop: fixed size, diagonal weights, reused buffers.

    The joint-weight diagonal :math:`W^\theta + \mu I` is built once and rebuilt only when
    the weights change (compared by value), which saves a third of the time of forming
    (P, g). Full weight matrices fall back to :func:`quadratic_form`.

    Parameters
    ----------
    n, m : int
        Joints and task rows.
    damping : float
        Tikhonov term mu.
    """

    def __init__(self, n: int, m: int, damping: float = DEFAULT_DAMPING):
        self.n, self.m, self.damping = int(n), int(m), float(damping)
        self._key = b""
        self._W_theta = np.zeros(self.n)
        self._diagonal = np.zeros((self.n, self.n))
        self._kernel = compiled_eq13()

    def __call__(self, J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                 W_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P, g) of Eq. 12, fresh arrays of shapes (n, n) and (n,); arguments as in
        :func:`quadratic_form`."""
        if not (type(W_theta) is np.ndarray and W_theta.shape == (self.n,)
                and type(W_x) is np.ndarray and W_x.shape == (self.m,)):
            return quadratic_form(J, c, d, W_theta, W_x, self.damping)
        key = W_theta.tobytes()
        if key != self._key:
            self._key = key
            self._W_theta = W_theta.astype(float)
            self._diagonal = np.diag(self._W_theta + self.damping)
        JW = J.T * W_x
        P = JW @ J
        P += self._diagonal
        g = JW @ d
        g += self._W_theta * c
        return P, g

    def solve(self, J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
              W_x: np.ndarray) -> np.ndarray:
        """Eq. 13, theta_dot of shape (n,) [rad per step]; arguments as in :func:`quadratic_form`.

        Arrays with diagonal weights go to the compiled kernel (:func:`compiled_eq13`) when
        Numba is installed, everything else to (P, g) and :func:`cholesky_solve`.

        Raises
        ------
        numpy.linalg.LinAlgError
            ``P`` is singular or not positive definite, or the solution is not finite
            (NaN or inf in the data).
        """
        kernel = self._kernel
        if (kernel is not None and type(J) is type(c) is type(d) is type(W_theta)
                is type(W_x) is np.ndarray and W_theta.ndim == 1 == W_x.ndim):
            return kernel(J, c, d, W_theta, W_x, self.damping)
        theta_dot = cholesky_solve(*self(J, c, d, W_theta, W_x))
        if not np.isfinite(theta_dot).all():
            raise np.linalg.LinAlgError("Eq. 13 has no finite solution")
        return theta_dot


def cholesky_solve(P: np.ndarray, g: np.ndarray) -> np.ndarray:
    """:math:`-P^{-1} g` by LAPACK ``dposv`` (Cholesky), overwriting ``P`` and ``g``.

    ``dposv`` straight from LAPACK costs about 1 us on 8 x 8, against about 12 us for
    ``scipy.linalg.cho_factor`` + ``cho_solve`` with their Python-level checks.

    Raises
    ------
    numpy.linalg.LinAlgError
        ``P`` is not positive definite (e.g. NaN in J).
    """
    _, x, info = _dposv(P, g, 0, 1, 1)  # lower=0, overwrite_a, overwrite_b: keywords cost 0.4 us
    if info != 0:
        raise np.linalg.LinAlgError(f"dposv info={info}: P is not positive definite")
    return np.negative(x, out=x)


def _eq13_diagonal(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                   W_x: np.ndarray, damping: float) -> np.ndarray:
    """Eq. 13 for diagonal weights (vectors), written for Numba to compile.

    P and g of Eq. 12 are summed in explicit loops (on 8 x 8 arrays a loop is faster than
    a BLAS call through Numba), the solve is LAPACK's (Numba's ``np.linalg.solve``).
    Compiled, it takes about 2 us against 5 us for the separate NumPy calls of
    :func:`quadratic_form` + :func:`cholesky_solve`.

    Raises
    ------
    ValueError
        The shapes do not match (checked here: compiled code has no bounds checks).
    numpy.linalg.LinAlgError
        P is singular, or data or solution are not finite.
    """
    m, n = J.shape
    if c.shape[0] != n or W_theta.shape[0] != n or d.shape[0] != m or W_x.shape[0] != m:
        raise ValueError("J, c, d, W_theta, W_x: shapes do not match")
    P = np.empty((n, n))
    minus_g = np.empty(n)
    for i in range(n):
        s = W_theta[i] * c[i]
        for k in range(m):
            s += J[k, i] * W_x[k] * d[k]
        minus_g[i] = -s
        for j in range(i + 1):
            s = 0.0
            for k in range(m):
                s += J[k, i] * W_x[k] * J[k, j]
            P[i, j] = s
            P[j, i] = s
        P[i, i] += W_theta[i] + damping
    theta_dot = np.linalg.solve(P, minus_g)
    if not np.isfinite(theta_dot).all():
        raise np.linalg.LinAlgError("Eq. 13 has no finite solution")
    return theta_dot


@functools.cache
def compiled_eq13() -> Callable | None:
    """The Numba-compiled Eq. 13 kernel, or None when Numba is missing or disabled.

    Numba is the optional ``fast`` extra (``pip install "oc-imitation[fast]"``). The kernel
    is compiled on first use and cached on disk (``cache=True``), so only the first run of
    an install pays the few seconds of compilation. ``OC_IMITATION_NUMBA=0`` disables it.
    """
    if os.environ.get(NUMBA_ENV, "1") == "0":
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba.njit(cache=True, nogil=True)(_eq13_diagonal)


def solve_closed_form(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                      W_x: np.ndarray, damping: float = DEFAULT_DAMPING) -> np.ndarray:
    r"""Eq. 13: :math:`\dot\theta^* = -(W^\theta + J^T W^x J + \mu I)^{-1}(J^T W^x d + W^\theta c)`.

    Solved by a Cholesky factorisation (:func:`cholesky_solve`), never an explicit inverse.
    Shapes as in :func:`quadratic_form`; returns theta_dot, array, shape (n,) [rad per step].
    """
    P, g = quadratic_form(J, c, d, W_theta, W_x, damping)
    return cholesky_solve(P, g)
