r"""Reproduction (Sec. 2.4): the step-by-step optimal controller run over whole trajectories.

For t = 1 .. N-1, with :math:`c = \theta(t-1) - \theta^d(t)` and :math:`d = x(t-1) - x^d(t)`,
each step solves Eq. 8 subject to Eq. 7 (Eq. 13, or a bounded QP) and integrates
:math:`\theta(t) = \theta(t-1) + \dot\theta(t)`. The hand path x(t) is recomputed by forward
kinematics from :math:`\theta(t)`, not integrated as :math:`x(t-1) + J\dot\theta(t)` as the
paper writes: the linearisation of Eq. 7 would otherwise accumulate drift between the
reported hand path and the one the robot really follows.

One loop, :func:`run`, advances B reproductions of the same length and weights together,
one control step at a time: :func:`reproduce` is a batch of one, :func:`reproduce_batch` the
lockstep batch of a cost map. Each step's QPs are solved by a :class:`.batch_step.StepSolves`
(row by row by the backend, or all rows at once: :mod:`.batch_step`), then tested against
the true cost before they are taken (:func:`.steps.accept_steps`: a line search and a
Levenberg-Marquardt damping where the linear model of Eq. 7 fails).

Bimanual tasks work the same way: the robot's end effectors are stacked (m = 3E rows), so
both hands are one QP over all joints. :func:`prepare` checks the inputs and sets up the
controller; :func:`summarise_batch` judges the finished runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..exceptions import StepDataError
from ..kinematics import Robot
from ..metric.cost import controller_weights, normalised_cost
from .backends import StepSolver, make_solver
from .batch_step import LockstepSolves, RowSolves, StepData, StepSolves
from .collision import step_within_rows
from .fused import FusedStep, fused_steps
from .limits import JointLimits, Limit, StepBounds, limit_excursions
from .steps import StepModel, StepProblem, accept_steps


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


def at_step(W: np.ndarray, t: int) -> np.ndarray:
    """Return the weight diagonal of step t: row t of a per-step array, else the constant one."""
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


@dataclass(frozen=True)
class Feasibility:
    """When a reproduction counts as feasible (:attr:`Reproduction.feasible`).

    Attributes
    ----------
    tolerance : float
        Feasibility tolerance as a fraction of each signal's range rho_i.
    significant : float
        Signals with weight w_i >= ``significant`` must be reached.
    """

    tolerance: float = 0.05
    significant: float = 0.5


def reproduce(robot: Robot, desired: Desired, weights: TaskWeights,
              backend: str = "closed-form", start: np.ndarray | None = None,
              limits: bool | Sequence[Limit] = True, dt: float = 1 / 15,
              feasibility: Feasibility = Feasibility()) -> Reproduction:
    """Reproduce a task on ``robot`` by the optimal controller of Sec. 2.4.

    The loop :func:`run` with a batch of one, each step solved by the backend.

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
    limits : bool or sequence of Limit
        Bound each step by the joint position and velocity limits (:mod:`.limits`).
        QP backends solve the bounded problem; ``closed-form``, which cannot, solves Eq. 13
        and clips the step into the bounds (a projection, not the constrained optimum).
        A sequence of limits (e.g. a :class:`.collision.CollisionLimit`) adds their rows to
        the joint limits: a step that breaks one of them is replaced by the QP with the rows,
        solved by the backend (:func:`.collision.step_within_rows`); any other step is kept
        as it is.
    dt : float
        Control period [s] (the paper's 15 Hz by default), for the velocity limits.
    feasibility : Feasibility
        The tolerance and the weight from which a signal must be reached.

    Returns
    -------
    Reproduction
        ``feasible`` is True when, at every controlled step t = 1 .. N-1 and for every joint
        and hand coordinate i with w_i (at step t) >= ``feasibility.significant``,
        ``|e_i(t)| <= feasibility.tolerance * rho_i``.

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
    one = controller._replace(desired=Desired(theta_d[None], x_d[None]),
                              theta0=controller.theta0[None],
                              start_outside=np.array([controller.start_outside]))
    return run(robot, one, weights, feasibility, lockstep=False)[0]


def reproduce_batch(robot: Robot, desired: Desired, weights: TaskWeights,
                    backend: str = "closed-form", start: np.ndarray | None = None,
                    limits: bool | Sequence[Limit] = True, dt: float = 1 / 15,
                    feasibility: Feasibility = Feasibility()) -> list[Reproduction]:
    """Reproduce B tasks with the same weights in lockstep (the result of B :func:`reproduce`).

    The loop :func:`run`, each step's QPs solved for all rows at once
    (:class:`.batch_step.LockstepSolves`).

    Parameters
    ----------
    robot : Robot
        The imitator (m = 3E rows).
    desired : Desired
        ``theta_d`` (B, N, n) [rad] and ``x_d`` (B, N, m) [m] of each reproduction.
    weights : TaskWeights
        Shared by all B reproductions; constant or per step (W(t), rows indexed like N).
    backend, limits, dt, feasibility
        As in :func:`reproduce`. Bounded steps are exact QP solutions (the box-QP shortcut
        of :mod:`.box_qp` for the ``exact`` backends, else the backend's own): for
        ``closed-form`` and ``daqp`` that is what :func:`reproduce` computes, for the
        iterative backends :func:`reproduce` differs by their tolerance.
    start : array, shape (B, n), optional
        theta(0) of each; defaults to ``theta_d[:, 0]`` clipped into the limits, as in
        :func:`reproduce`.

    Returns
    -------
    list of Reproduction
        One per batch entry, as :func:`reproduce` would return it.

    Raises
    ------
    StepDataError, BackendError, SolverError
        As :func:`reproduce` does.
    """
    controller = prepare(robot, desired, weights, backend, start, limits, dt)
    theta_d = controller.desired.theta_d
    if theta_d.ndim != 3:
        raise StepDataError("desired", f"theta_d has shape {theta_d.shape}; expected (B, N, n)")
    return run(robot, controller, weights, feasibility, lockstep=True)


def run(robot: Robot, controller: Controller, weights: TaskWeights, feasibility: Feasibility,
        lockstep: bool, stop: StayWithin | None = None) -> list[Reproduction]:
    """Run the control loop of Sec. 2.4 over B reproductions advanced together, t = 1 .. N-1.

    Parameters
    ----------
    robot : Robot
    controller : Controller
        From :func:`prepare`, with the batch axis: targets (B, N, .), theta0 (B, n),
        start_outside (B,).
    weights : TaskWeights
        As given to :func:`prepare` (for the reported cost).
    feasibility : Feasibility
    lockstep : bool
        Solve each step's QPs for all rows at once (:class:`.batch_step.LockstepSolves`)
        rather than row by row by the backend (:class:`.batch_step.RowSolves`).
    stop : StayWithin, optional
        End a row's run at its first step outside the tube (:class:`StayWithin`); the rows
        are independent, so the others run on exactly as without it. A stopped row's
        :class:`Reproduction` holds the samples 0 .. t of its run.
    """
    theta_d, x_d = controller.desired
    W_theta, W_x, joint_limits = controller.W_theta, controller.W_x, controller.joint_limits
    B, N, n = theta_d.shape
    kinematics = robot.forward_and_jacobian_batch if lockstep else _one_row(robot)
    loop = _Loop(controller, kinematics, lockstep)
    fused = None if controller.rows else fused_steps(robot, controller.solver, controller.bounded,
                                                      joint_limits, lockstep)
    # Time-major (N, B, .) so that every step's rows are contiguous for Pinocchio.
    theta_dT = np.ascontiguousarray(np.swapaxes(theta_d, 0, 1))
    x_dT = np.ascontiguousarray(np.swapaxes(x_d, 0, 1))
    theta = np.empty((N, B, n))
    x = np.empty((N, B, robot.m))
    q = np.array(controller.theta0, dtype=float)
    x_q, J = kinematics(q)
    theta[0], x[0] = q, x_q
    live = np.arange(B)  # the rows still running, and the samples of each row's run
    samples = np.full(B, N)
    # each live row's damping, last step theta(t-1) - theta(t-2) (None at first) and active set
    now = _Rows(q, x_q, J, np.zeros(B), None, StepBounds(np.zeros((B, n), dtype=bool),
                                                         np.zeros((B, n), dtype=bool))
                if lockstep else None)
    for t in range(1, N):
        every = len(live) == B
        theta_dt = theta_dT[t] if every else theta_dT[t, live]
        x_dt = x_dT[t] if every else x_dT[t, live]
        Wt = (at_step(W_theta, t), at_step(W_x, t))
        if fused is None:
            now = _general_steps(loop, t, now, (theta_dt, x_dt), Wt)
        else:
            now = _fused_then_general(loop, fused, t, now, (theta_dt, x_dt), Wt)
        if every:
            theta[t], x[t] = now.theta, now.x
        else:
            theta[t, live], x[t, live] = now.theta, now.x
        if stop is None or t < stop.after:
            continue
        out = stop.outside(t, now.x, x_dt)
        if out.any():
            samples[live[out]] = t + 1
            live, now = live[~out], now.take(~out)
            if not len(live):
                break
    theta_b, x_b = np.swapaxes(theta, 0, 1), np.swapaxes(x, 0, 1)
    start_outside = np.asarray(controller.start_outside)
    if stop is None:
        return summarise_batch(robot, theta_b, x_b, controller.desired, weights, feasibility,
                               start_outside)
    out_list: list[Reproduction | None] = [None] * B
    for length in np.unique(samples).tolist():  # the rows stopped after the same samples
        rows = np.flatnonzero(samples == length)
        part = summarise_batch(robot, theta_b[rows, :length], x_b[rows, :length],
                               Desired(theta_d[rows, :length], x_d[rows, :length]),
                               _first_samples(weights, length), feasibility,
                               start_outside[rows])
        for b, rep in zip(rows.tolist(), part, strict=True):
            out_list[b] = rep
    return [rep for rep in out_list if rep is not None]


class _Rows(NamedTuple):
    """The live rows' state between control steps of :func:`run`.

    Attributes
    ----------
    theta, x, J : array, shapes (B, n), (B, m), (B, m, n)
        theta(t-1), its hand positions and Jacobians.
    damping : array, shape (B,)
        The damping each row's next step starts from (:func:`.steps.accept_steps`).
    previous : array, shape (B, n), or None
        theta(t-1) - theta(t-2); None before the first step.
    active : StepBounds or None
        The last steps' active bounds (lockstep only, :meth:`.batch_step.StepSolves.active`).
    """

    theta: np.ndarray
    x: np.ndarray
    J: np.ndarray
    damping: np.ndarray
    previous: np.ndarray | None
    active: StepBounds | None

    def take(self, rows: np.ndarray) -> _Rows:
        """Return the state of some rows (an index or boolean array)."""
        def part(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[rows]
        active = self.active
        return _Rows(self.theta[rows], self.x[rows], self.J[rows], self.damping[rows],
                     part(self.previous), None if active is None else
                     StepBounds(active.lower[rows], active.upper[rows]))


class _Loop(NamedTuple):
    """What every control step of :func:`run` shares: the controller, the kinematics, the mode."""

    controller: Controller
    kinematics: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    lockstep: bool


def _general_steps(loop: _Loop, t: int, now: _Rows, targets: tuple[np.ndarray, np.ndarray],
                   weights: tuple[np.ndarray, np.ndarray]) -> _Rows:
    """One control step t of the rows ``now``, towards ``targets`` (theta_d(t), x_d(t)).

    The step QPs (:class:`.batch_step.StepSolves`), tested against the true cost
    (:func:`.steps.accept_steps`) or projected into the bounds, then kept within the
    controller's rows; ``weights`` the diagonals of step t.
    """
    controller, kinematics, lockstep = loop
    solver, bounded, joint_limits = controller.solver, controller.bounded, controller.joint_limits
    advance = joint_limits.advance if joint_limits is not None else np.add
    (theta_dt, x_dt), (Wt_theta, Wt_x) = targets, weights
    q, x_q, J, damping, previous, active = now
    bounds = None if joint_limits is None else joint_limits.bounds(q)
    data = StepData(J, q - theta_dt, x_q - x_dt, Wt_theta, Wt_x, bounds)
    solves: StepSolves = (LockstepSolves(solver, bounded, data, t, active) if lockstep
                          else RowSolves(solver, bounded, data, t))
    theta_dot = solves.solve(np.arange(len(q)), np.zeros(len(q)))
    active = solves.active(theta_dot)
    if joint_limits is not None and not bounded:  # a projection: no search
        new = joint_limits.advance(q, theta_dot)
        x_new, J_new = kinematics(new)
    else:
        new, x_new, J_new, damping = accept_steps(
            StepModel(kinematics, advance, solves.solve),
            StepProblem(q, x_q, J, theta_dt, x_dt, Wt_theta, Wt_x, bounds),
            theta_dot, damping, previous)
    if controller.rows and _within_rows(controller, data, q, new, advance):
        x_new, J_new = kinematics(new)
    return _Rows(new, x_new, J_new, damping, new - q, active)


def _fused_then_general(loop: _Loop, fused: FusedStep, t: int, now: _Rows,
                        targets: tuple[np.ndarray, np.ndarray],
                        weights: tuple[np.ndarray, np.ndarray]) -> _Rows:
    """:func:`_general_steps` with the common rows' steps by the fused kernel (:mod:`.fused`).

    The rows the kernel leaves take the general path; the result is the same.
    """
    q = now.theta
    step = fused((q, now.x, now.J, now.damping, now.active, now.previous), targets, weights)
    active = now.active
    if active is not None and loop.controller.bounded and loop.controller.joint_limits is not None:
        active = StepBounds(step.theta_dot <= step.bounds.lower,
                            step.theta_dot >= step.bounds.upper)
    if step.ok[0] if len(q) == 1 else step.ok.all():  # one row: no NumPy reduction
        return _Rows(step.theta, step.x, step.J, step.damping, step.theta - q, active)
    slow = np.flatnonzero(~step.ok)
    if len(slow) == len(q):
        return _general_steps(loop, t, now, targets, weights)
    part = _general_steps(loop, t, now.take(slow), (targets[0][slow], targets[1][slow]),
                          weights)
    previous = step.theta - q
    assert part.previous is not None  # a step was taken
    for whole, piece in ((step.theta, part.theta), (step.x, part.x), (step.J, part.J),
                         (step.damping, part.damping), (previous, part.previous)):
        whole[slow] = piece  # the kernel's fresh arrays
    if active is not None and part.active is not None:
        active = StepBounds(active.lower.copy(), active.upper.copy())
        active.lower[slow], active.upper[slow] = part.active
    return _Rows(step.theta, step.x, step.J, step.damping, previous, active)


class StayWithin(NamedTuple):
    """The tube a run must stay in, for :func:`run` to end a row's run at its first step outside.

    From step ``after`` on, every hand coordinate that ``must[t]`` marks must be within
    ``tolerance`` of its target x_d(t): once outside, the run cannot count as reaching
    (the reachability test of :func:`~oc_imitation.imitate.reproduce_many`), so the rest of it
    is not computed.

    Attributes
    ----------
    must : array of bool, shape (N, m)
        Which coordinate is constrained at which step.
    after : int
        The first step the tube holds.
    tolerance : float
        [m].
    """

    must: np.ndarray
    after: int
    tolerance: float

    def outside(self, t: int, x: np.ndarray, x_d: np.ndarray) -> np.ndarray:
        """Return which rows of x(t) (B, m) are outside the tube about x_d(t) (B, m), (B,) bool."""
        return (~(np.abs(x - x_d) <= self.tolerance) & self.must[t]).any(axis=1)


def _first_samples(weights: TaskWeights, length: int) -> TaskWeights:
    """Return the weights of the first ``length`` samples (per-step rows cut, constant kept)."""
    def cut(w: np.ndarray) -> np.ndarray:
        return w[:length] if np.ndim(w) == 2 else w
    return weights._replace(w_theta=cut(weights.w_theta), w_x=cut(weights.w_x))


def _within_rows(controller: Controller, data: StepData, theta: np.ndarray,
                 after: np.ndarray, advance: Callable) -> bool:
    """Replace, in place, each row's step that breaks a limit's rows by the QP with the rows.

    The limits are ``controller.rows``, the QP is solved by ``controller.solver``.

    ``theta`` (B, n) the postures theta(t-1), ``after`` (B, n) theta(t) as taken; returns
    whether any step was replaced.
    """
    changed = False
    for b in range(len(theta)):
        rows = [limit.inequalities(theta[b]) for limit in controller.rows]
        G = np.concatenate([r.G for r in rows])
        h = np.concatenate([r.h for r in rows])
        both = type(rows[0])(G, h)
        replaced = both.violated_by(after[b] - theta[b])
        if replaced:
            bounds = None if data.bounds is None else type(data.bounds)(data.bounds.lower[b],
                                                                         data.bounds.upper[b])
            step = step_within_rows(controller.solver, data.J[b], data.c[b], data.d[b],
                                    data.W_theta, data.W_x, bounds, both)
            after[b] = advance(theta[b], step)
        shortened = _admitted(controller.rows, theta[b], after[b])
        if shortened is not None:
            after[b] = shortened
        changed = changed or replaced or shortened is not None
    return changed


#: Halvings of a step whose posture a limit does not admit, before the step is dropped.
MAX_HALVINGS = 6


def _admitted(limits: Sequence[Limit], theta: np.ndarray, after: np.ndarray) -> np.ndarray | None:
    """Return ``after`` (n,) moved back towards ``theta`` until every limit admits it, or None.

    None where every limit admits ``after`` as it is; the step is halved at most
    :data:`MAX_HALVINGS` times, then dropped (the posture held at ``theta``, which a limit
    admits: nothing moved deeper).
    """
    if all(limit.admits(theta, after) for limit in limits):
        return None
    step = after - theta
    for _ in range(MAX_HALVINGS):
        step = 0.5 * step
        if all(limit.admits(theta, theta + step) for limit in limits):
            return theta + step
    return theta.copy()


def _one_row(robot: Robot) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """:meth:`Robot.forward_and_jacobian` of a batch of one posture, shapes (1, m), (1, m, n)."""
    def kinematics(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x_q, J_q = robot.forward_and_jacobian(q[0])
        return x_q[None], J_q[None]
    return kinematics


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
    rows : tuple of Limit
        Limits beyond the joint limits whose rows each step must keep (:func:`reproduce`).
    """

    desired: Desired
    solver: StepSolver
    W_theta: np.ndarray
    W_x: np.ndarray
    bounded: bool
    joint_limits: JointLimits | None
    theta0: np.ndarray
    start_outside: float | np.ndarray
    rows: tuple[Limit, ...] = ()


def prepare(robot: Robot, desired: Desired, weights: TaskWeights, backend: str = "closed-form",
            start: np.ndarray | None = None, limits: bool | Sequence[Limit] = True,
            dt: float = 1 / 15) -> Controller:
    """Check a reproduction's inputs and set up its controller.

    Check a reproduction's inputs and set up its controller, for :func:`reproduce` and
    :func:`reproduce_batch` alike.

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
    rows = () if isinstance(limits, bool) else tuple(limits)
    bounded = limits if isinstance(limits, bool) else True  # the joint limits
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
        theta0 = np.clip(theta_d[..., 0, :], robot.lower, robot.upper) if bounded else \
            theta_d[..., 0, :]
    else:
        theta0 = np.asarray(start, dtype=float)
        if theta0.shape != batch + (n,) or not np.isfinite(theta0).all():
            raise StepDataError("start", f"must be finite, of shape {batch + (n,)}; got "
                                f"shape {theta0.shape}")
    solver = make_solver(backend, n, m)
    outside = limit_excursions(theta0.reshape(-1, 1, n), robot.lower, robot.upper)
    return Controller(Desired(theta_d, x_d), solver, W_theta, W_x, bounded and solver.supports_bounds,
                      JointLimits(robot.lower, robot.upper, robot.velocity_limit, dt)
                      if bounded else None, theta0, outside if batch else float(outside[0]),
                      rows)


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
                    weights: TaskWeights, feasibility: Feasibility,
                    start_outside: np.ndarray) -> list[Reproduction]:
    """Return the :class:`Reproduction` of B finished runs: cost (Eq. 4), feasibility, limit excursion.

    ``theta`` (B, N, n) and ``x`` (B, N, m) the reproduced trajectories of :func:`run`,
    ``desired`` their targets alike, ``start_outside`` (B,); the other arguments as in
    :func:`reproduce`.
    """
    tolerance, significant = feasibility.tolerance, feasibility.significant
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
    excursion = limit_excursions(theta, robot.lower, robot.upper).tolist()
    return [Reproduction(theta[b], x[b], H_steps[b], float(H_steps[b].mean()) if N else 0.0,
                         bool(feasible[b]), excursion[b], float(start_outside[b]))
            for b in range(B)]
