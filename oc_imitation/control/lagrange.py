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

import numpy as np
import scipy.linalg

#: Tikhonov damping mu added to the Hessian (units of the joint weights, per rad^2).
DEFAULT_DAMPING = 1e-9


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
    W_theta = as_weight_matrix(W_theta, n)
    W_x = as_weight_matrix(W_x, m)
    JtW = J.T @ W_x
    P = W_theta + JtW @ J
    P = 0.5 * (P + P.T)
    P[np.diag_indices(n)] += damping
    g = JtW @ np.asarray(d, dtype=float) + W_theta @ np.asarray(c, dtype=float)
    return P, g


def solve_closed_form(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
                      W_x: np.ndarray, damping: float = DEFAULT_DAMPING) -> np.ndarray:
    r"""Eq. 13: :math:`\dot\theta^* = -(W^\theta + J^T W^x J + \mu I)^{-1}(J^T W^x d + W^\theta c)`.

    Solved by a Cholesky factorisation, never an explicit inverse. Shapes as in
    :func:`quadratic_form`; returns theta_dot, array, shape (n,) [rad per step].
    """
    P, g = quadratic_form(J, c, d, W_theta, W_x, damping)
    return -scipy.linalg.cho_solve(scipy.linalg.cho_factor(P, lower=True, check_finite=False), g,
                                   check_finite=False)
