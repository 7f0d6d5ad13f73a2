r"""Many reproductions advanced in lockstep: the controller of Sec. 2.4 for a whole cost map.

The cost maps of Figs. 13-24 are thousands of independent reproductions of the same length.
Instead of running :func:`.reproduce.reproduce` once per cell, :func:`reproduce_batch`
advances all B of them together, one control step t at a time:

* kinematics per cell through Pinocchio
  (:meth:`~oc_imitation.kinematics.Robot.forward_and_jacobian_batch`);
* Eq. 12's :math:`P = W^\theta + J^T W^x J + \mu I` and :math:`g = J^T W^x d + W^\theta c` for
  all cells at once (:func:`.lagrange.quadratic_form_batch`), shapes (B, n, n) and (B, n),
  and one batched solve of Eq. 13 (``np.linalg.solve``);
* the bounded QP only for the cells whose unconstrained step leaves the joint-limit bounds:
  first an active-set guess verified by the KKT conditions (:func:`box_qp_guess`) and improved
  by active-set updates (:func:`box_qp_active_set`), then, for
  the cells where the guess fails, the backend's own bounded step
  (:meth:`.backends.StepSolver.solve`). The
  step QP is strictly convex, so where no bound is violated the unconstrained step *is* its
  unique solution, and a guess that passes the KKT test is too: the lockstep path computes
  the same trajectories as the single-step one (to rounding, tested to 1e-8).

With ``closed-form`` and limits, the step is clipped into the bounds as in :func:`.reproduce`.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import SolverError, StepDataError
from ..kinematics import Robot
from .backends import StepSolver
from .lagrange import quadratic_form_batch
from .reproduce import Desired, Reproduction, TaskWeights, at_step, prepare, summarise_batch
from .steps import accept_steps, damped_step


def _solve_with_active_set(P: np.ndarray, g: np.ndarray, at_lower: np.ndarray,
                           at_upper: np.ndarray, lower: np.ndarray,
                           upper: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The box QPs solved with the guessed joints fixed at their bounds: (x, gradient, ok),
    see :func:`box_qp_guess`."""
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
    r"""Box QPs solved by primal-dual active-set updates from a guess (Hintermueller, Ito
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


class _LockstepSteps:
    """The steps of one lockstep control step t for any rows and dampings (Eqs. 12-13, the
    bounded QP): the :data:`.steps.DampedSolve` of :func:`reproduce_batch`.

    Eq. 13 by one batched solve; the rows whose step leaves the bounds by active-set guesses
    (the bounds the free step crosses, then the previous step's active set) and, for the rare
    rest, the backend's own bounded step; with ``closed-form`` and limits, Eq. 13 clipped.
    """

    def __init__(self, solver: StepSolver, bounded: bool, J: np.ndarray, c: np.ndarray,
                 d: np.ndarray, W_theta: np.ndarray, W_x: np.ndarray, P: np.ndarray,
                 g: np.ndarray, lower: np.ndarray | None, upper: np.ndarray | None,
                 was_lower: np.ndarray, was_upper: np.ndarray, t: int) -> None:
        self.solver, self.bounded, self.t = solver, bounded, t
        self.J, self.c, self.d, self.W_theta, self.W_x = J, c, d, W_theta, W_x
        self.P, self.g, self.lower, self.upper = P, g, lower, upper
        self.was_lower, self.was_upper = was_lower, was_upper

    def solve(self, rows: np.ndarray, mu: np.ndarray) -> np.ndarray:
        """The steps of ``rows`` with ``mu[k] I`` added to their P, shape (len(rows), n)."""
        P = self.P[rows]
        if mu.any():
            P = P + mu[:, None, None] * np.eye(P.shape[-1])
        g = self.g[rows]
        name = self.solver.name
        try:
            theta_dot = -np.linalg.solve(P, g[:, :, None])[:, :, 0]  # Eq. 13
        except np.linalg.LinAlgError as exc:
            raise SolverError(name, f"batched solve failed: {exc}", step=self.t) from None
        if not np.isfinite(theta_dot).all():
            raise SolverError(name, "no finite solution", step=self.t)
        if self.lower is None or self.upper is None:
            return theta_dot
        lower, upper = self.lower[rows], self.upper[rows]
        if not self.bounded:
            return np.clip(theta_dot, lower, upper, out=theta_dot)
        out = np.flatnonzero(((theta_dot < lower) | (theta_dot > upper)).any(axis=1))
        if not len(out):
            return theta_dot
        # First guess: the bounds the unconstrained step crosses; second: the previous
        # step's active set (a joint pinned at its limit stays pinned).
        free_step = theta_dot[out]
        guess, ok = box_qp_active_set(P[out], g[out], free_step < lower[out],
                                      free_step > upper[out], lower[out], upper[out])
        theta_dot[out[ok]] = guess[ok]
        retry = out[~ok]
        if len(retry):
            guess, ok = box_qp_active_set(P[retry], g[retry], self.was_lower[rows[retry]],
                                          self.was_upper[rows[retry]], lower[retry],
                                          upper[retry])
            theta_dot[retry[ok]] = guess[ok]
            retry = retry[~ok]
        for k in retry:  # the rare rest: the backend's own bounded step
            b = rows[k]
            try:
                theta_dot[k] = (self.solver.solve(self.J[b], self.c[b], self.d[b], self.W_theta,
                                                  self.W_x, lower[k], upper[k]).theta_dot
                                if mu[k] == 0 else
                                damped_step(self.solver, self.J[b], self.c[b], self.d[b],
                                            self.W_theta, self.W_x, float(mu[k]), lower[k],
                                            upper[k]))
            except SolverError as exc:
                raise SolverError(exc.backend, exc.detail, step=self.t) from exc
        return theta_dot


def reproduce_batch(robot: Robot, theta_d: np.ndarray, x_d: np.ndarray, weights: TaskWeights,
                    backend: str = "closed-form", start: np.ndarray | None = None,
                    limits: bool = True, dt: float = 1 / 15, tolerance: float = 0.05,
                    significant: float = 0.5) -> list[Reproduction]:
    """Reproduce B tasks with the same weights in lockstep (same result as B :func:`reproduce`).

    Parameters
    ----------
    robot : Robot
        The imitator (m = 3E rows).
    theta_d : array, shape (B, N, n)
        Desired joint angles of each reproduction [rad].
    x_d : array, shape (B, N, m)
        Desired stacked hand positions [m].
    weights : TaskWeights
        Shared by all B reproductions; constant or per step (W(t), rows indexed like N).
    backend, limits, dt, tolerance, significant
        As in :func:`.reproduce.reproduce`. Bounded steps are exact QP solutions
        (:func:`box_qp_guess`, else the backend); for ``closed-form`` and ``daqp`` (``exact``) that is
        what the single-step path computes, for the iterative backends the single-step path
        differs by their tolerance.
    start : array, shape (B, n), optional
        theta(0) of each; defaults to ``theta_d[:, 0]`` clipped into the limits, as in
        :func:`.reproduce.reproduce`.

    Returns
    -------
    list of Reproduction
        One per batch entry, as :func:`.reproduce.reproduce` would return it.

    Raises
    ------
    StepDataError
        Unusable inputs (:func:`.reproduce.prepare`).
    BackendError
        Unknown backend.
    SolverError
        A solve failed; the message names the step.
    """
    controller = prepare(robot, Desired(theta_d, x_d), weights, backend, start, limits, dt)
    theta_d, x_d = controller.desired
    if theta_d.ndim != 3:
        raise StepDataError("desired", f"theta_d has shape {theta_d.shape}; expected (B, N, n)")
    solver, W_theta, W_x = controller.solver, controller.W_theta, controller.W_x
    joint_limits, bounded = controller.joint_limits, controller.bounded
    B, N, n = theta_d.shape

    # Time-major (N, B, .) so that every step's rows are contiguous for Pinocchio.
    theta_dT = np.ascontiguousarray(np.swapaxes(theta_d, 0, 1))
    x_dT = np.ascontiguousarray(np.swapaxes(x_d, 0, 1))
    theta = np.empty((N, B, n))
    x = np.empty((N, B, robot.m))
    theta[0] = controller.theta0
    was_lower = was_upper = np.zeros((B, n), dtype=bool)
    x[0], J = robot.forward_and_jacobian_batch(theta[0])
    damping = np.zeros(B)
    for t in range(1, N):
        c = theta[t - 1] - theta_dT[t]
        d = x[t - 1] - x_dT[t]
        Wt_theta, Wt_x = at_step(W_theta, t), at_step(W_x, t)
        P, g = quadratic_form_batch(J, c, d, Wt_theta, Wt_x, solver.damping)  # Eq. 12
        lower = upper = None
        if joint_limits is not None:
            lower, upper = joint_limits.bounds(theta[t - 1])
        steps = _LockstepSteps(solver, bounded, J, c, d, Wt_theta, Wt_x, P, g, lower, upper,
                               was_lower, was_upper, t)
        theta_dot = steps.solve(np.arange(B), np.zeros(B))
        if bounded and lower is not None and upper is not None:
            was_lower, was_upper = theta_dot <= lower, theta_dot >= upper
        if joint_limits is not None and not bounded:  # a projection: no search (.reproduce)
            theta[t] = joint_limits.advance(theta[t - 1], theta_dot)
            x[t], J = robot.forward_and_jacobian_batch(theta[t])
            continue
        theta[t], x[t], J, damping = accept_steps(
            robot.forward_and_jacobian_batch,
            joint_limits.advance if joint_limits is not None else np.add, steps.solve,
            theta[t - 1], x[t - 1], J, theta_dot, theta_dT[t], x_dT[t], Wt_theta, Wt_x, lower,
            upper, damping, None if t < 2 else theta[t - 1] - theta[t - 2])
    return summarise_batch(robot, np.swapaxes(theta, 0, 1), np.swapaxes(x, 0, 1),
                           controller.desired, weights, tolerance, significant,
                           np.asarray(controller.start_outside))
