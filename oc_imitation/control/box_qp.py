r"""Box-bounded step QPs of many rows at once, solved exactly by active-set updates.

For each of K problems :math:`\min \tfrac12 x^T P x + g^T x` s.t. ``lower <= x <= upper``
(the damped step problem of :mod:`.backends` with the joint-limit bounds of :mod:`.limits`),
an active-set guess is solved with the guessed joints fixed at their bounds and tested by the
KKT conditions. The problem is strictly convex, so a guess that passes the test gives its
unique solution: what an exact backend (``exact`` of :class:`.backends.StepSolver`) returns,
to rounding. A problem whose test fails is left to the backend. This is the shortcut of the
lockstep step (:class:`.batch_step.LockstepSolves`) for the exact backends; an iterative
backend solves its bounded rows itself.

The K problems are solved one after another by :func:`_active_set_rows`, written for NumPy and
Numba alike and compiled by Numba where it is installed (as Eq. 13's kernel,
:func:`.lagrange.compiled_eq13`; ``OC_IMITATION_NUMBA=0`` runs it as Python).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

from .lagrange import compiled

#: Most active-set updates :func:`box_qp_active_set` tries before it leaves a problem to
#: the QP backend.
ACTIVE_SET_UPDATES = 8


def _clip(a: float, lo: float, hi: float) -> float:
    """NumPy's ``clip`` of one float (its comparisons, signed zeros included)."""
    a = a if a > lo else lo
    return a if a < hi else hi


def box_workspace(n: int) -> tuple:
    """Scratch arrays of one box QP of n joints, reused problem after problem.

    The solution x (n,), the gradient P x + g (n,), the guess (two boolean arrays (n,)), the
    free joints (n,) and the reduced system A (n, n), r (n,) of :func:`_solve_guess`.
    """
    return (np.empty(n), np.empty(n), np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_),
            np.empty(n, dtype=np.int64), np.empty((n, n)), np.empty(n))


def _cholesky_solve(A: np.ndarray, r: np.ndarray, k: int) -> None:
    """Solve ``A y = r`` in place for the leading k x k block of a positive-definite A.

    L (L L^T = A) is written into A's lower triangle and y over ``r[:k]``. A matrix that is
    not positive definite gives NaN (the square root of a negative pivot).
    """
    for a in range(k):  # L in A's lower triangle
        for b in range(a):
            s = A[a, b]
            for c in range(b):
                s -= A[a, c] * A[b, c]
            A[a, b] = s / A[b, b]
        s = A[a, a]
        for c in range(a):
            s -= A[a, c] * A[a, c]
        A[a, a] = np.sqrt(s)
    for a in range(k):  # L z = r, then L^T y = z
        s = r[a]
        for c in range(a):
            s -= A[a, c] * r[c]
        r[a] = s / A[a, a]
    for a in range(k - 1, -1, -1):
        s = r[a]
        for c in range(a + 1, k):
            s -= A[c, a] * r[c]
        r[a] = s / A[a, a]


def _solve_guess(P: np.ndarray, g: np.ndarray, at_lower: np.ndarray, at_upper: np.ndarray,
                 bounds: tuple[np.ndarray, np.ndarray], work: tuple) -> bool:
    """Solve one box QP for a guessed active set; whether the KKT conditions hold.

    The fixed joints are exactly on their bound, as the QP solvers return them; the free ones
    solve ``P_FF x_F = -(g_F + P_FA x_A)`` by a Cholesky factorisation (P_FF is positive
    definite). Shapes (n, n) and (n,); ``bounds`` (lower, upper). The solution x and the
    gradient P x + g are written into ``work`` (:func:`box_workspace`). Loops, for Numba: no
    temporary arrays.
    """
    lower, upper = bounds
    x, gradient, free, A, r = work[0], work[1], work[4], work[5], work[6]
    n = g.shape[0]
    k = 0
    for j in range(n):
        if at_lower[j]:
            x[j] = lower[j]
        elif at_upper[j]:
            x[j] = upper[j]
        else:
            x[j] = 0.0
            free[k] = j
            k += 1
    for a in range(k):
        s = -g[free[a]]
        for j in range(n):
            s -= P[free[a], j] * x[j]  # x is 0 at the free joints
        r[a] = s
        for b in range(k):
            A[a, b] = P[free[a], free[b]]
    _cholesky_solve(A, r, k)
    for a in range(k):
        x[free[a]] = r[a]
    ok = True
    for i in range(n):
        s = g[i]
        for j in range(n):
            s += P[i, j] * x[j]
        gradient[i] = s
        ok = ok and (x[i] >= lower[i]) and (x[i] <= upper[i]) and not (
            at_upper[i] and s > 0.0) and not (at_lower[i] and s < 0.0)
    return ok


def active_set_row(P: np.ndarray, g: np.ndarray, at_lower: np.ndarray, at_upper: np.ndarray,
                   bounds: tuple[np.ndarray, np.ndarray], updates: int, work: tuple) -> bool:
    """:func:`box_qp_active_set` of one problem, shapes (n, n) and (n,): whether ``ok``.

    ``bounds`` is (lower, upper); the last guess's solution is ``work[0]``
    (:func:`box_workspace`; the guess may be ``work[2]``, ``work[3]`` themselves). Written
    for NumPy and Numba alike (compiled into :func:`_active_set_rows` and the fused step of
    :mod:`.fused`).
    """
    lower, upper = bounds
    x, gradient, lo, hi = work[0], work[1], work[2], work[3]
    n = g.shape[0]
    for i in range(n):
        lo[i], hi[i] = at_lower[i], at_upper[i]
    passed = False
    for update in range(updates + 1):
        passed = _solve_guess(P, g, lo, hi, bounds, work)
        if passed or update == updates:
            return passed
        # fix the free joints that left their box at the bound they crossed; free the fixed
        # joints whose multiplier has the wrong sign
        changed = False
        for i in range(n):
            free = not (lo[i] or hi[i])
            new_lo = (free and x[i] < lower[i]) or (lo[i] and gradient[i] >= 0.0)
            new_hi = (free and x[i] > upper[i]) or (hi[i] and gradient[i] <= 0.0)
            changed = changed or new_lo != lo[i] or new_hi != hi[i]
            lo[i], hi[i] = new_lo, new_hi
        if not changed:
            return passed
    return passed


def _active_set_rows(P: np.ndarray, g: np.ndarray, at_lower: np.ndarray, at_upper: np.ndarray,
                     lower: np.ndarray, upper: np.ndarray,
                     updates: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`box_qp_active_set` row by row (for Numba); returns (x (K, n), ok (K,))."""
    K, n = g.shape
    x = np.empty((K, n))
    ok = np.zeros(K, dtype=np.bool_)
    work = box_workspace(n)
    for k in range(K):
        ok[k] = active_set_row(P[k], g[k], at_lower[k], at_upper[k], (lower[k], upper[k]),
                               updates, work)
        x[k] = work[0]
    return x, ok


@functools.cache
def _kernel() -> Callable:
    """:func:`_active_set_rows` compiled by Numba (:func:`.lagrange.compiled`)."""
    return compiled(_active_set_rows, box_workspace, _cholesky_solve, _solve_guess,
                    active_set_row)


def box_qp_active_set(P: np.ndarray, g: np.ndarray, at_lower: np.ndarray,
                      at_upper: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                      updates: int = ACTIVE_SET_UPDATES) -> tuple[np.ndarray, np.ndarray]:
    r"""Solve box QPs exactly by active-set updates.

    Box QPs solved by primal-dual active-set updates from a guess (Hintermueller, Ito
    and Kunisch, SIAM J. Optim. 13(3), 2002).

    For each of the K problems :math:`\min \tfrac12 x^T P x + g^T x` s.t.
    ``lower <= x <= upper``, the joints guessed active (``at_lower``, ``at_upper``: those the
    unconstrained step pushes past a bound, or those on a bound at the previous step) are
    fixed at that bound and the others re-solved. The result is the QP's unique solution
    exactly when it satisfies the KKT conditions: the free joints within their bounds, and
    the gradient :math:`P x + g` pointing out of the box at every fixed joint (non-positive
    at an upper bound, non-negative at a lower one); the answer is then exact, as from an
    active-set solver. Where the conditions fail, the next guess fixes the free joints that
    left their box at the bound they crossed and frees the fixed joints whose gradient pulls
    them back inside (a multiplier of the wrong sign). After ``updates`` updates, or when a
    guess no longer changes, the problem is left with ``ok`` False for the QP backend. A joint
    pinned at its limit while the target pulls it further, the common case in a cost map, is
    solved here without a QP call.

    Parameters
    ----------
    P : array, shape (K, n, n)
    g, lower, upper : array, shape (K, n)
    at_lower, at_upper : array of bool, shape (K, n)
        The guess (disjoint).
    updates : int
        Most active-set updates after the guess (0: the guess alone).

    Returns
    -------
    x : array, shape (K, n)
        The last guess's solution (meaningful where ``ok``).
    ok : array of bool, shape (K,)
        The KKT conditions hold.
    """
    return _kernel()(np.ascontiguousarray(P, dtype=float), np.ascontiguousarray(g, dtype=float),
                     np.ascontiguousarray(at_lower, dtype=bool),
                     np.ascontiguousarray(at_upper, dtype=bool),
                     np.ascontiguousarray(lower, dtype=float),
                     np.ascontiguousarray(upper, dtype=float), int(updates))


def box_qp_guess(P: np.ndarray, g: np.ndarray, at_lower: np.ndarray, at_upper: np.ndarray,
                 lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact solutions of box QPs from a guess of their active sets, without updates.

    :func:`box_qp_active_set` with ``updates=0``: the guess solved and tested by the KKT
    conditions, parameters and returns as there.
    """
    return box_qp_active_set(P, g, at_lower, at_upper, lower, upper, updates=0)
