r"""The step QPs of one control step t for B rows: the :data:`.steps.DampedSolve` of the loop.

Row b of the batch solves Eq. 8 subject to Eq. 7 (the damped step problem of
:mod:`.backends`) with :math:`c_b = \theta_b(t-1) - \theta^d_b(t)`,
:math:`d_b = x_b(t-1) - x^d_b(t)`, its Jacobian :math:`J_b` and the weights of step t,
within the bounds of the joint limits (:mod:`.limits`), optionally with a Levenberg-Marquardt
damping :math:`\mu_b I` added to P (:func:`.steps.accept_steps`). Two ways solve the same
problems, and the reproduction loop (:func:`.reproduce.run`) takes one:

* :class:`RowSolves`: each row by the chosen backend's :meth:`.backends.StepSolver.solve`
  (its Eq. 13 kernel, its warm start); a reproduction of one.
* :class:`LockstepSolves`: Eq. 12 for all rows at once (:func:`.lagrange.quadratic_form_batch`)
  and one batched solve of Eq. 13. The step problem is strictly convex, so where Eq. 13's
  step is within the bounds it *is* the unique solution every backend returns
  (:meth:`.backends.StepSolver.solve` takes the same shortcut). The rows whose step leaves the
  bounds go to the backend; for an ``exact`` backend first to the exact box-QP shortcut of
  :mod:`.box_qp` (its KKT test passed: the unique solution, as the backend's own up to
  rounding), and only the rows whose test fails to the backend. A cost map of thousands of
  cells.

With limits and a backend that cannot honour bounds (``closed-form``) both clip Eq. 13's step
into the bounds (a projection).
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import numpy as np

from ..exceptions import SolverError, StepDataError
from .backends import StepSolver
from .box_qp import box_qp_active_set
from .lagrange import quadratic_form_batch
from .limits import StepBounds
from .steps import damped_step


class StepData(NamedTuple):
    """The data of one control step t for B rows.

    Attributes
    ----------
    J : array, shape (B, m, n)
        Jacobians at theta(t-1) (Eq. 7).
    c : array, shape (B, n)
        theta(t-1) - theta_d(t) [rad].
    d : array, shape (B, m)
        x(t-1) - x_d(t) [m].
    W_theta, W_x : array, shape (n,), (m,)
        Weight diagonals of step t (Eq. 6), shared by the rows.
    bounds : StepBounds or None
        Bounds on each row's step, arrays of shape (B, n) [rad per step]; None without limits.
    """

    J: np.ndarray
    c: np.ndarray
    d: np.ndarray
    W_theta: np.ndarray
    W_x: np.ndarray
    bounds: StepBounds | None


class StepSolves(abc.ABC):
    """The steps of one control step for any of its rows and dampings.

    Parameters
    ----------
    solver : StepSolver
        The reproduction's backend.
    bounded : bool
        The backend takes the bounds; False with bounds clips Eq. 13's step into them.
    data : StepData
        The step's data.
    t : int
        The step, named by errors.
    """

    def __init__(self, solver: StepSolver, bounded: bool, data: StepData, t: int) -> None:
        self.solver, self.bounded, self.data, self.t = solver, bounded, data, t

    @abc.abstractmethod
    def solve(self, rows: np.ndarray, mu: np.ndarray) -> np.ndarray:
        """Return the steps of ``rows`` with ``mu[k] I`` added to their P, shape (len(rows), n)."""

    def active(self, theta_dot: np.ndarray) -> StepBounds | None:
        """Where the steps ``theta_dot`` (B, n) rest on a bound, as two boolean arrays."""
        return None

    def by_backend(self, rows: np.ndarray, mu: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Solve the steps of some rows by the backend.

        Solve the steps of ``rows`` (with dampings ``mu``) by the backend, into ``out``
        (``out[k]`` for ``rows[k]``), which is returned.

        Raises
        ------
        SolverError, StepDataError
            From the backend, naming the step.
        """
        J, c, d, W_theta, W_x, bounds = self.data
        solver = self.solver
        lower = upper = None
        if self.bounded and bounds is not None:
            lower, upper = bounds
        try:
            for k, (b, mu_k) in enumerate(zip(rows.tolist(), mu.tolist(), strict=True)):
                lo = None if lower is None else lower[b]
                hi = None if upper is None else upper[b]
                if mu_k:
                    out[k] = damped_step(solver, J[b], c[b], d[b], W_theta, W_x, mu_k,
                                         None if lo is None or hi is None
                                         else StepBounds(lo, hi))
                else:
                    out[k] = solver.solve(J[b], c[b], d[b], W_theta, W_x, lo, hi).theta_dot
        except SolverError as exc:
            raise SolverError(exc.backend, exc.detail, step=self.t) from exc
        except StepDataError as exc:  # the inputs were checked: the robot's kinematics broke
            raise StepDataError(exc.path, f"{exc.message} (at step {self.t})") from exc
        return out


class RowSolves(StepSolves):
    """Each row's step by the backend (:meth:`.backends.StepSolver.solve`)."""

    def solve(self, rows: np.ndarray, mu: np.ndarray) -> np.ndarray:
        """Return the steps of ``rows`` with ``mu[k] I`` added to their P."""
        theta_dot = self.by_backend(rows, mu, np.empty((len(rows), self.data.c.shape[1])))
        bounds = self.data.bounds
        if bounds is not None and not self.bounded:
            np.clip(theta_dot, bounds.lower[rows], bounds.upper[rows], out=theta_dot)
        return theta_dot


class LockstepSolves(StepSolves):
    """Solve all rows' steps at once.

    All rows' steps by one batched Eq. 13, the bounded rows by the backend (exact
    backends: by the box-QP shortcut of :mod:`.box_qp` first).

    Parameters
    ----------
    solver, bounded, data, t
        As in :class:`StepSolves`.
    was_active : StepBounds or None
        The previous step's active set (:meth:`active`), the shortcut's second guess (a joint
        pinned at its limit stays pinned); None at the first step.
    """

    def __init__(self, solver: StepSolver, bounded: bool, data: StepData, t: int,
                 was_active: StepBounds | None = None) -> None:
        super().__init__(solver, bounded, data, t)
        self.P, self.g = quadratic_form_batch(data.J, data.c, data.d, data.W_theta, data.W_x,
                                              solver.damping)  # Eq. 12
        B, n = data.c.shape
        self.was_active = was_active if was_active is not None else StepBounds(
            np.zeros((B, n), dtype=bool), np.zeros((B, n), dtype=bool))

    def active(self, theta_dot: np.ndarray) -> StepBounds | None:
        """Return where the steps ``theta_dot`` (B, n) rest on a bound."""
        bounds = self.data.bounds
        if not self.bounded or bounds is None:
            return self.was_active
        return StepBounds(theta_dot <= bounds.lower, theta_dot >= bounds.upper)

    def solve(self, rows: np.ndarray, mu: np.ndarray) -> np.ndarray:
        """Return the steps of ``rows`` with ``mu[k] I`` added to their P."""
        every = len(rows) == len(self.P)  # rows are always 0 .. B-1 then: no copies
        P = self.P if every else self.P[rows]
        if mu.any():
            P = P + mu[:, None, None] * np.eye(P.shape[-1])
        g = self.g if every else self.g[rows]
        name = self.solver.name
        try:
            theta_dot = -np.linalg.solve(P, g[:, :, None])[:, :, 0]  # Eq. 13
        except np.linalg.LinAlgError as exc:
            raise SolverError(name, f"batched solve failed: {exc}", step=self.t) from None
        if not np.isfinite(theta_dot).all():
            raise SolverError(name, "no finite solution", step=self.t)
        bounds = self.data.bounds
        if bounds is None:
            return theta_dot
        lower, upper = (bounds.lower, bounds.upper) if every else (bounds.lower[rows],
                                                                   bounds.upper[rows])
        if not self.bounded:
            return np.clip(theta_dot, lower, upper, out=theta_dot)
        out = np.flatnonzero(((theta_dot < lower) | (theta_dot > upper)).any(axis=1))
        if not len(out):
            return theta_dot
        if self.solver.exact:
            out = self._shortcut(P, g, rows, out, theta_dot)
        if len(out):
            theta_dot[out] = self.by_backend(rows[out], mu[out], theta_dot[out])
        return theta_dot

    def _shortcut(self, P: np.ndarray, g: np.ndarray, rows: np.ndarray, out: np.ndarray,
                  theta_dot: np.ndarray) -> np.ndarray:
        """Apply the exact box-QP shortcut to some rows.

        Apply the exact box-QP shortcut to the rows ``out`` (indices into ``rows``): their steps
        written into ``theta_dot`` where the KKT test passes; returns the rest.

        First guess: the bounds the unconstrained step crosses; second: the previous step's
        active set.
        """
        bounds = self.data.bounds
        assert bounds is not None
        lower, upper = bounds.lower[rows], bounds.upper[rows]
        free_step = theta_dot[out]
        guess, ok = box_qp_active_set(P[out], g[out], free_step < lower[out],
                                      free_step > upper[out], lower[out], upper[out])
        theta_dot[out[ok]] = guess[ok]
        retry = out[~ok]
        if len(retry):
            was_lower, was_upper = self.was_active
            guess, ok = box_qp_active_set(P[retry], g[retry], was_lower[rows[retry]],
                                          was_upper[rows[retry]], lower[retry], upper[retry])
            theta_dot[retry[ok]] = guess[ok]
            retry = retry[~ok]
        return retry
