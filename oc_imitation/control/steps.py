r"""Accepting a control step (Sec. 2.4's controller, tested against the true cost).

Eq. 13 minimises the step's cost with the hand linearised (Eq. 7): a Gauss-Newton step on the
true cost :math:`H(\theta) = \tfrac12 (\theta-\theta^d)^T W^\theta (\theta-\theta^d) + \tfrac12
(x(\theta)-x^d)^T W^x (x(\theta)-x^d)`. Where joints weigh (almost) nothing, P of Eq. 12 is
nearly singular along the arm's self-motion or at a singularity (an arm straight at its elbow
limit, a target beyond the reach), and there the linear model is wrong at the scale of its own
step: the true cost curves by the hand's second-order motion, which Gauss-Newton leaves out,
the step overshoots, the next one comes back, and the arm chatters at period 2 (free joints
reversing at their velocity bound). :func:`accept_steps` therefore tests each step against the true cost. A
step that turns back on the previous one (their dot product < 0, the signature of that chatter)
and whose true fall of the cost is below :data:`MODEL_AGREEMENT` of the fall the linear model
predicted (the gain ratio of a trust-region method) is solved again with a Levenberg-Marquardt
damping :math:`\mu I` added to P, raised until it passes, and the damping is carried to the
next step while the model keeps failing. Any other step that raises the true cost is halved
until it does not (a backtracking line search along it). A step the linear model gets right is
taken whole, unchanged (mu = 0: Eq. 13 or the bounded QP exactly). A damped QP keeps the
bounds.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from .backends import StepSolver
from .lagrange import compiled
from .limits import StepBounds

#: The least share of the linear model's predicted fall (Eq. 7) that the true step cost must
#: fall by for a step that turns back on the previous one to be taken as it is: the gain ratio
#: of a trust-region method, at the textbook 1/4 (Nocedal and Wright, Numerical Optimization,
#: Alg. 4.1). On a quadratic whose true curvature along the step is r times the model's, the
#: ratio is 2 - r, so 1/4 still lets a step overshoot by r = 1.75. A stricter ratio damps more
#: steps, which changes more cells of the paper's cost maps and keeps a stretched arm with
#: free joints further above its cost's minimum (tests/test_singularity.py).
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
    r"""Return the true cost of one step (Eq. 8 without the linearisation of Eq. 7), per row.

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
    return _cost(theta - theta_d, x - x_d, W_theta, W_x)


def _cost(e: np.ndarray, f: np.ndarray, W_theta: np.ndarray, W_x: np.ndarray) -> np.ndarray:
    """:func:`step_cost` of the errors e = theta - theta_d (B, n) and f = x - x_d (B, m)."""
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
    r"""Return the fall of the step cost that the linear model of Eq. 7 predicts, per row.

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
    f = d + (J * np.expand_dims(theta_dot, 1)).sum(axis=-1)  # J theta_dot, for Numba too
    return 0.5 * ((W_theta * (c * c - e * e)).sum(axis=-1)
                  + (W_x * (d * d - f * f)).sum(axis=-1))


def _gains(c: np.ndarray, d: np.ndarray, J: np.ndarray, W_theta: np.ndarray, W_x: np.ndarray,
           step: np.ndarray, e: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the true and the predicted fall of the step cost of B steps, each shape (B,).

    The true fall is :func:`step_cost` at theta(t-1) (errors c, d) less that after the step
    (errors e = theta(t) - theta_d (B, n), f = x(theta(t)) - x_d (B, m)); the predicted one
    :func:`model_fall` of ``step`` = theta(t) - theta(t-1). Written for NumPy and Numba
    alike (:func:`_compiled_gains`): one call for what the test of each step needs.
    """
    return (_cost(c, d, W_theta, W_x) - _cost(e, f, W_theta, W_x),
            model_fall(step, c, d, J, W_theta, W_x))


@functools.cache
def _compiled_gains() -> Callable:
    """:func:`_gains` compiled by Numba (:func:`.lagrange.compiled`)."""
    return compiled(_gains, _cost, model_fall)


class StepProblem(NamedTuple):
    """One control step t of B rows, the data :func:`accept_steps` tests the steps against.

    Attributes
    ----------
    theta, theta_d : array, shape (B, n)
        Postures theta(t-1) and the targets theta_d(t) [rad].
    x, x_d : array, shape (B, m)
        Hand positions x(t-1) and targets x_d(t) [m].
    J : array, shape (B, m, n)
        Jacobians at theta(t-1) (Eq. 7).
    W_theta, W_x : array, shape (n,), (m,)
        Weight diagonals of step t (Eq. 6).
    bounds : StepBounds or None
        The steps' bounds, arrays of shape (B, n) (for the halving's forced joints); None
        without limits.
    """

    theta: np.ndarray
    x: np.ndarray
    J: np.ndarray
    theta_d: np.ndarray
    x_d: np.ndarray
    W_theta: np.ndarray
    W_x: np.ndarray
    bounds: StepBounds | None


class StepModel(NamedTuple):
    """How :func:`accept_steps` computes a trial posture and its kinematics.

    Attributes
    ----------
    kinematics : callable
        Forward kinematics and Jacobians of a (k, n) array of postures, returning
        ``(x, J)`` of shapes (k, m) and (k, m, n).
    advance : callable
        ``advance(theta, step)``: the posture after a step
        (:meth:`.limits.JointLimits.advance`, or a plain sum without limits).
    solve : callable
        ``solve(rows, mu)``, see :data:`DampedSolve`.
    """

    kinematics: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    advance: Callable[[np.ndarray, np.ndarray], np.ndarray]
    solve: DampedSolve


def accept_steps(model: StepModel, problem: StepProblem, theta_dot: np.ndarray,
                 damping: np.ndarray | None = None,
                 previous: np.ndarray | None = None) -> AcceptedSteps:
    r"""Take the steps the true cost agrees with; damp or shorten the others.

    Return the new postures theta(t): each step taken where the linear model predicted it, else
    damped (Levenberg-Marquardt) or shortened until the true cost agrees.

    Eq. 13 (or the bounded QP) is a Gauss-Newton step on the true step cost
    :func:`step_cost`. It is taken unchanged where the true cost falls by at least
    :data:`MODEL_AGREEMENT` of the fall the linear model of Eq. 7 predicts
    (:func:`model_fall`; a shortfall within :data:`COST_ROUNDING` of the cost is rounding),
    the common case. A step short of that which turns back on the row's ``previous`` one
    (the period-2 chatter of the module docstring) is solved again with :math:`P + \mu I`
    (``model.solve``), mu starting at the row's ``damping`` or at :data:`FIRST_DAMPING` times
    the mean diagonal of P and growing by :data:`DAMPING_GROWTH` until the test passes, up to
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
    model : StepModel
        Kinematics, the step's advance and the damped re-solve.
    problem : StepProblem
        The step's postures, targets, weights and bounds.
    theta_dot : array, shape (B, n)
        The undamped steps [rad per step], within the bounds.
    damping : array, shape (B,), optional
        The damping each row's previous step handed on (:attr:`AcceptedSteps.damping`);
        default 0.
    previous : array, shape (B, n), optional
        Each row's previous step theta(t-1) - theta(t-2); None at the first step (no step
        then counts as turning back).
    """
    kinematics, advance, solve = model
    theta, x, J, theta_d, x_d, W_theta, W_x, _ = problem
    c, d = theta - theta_d, x - x_d
    before = _cost(c, d, W_theta, W_x)
    slack = COST_ROUNDING * np.abs(before)
    gains = _compiled_gains()

    def test(fall: np.ndarray, predicted: np.ndarray, slack: np.ndarray,
             share: float) -> np.ndarray:
        """Whether the true cost fell by ``share`` of the predicted fall (0: did not rise)."""
        wanted = np.where(predicted > 0, share * predicted, predicted) if share else \
            np.minimum(predicted, 0.0)
        return fall >= wanted - slack

    def falls(rows: np.ndarray, new: np.ndarray, x_new: np.ndarray,
              share: float) -> np.ndarray:
        """:func:`test` of the steps of ``rows`` to the postures ``new`` (len(rows), n)."""
        fall, predicted = gains(c[rows], d[rows], J[rows], W_theta, W_x, new - theta[rows],
                                new - theta_d[rows], x_new - x_d[rows])
        return test(fall, predicted, slack[rows], share)

    B = len(theta)
    mu = np.zeros(B) if damping is None else np.array(damping, dtype=float)
    new = advance(theta, theta_dot)
    kept = np.flatnonzero(mu > 0)
    if len(kept):
        new[kept] = advance(theta[kept], solve(kept, mu[kept]))
    x_new, J_new = kinematics(new)
    fall, predicted = gains(c, d, J, W_theta, W_x, new - theta, new - theta_d, x_new - x_d)
    agrees = test(fall, predicted, slack, MODEL_AGREEMENT)
    if agrees.all() and not len(kept):  # the common case: every step as the model predicted
        return AcceptedSteps(new, x_new, J_new, mu)
    turning = (np.zeros(B, dtype=bool) if previous is None else
               (theta_dot * previous).sum(axis=1) < 0.0)
    turning[kept] = True  # a damped row stays damped while the model fails
    rows = np.flatnonzero(~agrees & turning)
    rising = np.flatnonzero(~agrees & ~turning)
    rising = rising[~falls(rising, new[rising], x_new[rising], 0.0)]
    if len(rows):
        first = np.zeros(B)
        first[rows] = _first_damping(J[rows], W_theta, W_x) + np.finfo(float).tiny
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
        new, x_new, J_new = search_line(model, problem, theta_dot,
                                        Trial(new, x_new, J_new), rising, before + slack)
    damped = np.flatnonzero(mu > 0)
    good = damped[falls(damped, new[damped], x_new[damped], GOOD_AGREEMENT)]
    mu[good] /= DAMPING_GROWTH
    mu[damped[mu[damped] < _first_damping(J[damped], W_theta, W_x)]] = 0.0
    return AcceptedSteps(new, x_new, J_new, mu)


def _first_damping(J: np.ndarray, W_theta: np.ndarray, W_x: np.ndarray) -> np.ndarray:
    """:data:`FIRST_DAMPING` times the mean diagonal of each row's P (Eq. 12), shape (B,)."""
    diagonal = W_theta + np.einsum("bki,k,bki->bi", J, W_x, J)
    return FIRST_DAMPING * diagonal.mean(axis=1)


class Trial(NamedTuple):
    """Trial postures theta(t) of B rows and their kinematics.

    Attributes
    ----------
    theta : array, shape (B, n)
    x : array, shape (B, m)
    J : array, shape (B, m, n)
    """

    theta: np.ndarray
    x: np.ndarray
    J: np.ndarray


def search_line(model: StepModel, problem: StepProblem, theta_dot: np.ndarray, trial: Trial,
                rows: np.ndarray, limit: np.ndarray) -> Trial:
    """Halve steps until the true cost does not rise (a line search).

    ``trial`` with the steps of ``rows`` halved until the true step cost is at most
    ``limit`` (:func:`accept_steps`' backtracking line search); the other rows unchanged.

    Up to :data:`MAX_HALVINGS` times, then the step is taken whole. A joint whose bounds
    exclude 0 (a start outside the limits being brought back, :mod:`.limits`) keeps its
    full step.

    Parameters
    ----------
    model : StepModel
    problem : StepProblem
        As in :func:`accept_steps`.
    theta_dot : array, shape (B, n)
        The undamped steps [rad per step].
    trial : Trial
        The postures tried so far; not modified.
    rows : array of int
        The rows to search.
    limit : array, shape (B,)
        The largest acceptable true step cost of each row.
    """
    kinematics, advance, _ = model
    theta, bounds = problem.theta, problem.bounds
    new, x_new, J_new = trial.theta.copy(), trial.x.copy(), trial.J.copy()
    forced = np.zeros(theta_dot.shape, dtype=bool) if bounds is None else \
        (bounds.lower > 0) | (bounds.upper < 0)
    scale = 1.0
    for _ in range(MAX_HALVINGS):
        scale *= 0.5
        new[rows] = advance(theta[rows], np.where(forced[rows], theta_dot[rows],
                                                  scale * theta_dot[rows]))
        x_new[rows], J_new[rows] = kinematics(new[rows])
        cost = step_cost(new[rows], x_new[rows], problem.theta_d[rows], problem.x_d[rows],
                         problem.W_theta, problem.W_x)
        rows = rows[cost > limit[rows]]
        if not len(rows):
            return Trial(new, x_new, J_new)
    new[rows] = advance(theta[rows], theta_dot[rows])
    x_new[rows], J_new[rows] = kinematics(new[rows])
    return Trial(new, x_new, J_new)


def damped_step(solver: StepSolver, J: np.ndarray, c: np.ndarray, d: np.ndarray,
                W_theta: np.ndarray, W_x: np.ndarray, mu: float,
                bounds: StepBounds | None = None) -> np.ndarray:
    """One step QP solved by ``solver`` with ``mu I`` added to P (Eq. 12), array, shape (n,).

    Any backend solves it as the undamped problem with ``W_theta + mu`` as joint weights and
    c scaled by ``W_theta / (W_theta + mu)``, which leaves g unchanged. Arguments as in
    :meth:`.backends.StepSolver.solve`, the bounds (n,) as one :class:`.limits.StepBounds`;
    ``mu`` > 0.
    """
    W_damped = W_theta + mu
    lower, upper = (None, None) if bounds is None else bounds
    return solver.solve(J, W_theta * c / W_damped, d, W_damped, W_x, lower, upper).theta_dot
