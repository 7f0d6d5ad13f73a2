r"""Reproduction (Sec. 2.4): the step-by-step optimal controller run over a whole trajectory.

For t = 1 .. N-1, with :math:`c = \theta(t-1) - \theta^d(t)` and :math:`d = x(t-1) - x^d(t)`,
each step solves Eq. 8 subject to Eq. 7 (Eq. 13, or a bounded QP) and integrates
:math:`\theta(t) = \theta(t-1) + \dot\theta(t)`. The hand path x(t) is recomputed by forward
kinematics from :math:`\theta(t)`, not integrated as :math:`x(t-1) + J\dot\theta(t)` as the
paper writes: the linearisation of Eq. 7 would otherwise accumulate drift between the
reported hand path and the one the robot really follows.

Eq. 13 minimises the step's cost with the hand linearised (Eq. 7): a Gauss-Newton step on the
true cost :math:`H(\theta) = \tfrac12 (\theta-\theta^d)^T W^\theta (\theta-\theta^d) + \tfrac12
(x(\theta)-x^d)^T W^x (x(\theta)-x^d)`. Where joints weigh (almost) nothing, P of Eq. 12 is
nearly singular along the arm's self-motion or at a singularity (an arm straight at its elbow
limit, a target beyond the reach), and there the linear model is wrong at the scale of its own
step: the true cost curves by the hand's second-order motion, which Gauss-Newton leaves out,
the step overshoots, the next one comes back, and the arm chatters at period 2 (on HOAP-2's
fondue with the pan moved 5 cm, two free shoulder joints reversed 96 times in 107 steps at
their velocity bound). :func:`accept_steps` therefore tests each step against the true cost. A
step that turns back on the previous one (their dot product < 0, the signature of that chatter)
and whose true fall of the cost is below :data:`MODEL_AGREEMENT` of the fall the linear model
predicted (the gain ratio of a trust-region method) is solved again with a Levenberg-Marquardt
damping :math:`\mu I` added to P, raised until it passes, and the damping is carried to the
next step while the model keeps failing. Any other step that raises the true cost is halved
until it does not (a backtracking line search along it). A step the linear model gets right is
taken whole, unchanged (mu = 0: Eq. 13 or the bounded QP exactly). A damped QP keeps the
bounds.

Bimanual tasks work the same way: the robot's end effectors are stacked (m = 3E rows), so
both hands are one QP over all joints. :func:`prepare` checks the inputs and sets up the
controller for this loop and for the lockstep one of :mod:`.batched` alike;
:func:`summarise_batch` judges the finished runs of both.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ..exceptions import SolverError, StepDataError
from ..kinematics import Robot
from ..metric.cost import controller_weights, normalised_cost
from .backends import StepSolver, make_solver
from .limits import JointLimits, limit_excursion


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


#: The least share of the linear model's predicted fall (Eq. 7) that the true step cost must
#: fall by for a step that turns back on the previous one to be taken as it is: the gain ratio
#: of a trust-region method, at the textbook 1/4 (Nocedal and Wright, Numerical Optimization,
#: Alg. 4.1). On a quadratic whose true curvature along the step is r times the model's, the
#: ratio is 2 - r, so 1/4 still lets a step overshoot by r = 1.75. Measured on HOAP-2's fondue
#: over 25 pan offsets within +-6 cm: the stream fell behind its clock at 8 of them by
#: 5.5-37 s undamped, at 5 by 1.2-9.4 s with 1/4, at 3 by 2.5-6.4 s with 0.9; but 0.9 changed
#: more cells of the paper's cost maps, and a stretched four-link arm with free joints settled
#: 1e5 times further above its cost's minimum after 30 steps (tests/test_singularity.py).
MODEL_AGREEMENT = 0.25

#: A damped step whose gain ratio reaches this passes a quarter of its damping
#: (:data:`DAMPING_GROWTH`) on to the next step; the damping stays otherwise, and is dropped
#: to 0 (the undamped Eq. 13) once below :data:`FIRST_DAMPING`.
GOOD_AGREEMENT = 0.95

#: The first Levenberg-Marquardt damping of a rejected step, relative to the mean diagonal of
#: Eq. 12's P (so independent of the weights' and the joints' units).
FIRST_DAMPING = 1e-3

#: The factor the damping grows by after each rejection (and shrinks by after a good step).
DAMPING_GROWTH = 4.0

#: Dampings tried before the undamped step is taken after all (the last 4^19 ~ 3e11 x the
#: first: a step that short is predicted to first order, so this is a guard, not a case).
MAX_DAMPINGS = 20

#: Halvings of a step whose true cost rises before the full step is taken after all (2^-30 ~ 1e-9).
MAX_HALVINGS = 30

#: A rise of the true step cost by this fraction or less is rounding, not an overshoot.
COST_ROUNDING = 1e-9


def step_cost(theta: np.ndarray, x: np.ndarray, theta_d: np.ndarray, x_d: np.ndarray,
              W_theta: np.ndarray, W_x: np.ndarray) -> np.ndarray:
    r"""The true cost of one step (Eq. 8 without the linearisation of Eq. 7), per row.

    :math:`\tfrac12 (\theta-\theta^d)^T W^\theta (\theta-\theta^d)
    + \tfrac12 (x-x^d)^T W^x (x-x^d)` with x the forward kinematics of theta.

    Parameters
    ----------
    theta, theta_d : array, shape (B, n)
        Joint angles and their targets [rad].
    x, x_d : array, shape (B, m)
        Hand positions (forward kinematics of ``theta``) and their targets [m].
    W_theta : array, shape (n,)
    W_x : array, shape (m,)
        Weight diagonals of Eq. 6.

    Returns
    -------
    array, shape (B,)
    """
    e, f = theta - theta_d, x - x_d
    return 0.5 * ((W_theta * e * e).sum(axis=-1) + (W_x * f * f).sum(axis=-1))


class AcceptedSteps(NamedTuple):
    """:func:`accept_steps`: the new postures and their kinematics, for the next step.

    Attributes
    ----------
    theta : array, shape (B, n)
        theta(t) [rad].
    x : array, shape (B, m)
        Hand positions of ``theta`` [m].
    J : array, shape (B, m, n)
        Their Jacobians (Eq. 7).
    damping : array, shape (B,)
        The damping mu the next step starts from (0: the undamped Eq. 13).
    """

    theta: np.ndarray
    x: np.ndarray
    J: np.ndarray
    damping: np.ndarray


#: ``solve(rows, mu)``: the step QP of the given batch rows solved again with ``mu[k] I``
#: added to P (Eq. 12), within the same bounds, array, shape (len(rows), n).
DampedSolve = Callable[[np.ndarray, np.ndarray], np.ndarray]


def model_fall(theta_dot: np.ndarray, c: np.ndarray, d: np.ndarray, J: np.ndarray,
               W_theta: np.ndarray, W_x: np.ndarray) -> np.ndarray:
    r"""The fall of the step cost that the linear model of Eq. 7 predicts, per row.

    :math:`H(0) - H(\dot\theta)` of Eq. 8 with :math:`\dot x = J \dot\theta`, the
    quantity Eq. 13 maximises.

    Parameters
    ----------
    theta_dot, c : array, shape (B, n)
        Steps and theta(t-1) - theta_d(t) [rad].
    d : array, shape (B, m)
        x(t-1) - x_d(t) [m].
    J : array, shape (B, m, n)
        Jacobians at theta(t-1).
    W_theta, W_x : array, shape (n,), (m,)
        Weight diagonals of Eq. 6.

    Returns
    -------
    array, shape (B,)
    """
    e = c + theta_dot
    f = d + (J @ theta_dot[:, :, None])[:, :, 0]
    return 0.5 * ((W_theta * (c * c - e * e)).sum(axis=-1)
                  + (W_x * (d * d - f * f)).sum(axis=-1))


def accept_steps(kinematics: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                 advance: Callable, solve: DampedSolve, theta: np.ndarray, x: np.ndarray,
                 J: np.ndarray, theta_dot: np.ndarray, theta_d: np.ndarray, x_d: np.ndarray,
                 W_theta: np.ndarray, W_x: np.ndarray, lower: np.ndarray | None = None,
                 upper: np.ndarray | None = None, damping: np.ndarray | None = None,
                 previous: np.ndarray | None = None) -> AcceptedSteps:
    r"""The new postures theta(t): each step taken where the linear model predicted it, else
    damped (Levenberg-Marquardt) or shortened until the true cost agrees.

    Eq. 13 (or the bounded QP) is a Gauss-Newton step on the true step cost
    :func:`step_cost`. It is taken unchanged where the true cost falls by at least
    :data:`MODEL_AGREEMENT` of the fall the linear model of Eq. 7 predicts
    (:func:`model_fall`; a shortfall within :data:`COST_ROUNDING` of the cost is rounding),
    the common case. A step short of that which turns back on the row's ``previous`` one
    (the period-2 chatter of the module docstring) is solved again with :math:`P + \mu I`
    (``solve``), mu starting at the row's ``damping`` or at :data:`FIRST_DAMPING` times the
    mean diagonal of P and growing by :data:`DAMPING_GROWTH` until the test passes, up to
    :data:`MAX_DAMPINGS` times (then the undamped step is taken). The damping shortens the
    step most along P's weakest directions, where the model fails, and leaves the rest nearly
    whole; as mu grows the step turns to a short steepest-descent one, which the model
    predicts to first order. The damping a row ends with is handed on to its next step (a
    Levenberg-Marquardt schedule: the next step starts damped, shrunk by
    :data:`DAMPING_GROWTH` after a step the model predicted to :data:`GOOD_AGREEMENT`, dropped
    to 0 below the first damping), so that it does not start undamped into the same overshoot.
    Any other step that raises the true cost is halved until it does not, up to
    :data:`MAX_HALVINGS` times (:func:`search_line`). Both keep the bounds: the damped QP has
    them, and a halving leaves a joint whose bounds exclude 0 (a start outside the limits being
    brought back, :mod:`.limits`) its full step; where such a forced step raises the cost (a
    predicted fall < 0) the true rise must not exceed the predicted one. The kinematics each
    test computes are returned, so the next control step does not compute them again.

    Parameters
    ----------
    kinematics : callable
        Forward kinematics and Jacobians of a (k, n) array of postures, returning
        ``(x, J)`` of shapes (k, m) and (k, m, n).
    advance : callable
        ``advance(theta, step)``: the posture after a step
        (:meth:`.limits.JointLimits.advance`, or a plain sum without limits).
    solve : callable
        ``solve(rows, mu)``, see :data:`DampedSolve`.
    theta, theta_d : array, shape (B, n)
        Postures theta(t-1) and the targets theta_d(t) [rad].
    x, x_d : array, shape (B, m)
        Hand positions x(t-1) and targets x_d(t) [m].
    J : array, shape (B, m, n)
        Jacobians at theta(t-1) (Eq. 7).
    theta_dot : array, shape (B, n)
        The undamped steps [rad per step], within the bounds.
    W_theta, W_x : array, shape (n,), (m,)
        Weight diagonals of step t (Eq. 6).
    lower, upper : array, shape (B, n), optional
        The steps' bounds (for the halving's forced joints).
    damping : array, shape (B,), optional
        The damping each row's previous step handed on (:attr:`AcceptedSteps.damping`);
        default 0.
    previous : array, shape (B, n), optional
        Each row's previous step theta(t-1) - theta(t-2); None at the first step (no step
        then counts as turning back).
    """
    c, d = theta - theta_d, x - x_d
    before = step_cost(theta, x, theta_d, x_d, W_theta, W_x)
    slack = COST_ROUNDING * np.abs(before)

    def falls(rows: np.ndarray, new: np.ndarray, x_new: np.ndarray,
              share: float) -> np.ndarray:
        """Whether the true cost fell by ``share`` of the predicted fall (0: did not rise)."""
        predicted = model_fall(new - theta[rows], c[rows], d[rows], J[rows], W_theta, W_x)
        fall = before[rows] - step_cost(new, x_new, theta_d[rows], x_d[rows], W_theta, W_x)
        wanted = np.where(predicted > 0, share * predicted, predicted) if share else \
            np.minimum(predicted, 0.0)
        return fall >= wanted - slack[rows]

    B = len(theta)
    mu = np.zeros(B) if damping is None else np.array(damping, dtype=float)
    new = advance(theta, theta_dot)
    kept = np.flatnonzero(mu > 0)
    if len(kept):
        new[kept] = advance(theta[kept], solve(kept, mu[kept]))
    x_new, J_new = kinematics(new)
    everyone = np.arange(B)
    agrees = falls(everyone, new, x_new, MODEL_AGREEMENT)
    if agrees.all() and not len(kept):  # the common case: every step as the model predicted
        return AcceptedSteps(new, x_new, J_new, mu)
    turning = (np.zeros(B, dtype=bool) if previous is None else
               (theta_dot * previous).sum(axis=1) < 0.0)
    turning[kept] = True  # a damped row stays damped while the model fails
    rows = np.flatnonzero(~agrees & turning)
    rising = np.flatnonzero(~agrees & ~turning)
    rising = rising[~falls(rising, new[rising], x_new[rising], 0.0)]
    if len(rows):
        diagonal = W_theta + np.einsum("bki,k,bki->bi", J[rows], W_x, J[rows])
        first = np.zeros(B)
        first[rows] = FIRST_DAMPING * diagonal.mean(axis=1) + np.finfo(float).tiny
        for _ in range(MAX_DAMPINGS):
            mu[rows] = np.maximum(DAMPING_GROWTH * mu[rows], first[rows])
            new[rows] = advance(theta[rows], solve(rows, mu[rows]))
            x_new[rows], J_new[rows] = kinematics(new[rows])
            rows = rows[~falls(rows, new[rows], x_new[rows], MODEL_AGREEMENT)]
            if not len(rows):
                break
        else:  # a step no damping helps: taken undamped, as without the test
            new[rows] = advance(theta[rows], theta_dot[rows])
            x_new[rows], J_new[rows] = kinematics(new[rows])
            mu[rows] = 0.0
    if len(rising):
        search_line(kinematics, advance, theta, theta_dot, theta_d, x_d, W_theta, W_x, lower,
                    upper, new, x_new, J_new, rising, before + slack)
    damped = np.flatnonzero(mu > 0)
    good = damped[falls(damped, new[damped], x_new[damped], GOOD_AGREEMENT)]
    mu[good] /= DAMPING_GROWTH
    diagonal = W_theta + np.einsum("bki,k,bki->bi", J[damped], W_x, J[damped])
    mu[damped[mu[damped] < FIRST_DAMPING * diagonal.mean(axis=1)]] = 0.0
    return AcceptedSteps(new, x_new, J_new, mu)


def search_line(kinematics: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                advance: Callable, theta: np.ndarray, theta_dot: np.ndarray,
                theta_d: np.ndarray, x_d: np.ndarray, W_theta: np.ndarray, W_x: np.ndarray,
                lower: np.ndarray | None, upper: np.ndarray | None, new: np.ndarray,
                x_new: np.ndarray, J_new: np.ndarray, rows: np.ndarray,
                limit: np.ndarray) -> None:
    """The steps of ``rows`` halved until the true step cost is at most ``limit``, in place
    in ``new``, ``x_new``, ``J_new`` (:func:`accept_steps`' backtracking line search).

    Up to :data:`MAX_HALVINGS` times, then the step is taken whole. A joint whose bounds
    exclude 0 (a start outside the limits being brought back, :mod:`.limits`) keeps its
    full step.
    """
    forced = np.zeros(theta_dot.shape, dtype=bool) if lower is None or upper is None else \
        (lower > 0) | (upper < 0)
    scale = 1.0
    for _ in range(MAX_HALVINGS):
        scale *= 0.5
        new[rows] = advance(theta[rows], np.where(forced[rows], theta_dot[rows],
                                                  scale * theta_dot[rows]))
        x_new[rows], J_new[rows] = kinematics(new[rows])
        cost = step_cost(new[rows], x_new[rows], theta_d[rows], x_d[rows], W_theta, W_x)
        rows = rows[cost > limit[rows]]
        if not len(rows):
            return
    new[rows] = advance(theta[rows], theta_dot[rows])
    x_new[rows], J_new[rows] = kinematics(new[rows])


def damped_step(solver: StepSolver, J: np.ndarray, c: np.ndarray, d: np.ndarray,
                W_theta: np.ndarray, W_x: np.ndarray, mu: float, lower: np.ndarray | None = None,
                upper: np.ndarray | None = None) -> np.ndarray:
    """One step QP solved by ``solver`` with ``mu I`` added to P (Eq. 12), array, shape (n,).

    Any backend solves it as the undamped problem with ``W_theta + mu`` as joint weights and
    c scaled by ``W_theta / (W_theta + mu)``, which leaves g unchanged. Arguments as in
    :meth:`.backends.StepSolver.solve`; ``mu`` > 0.
    """
    W_damped = W_theta + mu
    return solver.solve(J, W_theta * c / W_damped, d, W_damped, W_x, lower, upper).theta_dot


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
        |e_i(t)| <= ``tolerance`` * rho_i.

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
        lower = upper = None
        if joint_limits is not None:
            lower, upper = joint_limits.bounds(theta[t - 1])
        try:
            if controller.bounded:
                theta_dot = solver.solve(J, c, d, at_step(W_theta, t), at_step(W_x, t),
                                         lower, upper).theta_dot
            else:
                theta_dot = solver.solve(J, c, d, at_step(W_theta, t), at_step(W_x, t)).theta_dot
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
        W_theta_t, W_x_t = at_step(W_theta, t), at_step(W_x, t)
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
