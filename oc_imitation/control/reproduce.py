r"""Reproduction (Sec. 2.4): the step-by-step optimal controller run over a whole trajectory.

For t = 1 .. N-1, with :math:`c = \theta(t-1) - \theta^d(t)` and :math:`d = x(t-1) - x^d(t)`,
each step solves Eq. 8 subject to Eq. 7 (Eq. 13, or a bounded QP) and integrates
:math:`\theta(t) = \theta(t-1) + \dot\theta(t)`. The hand path x(t) is recomputed by forward
kinematics from :math:`\theta(t)`, not integrated as :math:`x(t-1) + J\dot\theta(t)` as the
paper writes: the linearisation of Eq. 7 would otherwise accumulate drift between the
reported hand path and the one the robot really follows.

Each step is tested against the true cost before it is taken (:mod:`.steps`:
:func:`~.steps.accept_steps`, a line search and a Levenberg-Marquardt damping where the
linear model of Eq. 7 fails).

Bimanual tasks work the same way: the robot's end effectors are stacked (m = 3E rows), so
both hands are one QP over all joints. :func:`prepare` checks the inputs and sets up the
controller for this loop and for the lockstep one of :mod:`.batched` alike;
:func:`summarise_batch` judges the finished runs of both.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from ..exceptions import SolverError, StepDataError
from ..kinematics import Robot
from ..metric.cost import controller_weights, normalised_cost
from .backends import StepSolver, make_solver
from .limits import JointLimits, limit_excursion
from .steps import accept_steps, damped_step


class Desired(NamedTuple):
    """Desired trajectories, from the retrieval of Sec. 2.2.

    Attributes
    ----------
    theta_d : array, shape (N, n)
        Desired joint angles [rad].
    x_d : array, shape (N, m)
        Desired stacked end-effector positions [m], in the robot's end-effector order.
    """

    theta_d: np.ndarray
    x_d: np.ndarray


class TaskWeights(NamedTuple):
    """Signal weights w_i (Eq. 5) and sensor ranges rho_i (see :mod:`..metric.cost`).

    The weights are constant over the task (Eq. 5, the paper's experiments) or given per
    desired sample, W(t) (the per-phase weights the paper's Sec. 5 proposes): row t then
    weighs the step that moves towards ``theta_d(t)`` and ``x_d(t)``, and the reported cost
    and feasibility at step t use the same row. Either array may be constant while the other
    varies.

    Attributes
    ----------
    w_theta : array, shape (n,) or (N, n)
        Joint weights in [0, 1], constant or one row per desired sample.
    w_x : array, shape (m,) or (N, m)
        Hand-coordinate weights in [0, 1], constant or one row per desired sample.
    rho_theta : array, shape (n,)
        Joint ranges [rad] (> 0).
    rho_x : array, shape (m,)
        Hand-coordinate ranges [m] (> 0).
    """

    w_theta: np.ndarray
    w_x: np.ndarray
    rho_theta: np.ndarray
    rho_x: np.ndarray

    @property
    def time_varying(self) -> bool:
        """Whether either weight is given per step (a 2-D array)."""
        return np.ndim(self.w_theta) == 2 or np.ndim(self.w_x) == 2

    def signal_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """All weights and ranges in signal order (joints, then hand rows).

        Returns
        -------
        w : array, shape (n + m,) or (N, n + m)
            Per step when :attr:`time_varying` (a constant part repeated on every row).
        rho : array, shape (n + m,)
        """
        w_theta, w_x = np.asarray(self.w_theta, dtype=float), np.asarray(self.w_x, dtype=float)
        rho = np.concatenate([self.rho_theta, self.rho_x])
        if not self.time_varying:
            return np.concatenate([w_theta, w_x]), rho
        N = (w_theta if w_theta.ndim == 2 else w_x).shape[0]
        return np.concatenate([np.broadcast_to(w_theta, (N, w_theta.shape[-1])),
                               np.broadcast_to(w_x, (N, w_x.shape[-1]))], axis=1), rho


def _damped_single(solver: StepSolver, J: np.ndarray, c: np.ndarray, d: np.ndarray,
                   W_theta: np.ndarray, W_x: np.ndarray, lower: np.ndarray | None,
                   upper: np.ndarray | None, rows: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """:data:`DampedSolve` of :func:`reproduce`'s single row."""
    return damped_step(solver, J, c, d, W_theta, W_x, float(mu[0]), lower, upper)[None]


def at_step(W: np.ndarray, t: int) -> np.ndarray:
    """The weight diagonal of step t: row t of a per-step array, else the constant one."""
    return W[t] if W.ndim == 2 else W


class Reproduction(NamedTuple):
    """Result of :func:`reproduce`.

    Attributes
    ----------
    theta : array, shape (N, n)
        Joint angles [rad]; ``theta[0]`` is the start.
    x : array, shape (N, m)
        Hand positions by forward kinematics of ``theta`` [m].
    H_steps : array, shape (N,)
        Reported cost H(t) in [0, 1] (:func:`..metric.cost.normalised_cost`).
    H : float
        Mean of ``H_steps``, in [0, 1].
    feasible : bool
        Every significant target reached within tolerance (see :func:`reproduce`).
    joint_limit_violation : float
        Largest excursion of ``theta`` past a joint limit [rad], 0.0 when none.
    start_outside : float
        How far the start was outside the joint limits [rad], 0.0 when inside; such a start
        is brought back at the velocity limits (:mod:`.limits`).
    """

    theta: np.ndarray
    x: np.ndarray
    H_steps: np.ndarray
    H: float
    feasible: bool
    joint_limit_violation: float
    start_outside: float


def reproduce(robot: Robot, desired: Desired, weights: TaskWeights,
              backend: str = "closed-form", start: np.ndarray | None = None,
              limits: bool = True, dt: float = 1 / 15, tolerance: float = 0.05,
              significant: float = 0.5) -> Reproduction:
    """Reproduce a task on ``robot`` by the optimal controller of Sec. 2.4.

    Parameters
    ----------
    robot : Robot
        The imitator, with m = 3E stacked end-effector rows.
    desired : Desired
        ``theta_d`` (N, n) and ``x_d`` (N, m).
    weights : TaskWeights
        The controller uses W_ii = w_i / rho_i^2 (:func:`..metric.cost.controller_weights`),
        at step t the row t of per-step weights W(t).
    backend : str
        Solver backend (:func:`.backends.available_backends`).
    start : array, shape (n,), optional
        theta(0) [rad]; defaults to ``theta_d[0]``, clipped into the joint limits when
        ``limits`` is on (targets learnt on another body, or averaged at a limit, may lie
        past this robot's limits). A given start outside the limits is brought back
        (``start_outside`` reports by how much), never an infeasible QP.
    limits : bool
        Bound each step by the joint position and velocity limits (:mod:`.limits`).
        QP backends solve the bounded problem; ``closed-form``, which cannot, solves Eq. 13
        and clips the step into the bounds (a projection, not the constrained optimum).
    dt : float
        Control period [s] (the paper's 15 Hz by default), for the velocity limits.
    tolerance : float
        Feasibility tolerance as a fraction of each signal's range rho_i.
    significant : float
        Signals with weight w_i >= ``significant`` must be reached.

    Returns
    -------
    Reproduction
        ``feasible`` is True when, at every controlled step t = 1 .. N-1 and for every joint
        and hand coordinate i with w_i (at step t) >= ``significant``,
        ``|e_i(t)| <= tolerance * rho_i``.

    Raises
    ------
    StepDataError
        Unusable inputs (:func:`prepare`).
    BackendError
        Unknown backend.
    SolverError
        The solver failed; the message names the step.
    """
    controller = prepare(robot, desired, weights, backend, start, limits, dt)
    theta_d, x_d = controller.desired
    solver, W_theta, W_x = controller.solver, controller.W_theta, controller.W_x
    joint_limits = controller.joint_limits
    N, n = theta_d.shape
    theta = np.empty((N, n))
    x = np.empty((N, robot.m))
    theta[0] = controller.theta0
    x[0], J = robot.forward_and_jacobian(theta[0])
    damping = np.zeros(1)

    def kinematics(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x_q, J_q = robot.forward_and_jacobian(q[0])  # one row: this loop's single posture
        return x_q[None], J_q[None]

    for t in range(1, N):
        c = theta[t - 1] - theta_d[t]
        d = x[t - 1] - x_d[t]
        W_theta_t, W_x_t = at_step(W_theta, t), at_step(W_x, t)
        lower = upper = None
        if joint_limits is not None:
            lower, upper = joint_limits.bounds(theta[t - 1])
        try:
            if controller.bounded:
                theta_dot = solver.solve(J, c, d, W_theta_t, W_x_t, lower, upper).theta_dot
            else:
                theta_dot = solver.solve(J, c, d, W_theta_t, W_x_t).theta_dot
                if joint_limits is not None:
                    np.clip(theta_dot, lower, upper, out=theta_dot)
        except SolverError as exc:
            raise SolverError(exc.backend, exc.detail, step=t) from exc
        except StepDataError as exc:  # the inputs were checked: the robot's kinematics broke
            raise StepDataError(exc.path, f"{exc.message} (at step {t})") from exc
        if joint_limits is not None and not controller.bounded:  # a projection: no search
            theta[t] = joint_limits.advance(theta[t - 1], theta_dot)
            x[t], J = robot.forward_and_jacobian(theta[t])
            continue
        damped = functools.partial(_damped_single, solver, J, c, d, W_theta_t, W_x_t, lower,
                                   upper)
        step = accept_steps(
            kinematics, joint_limits.advance if joint_limits is not None else np.add, damped,
            theta[t - 1][None], x[t - 1][None], J[None], theta_dot[None], theta_d[t][None],
            x_d[t][None], W_theta_t, W_x_t, None if lower is None else lower[None],
            None if upper is None else upper[None], damping,
            None if t < 2 else (theta[t - 1] - theta[t - 2])[None])
        theta[t], x[t], J, damping = step.theta[0], step.x[0], step.J[0], step.damping
    return summarise_batch(robot, theta[None], x[None], Desired(theta_d[None], x_d[None]),
                           weights, tolerance, significant,
                           np.array([controller.start_outside]))[0]


class Controller(NamedTuple):
    """A reproduction's controller, set up once for its loop by :func:`prepare`.

    Attributes
    ----------
    desired : Desired
        The checked targets as float arrays, (N, .) or with a batch axis (B, N, .).
    solver : StepSolver
        The step solver, owned by this reproduction (its warm start is no one else's).
    W_theta : array, shape (n,) or (N, n)
        Joint weight diagonals of Eq. 6 [rad^-2], constant or per step.
    W_x : array, shape (m,) or (N, m)
        Hand weight diagonals of Eq. 6 [m^-2], constant or per step.
    bounded : bool
        The solver takes the joint-limit bounds; with limits on and this False, Eq. 13's
        step is clipped into them instead.
    joint_limits : JointLimits or None
        The joints' step bounds, None with limits off.
    theta0 : array, shape (n,) or (B, n)
        theta(0) [rad].
    start_outside : float or array, shape (B,)
        How far theta(0) is outside the joint limits [rad] (0 when inside).
    """

    desired: Desired
    solver: StepSolver
    W_theta: np.ndarray
    W_x: np.ndarray
    bounded: bool
    joint_limits: JointLimits | None
    theta0: np.ndarray
    start_outside: float | np.ndarray


def prepare(robot: Robot, desired: Desired, weights: TaskWeights, backend: str = "closed-form",
            start: np.ndarray | None = None, limits: bool = True,
            dt: float = 1 / 15) -> Controller:
    """Check a reproduction's inputs and set up its controller, for :func:`reproduce` and the
    lockstep :func:`.batched.reproduce_batch` alike.

    Parameters
    ----------
    robot, backend, limits, dt
        As in :func:`reproduce`.
    desired : Desired
        ``theta_d`` (N, n) and ``x_d`` (N, m), or B of each: (B, N, n) and (B, N, m).
    weights : TaskWeights
        Constant or per step (N rows).
    start : array, shape (n,) or (B, n), optional
        theta(0) [rad]; defaults to ``theta_d[..., 0, :]``, clipped into the joint limits when
        ``limits`` is on (the nearest posture this robot can take).

    Raises
    ------
    StepDataError
        Shapes that do not fit the robot or each other, NaN or inf in the targets, the
        weights or the start, negative weights, ranges that are not > 0.
    BackendError
        Unknown backend.
    """
    n, m = robot.n, robot.m
    theta_d = np.asarray(desired.theta_d, dtype=float)
    x_d = np.asarray(desired.x_d, dtype=float)
    if (theta_d.ndim not in (2, 3) or theta_d.shape[-2] < 1 or theta_d.shape[-1] != n
            or x_d.shape != theta_d.shape[:-1] + (m,)):
        lead = "B, N" if theta_d.ndim == 3 else "N"
        raise StepDataError("desired", f"theta_d {theta_d.shape} and x_d {x_d.shape} do not "
                            f"match ({lead}, {n}) and ({lead}, {m}) with N >= 1 for {robot!r}")
    batch, N = theta_d.shape[:-2], theta_d.shape[-2]
    for name, a in (("theta_d", theta_d), ("x_d", x_d)):
        if not np.isfinite(a).all():
            sample = np.argwhere(~np.isfinite(a))[0][:-1]
            raise StepDataError("desired", f"{name} has NaN or inf at sample "
                                f"{', '.join(map(str, sample))}")
    check_weights(weights, N, n, m)
    with np.errstate(over="ignore", divide="ignore"):  # reported just below
        W_theta = controller_weights(weights.w_theta, weights.rho_theta)
        W_x = controller_weights(weights.w_x, weights.rho_x)
    if not (np.isfinite(W_theta).all() and np.isfinite(W_x).all()):
        raise StepDataError("weights", "w / rho^2 (Eq. 6) overflows; the ranges rho are too "
                            "small for their weights")
    if start is None:
        theta0 = np.clip(theta_d[..., 0, :], robot.lower, robot.upper) if limits else \
            theta_d[..., 0, :]
    else:
        theta0 = np.asarray(start, dtype=float)
        if theta0.shape != batch + (n,) or not np.isfinite(theta0).all():
            raise StepDataError("start", f"must be finite, of shape {batch + (n,)}; got "
                                f"shape {theta0.shape}")
    solver = make_solver(backend, n, m)
    outside = np.array([limit_excursion(q, robot.lower, robot.upper)
                        for q in theta0.reshape(-1, n)])
    return Controller(Desired(theta_d, x_d), solver, W_theta, W_x, limits and solver.supports_bounds,
                      JointLimits(robot.lower, robot.upper, robot.velocity_limit, dt)
                      if limits else None, theta0, outside if batch else float(outside[0]))


def check_weights(weights: TaskWeights, N: int, n: int, m: int) -> None:
    """Refuse weights that do not fit N desired samples of n joints and m hand rows.

    Each w must be (size,) or (N, size), finite and >= 0; each range rho (size,), finite
    and > 0.

    Raises
    ------
    StepDataError
        Naming the field at fault.
    """
    for name, w, size in (("w_theta", weights.w_theta, n), ("w_x", weights.w_x, m)):
        if np.shape(w) not in ((size,), (N, size)):
            raise StepDataError(f"weights.{name}", f"has shape {np.shape(w)}, expected "
                                f"({size},) or ({N}, {size}) (one row per desired sample)")
        w = np.asarray(w, dtype=float)
        if not np.isfinite(w).all() or (w < 0).any():
            raise StepDataError(f"weights.{name}", "must be finite and >= 0")
    for name, rho, size in (("rho_theta", weights.rho_theta, n), ("rho_x", weights.rho_x, m)):
        rho = np.asarray(rho, dtype=float)
        if rho.shape != (size,) or not np.isfinite(rho).all() or (rho <= 0).any():
            raise StepDataError(f"weights.{name}", f"must be finite and > 0, of shape "
                                f"({size},); got shape {rho.shape}")


def summarise_batch(robot: Robot, theta: np.ndarray, x: np.ndarray, desired: Desired,
                    weights: TaskWeights, tolerance: float, significant: float,
                    start_outside: np.ndarray) -> list[Reproduction]:
    """The :class:`Reproduction` of B finished runs: cost (Eq. 4), feasibility, limit excursion.

    Shared by :func:`reproduce` (B = 1) and the lockstep :func:`.batched.reproduce_batch`;
    ``theta`` (B, N, n) and ``x`` (B, N, m) the reproduced trajectories, ``desired`` their
    targets alike, ``start_outside`` (B,); the other arguments as in :func:`reproduce`.
    """
    w, rho = weights.signal_weights()
    errors = np.concatenate([theta - desired.theta_d, x - desired.x_d], axis=2)
    B, N, K = errors.shape
    H_steps = normalised_cost(errors.reshape(B * N, K), np.tile(w, (B, 1)) if w.ndim == 2 else w,
                              rho).H_steps.reshape(B, N)
    must = w >= significant
    if w.ndim == 1:
        feasible = np.all(np.abs(errors[:, 1:, must]) <= tolerance * rho[must], axis=(1, 2))
    else:  # w_i(t): signal i must be reached at the steps where it is significant
        feasible = np.all((np.abs(errors[:, 1:]) <= tolerance * rho) | ~must[1:], axis=(1, 2))
    return [Reproduction(theta[b], x[b], H_steps[b], float(H_steps[b].mean()) if N else 0.0,
                         bool(feasible[b]), limit_excursion(theta[b], robot.lower, robot.upper),
                         float(start_outside[b])) for b in range(B)]
