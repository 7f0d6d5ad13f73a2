r"""Box-bounded step QPs of many rows at once, solved exactly by active-set updates.

For each of K problems :math:`\min \tfrac12 x^T P x + g^T x` s.t. ``lower <= x <= upper``
(the damped step problem of :mod:`.backends` with the joint-limit bounds of :mod:`.limits`),
an active-set guess is solved with the guessed joints fixed at their bounds and tested by the
KKT conditions. The problem is strictly convex, so a guess that passes the test gives its
unique solution: what an exact backend (``exact`` of :class:`.backends.StepSolver`) returns,
to rounding. A problem whose test fails is left to the backend. This is the shortcut of the
lockstep step (:class:`.batch_step.LockstepSolves`) for the exact backends; an iterative
backend solves its bounded rows itself.
"""

from __future__ import annotations

import numpy as np


def _solve_with_active_set(P: np.ndarray, g: np.ndarray, at_lower: np.ndarray,
                           at_upper: np.ndarray, lower: np.ndarray,
                           upper: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Solve box QPs for a guessed active set.

    Solve the box QPs with the guessed joints fixed at their bounds: (x, gradient, ok),
    see :func:`box_qp_guess`.
    """
    active = at_lower | at_upper
    fixed = np.where(at_lower, lower, np.where(at_upper, upper, 0.0))
    free = ~active
    # Free rows: P_FF x_F = -(g_F + P_FA x_A); fixed rows: x_A = bound (unit rows).
    M = P * free[:, None, :]
    M[active] = 0.0
    K, n = g.shape
    M.reshape(K, n * n)[:, ::n + 1] += active
    r = np.where(active, fixed, -g - (P @ fixed[:, :, None])[:, :, 0])
    x = np.linalg.solve(M, r[:, :, None])[:, :, 0]
    x[active] = fixed[active]  # exactly on the bound, as the QP solvers return it
    gradient = (P @ x[:, :, None])[:, :, 0] + g
    ok = (np.all((x >= lower) & (x <= upper), axis=1)
          & np.all(np.where(at_upper, gradient <= 0.0, True), axis=1)
          & np.all(np.where(at_lower, gradient >= 0.0, True), axis=1))
    return x, gradient, ok


def box_qp_guess(P: np.ndarray, g: np.ndarray, at_lower: np.ndarray, at_upper: np.ndarray,
                 lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Exact solutions of box QPs from a guess of their active sets.

    For each of the K problems :math:`\min \tfrac12 x^T P x + g^T x` s.t.
    ``lower <= x <= upper``, the joints guessed active (``at_lower``, ``at_upper``: those the
    unconstrained step pushes past a bound, or those on a bound at the previous step) are
    fixed at that bound and the others re-solved. The result is the QP's
    unique solution exactly when it satisfies the KKT conditions: the free joints within their
    bounds, and the gradient :math:`P x + g` pointing out of the box at every fixed joint
    (non-positive at an upper bound, non-negative at a lower one). Where that holds the
    answer is exact, as from an active-set solver; elsewhere ``ok`` is False and the problem
    goes to the QP backend. A joint pinned at its limit while the target pulls it further,
    the common case in a cost map, is solved here without a QP call.

    Parameters
    ----------
    P : array, shape (K, n, n)
    g, lower, upper : array, shape (K, n)
    at_lower, at_upper : array of bool, shape (K, n)
        The guess (disjoint).

    Returns
    -------
    x : array, shape (K, n)
        The guessed solution (meaningful where ``ok``).
    ok : array of bool, shape (K,)
        The KKT conditions hold.
    """
    x, _, ok = _solve_with_active_set(P, g, at_lower, at_upper, lower, upper)
    return x, ok


#: Most active-set updates :func:`box_qp_active_set` tries before it leaves a problem to
#: the QP backend.
ACTIVE_SET_UPDATES = 8


def box_qp_active_set(P: np.ndarray, g: np.ndarray, at_lower: np.ndarray,
                      at_upper: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                      updates: int = ACTIVE_SET_UPDATES) -> tuple[np.ndarray, np.ndarray]:
    r"""Solve box QPs exactly by active-set updates.

    Box QPs solved by primal-dual active-set updates from a guess (Hintermueller, Ito
    and Kunisch, SIAM J. Optim. 13(3), 2002), all K problems at once.

    Each round solves :func:`box_qp_guess`'s system; where the KKT conditions fail, the next
    guess fixes the free joints that left their box at the bound they crossed and frees the
    fixed joints whose gradient pulls them back inside (a multiplier of the wrong sign).
    A problem is solved where the KKT conditions hold, so the answer is exact, as in
    :func:`box_qp_guess`; after ``updates`` rounds, or when a guess no longer changes,
    the problem is left with ``ok`` False for the QP backend.

    Parameters and returns as in :func:`box_qp_guess`.
    """
    x, gradient, ok = _solve_with_active_set(P, g, at_lower, at_upper, lower, upper)
    todo = np.flatnonzero(~ok)
    lo_set, hi_set = at_lower[todo], at_upper[todo]
    for _ in range(updates):
        if not len(todo):
            break
        xt, gt = x[todo], gradient[todo]
        free = ~(lo_set | hi_set)
        new_lo = (free & (xt < lower[todo])) | (lo_set & (gt >= 0.0))
        new_hi = (free & (xt > upper[todo])) | (hi_set & (gt <= 0.0))
        moved = np.any(new_lo != lo_set, axis=1) | np.any(new_hi != hi_set, axis=1)
        todo, lo_set, hi_set = todo[moved], new_lo[moved], new_hi[moved]
        if not len(todo):
            break
        xs, gs, oks = _solve_with_active_set(P[todo], g[todo], lo_set, hi_set, lower[todo],
                                             upper[todo])
        x[todo], gradient[todo], ok[todo] = xs, gs, oks
        todo, lo_set, hi_set = todo[~oks], lo_set[~oks], hi_set[~oks]
    return x, ok
