r"""The common control step of B rows in one compiled call (Sec. 2.4).

Most steps of a reproduction are the common case of :func:`.reproduce.run`: Eq. 13's step
(:func:`.lagrange.eq13_step`) lies within the joint-limit bounds (:meth:`.limits.JointLimits.bounds`),
is taken (:meth:`.limits.JointLimits.advance`), and the true cost at the new posture
(its kinematics: :mod:`oc_imitation.kinematics.compiled`) agrees with the linear model of
Eq. 7 (:func:`.steps.accept_steps`). :func:`fused_steps` does all of that for every row in
one call of a Numba kernel compiled from those same functions, so the arithmetic, and the
result, of one reproduction's steps are theirs bit for bit. A row outside the common case
(Eq. 13's step leaves the bounds of a bounded backend, the true cost disagrees with the model,
data the checks refuse) is flagged, and the loop computes its step by the general path: the
backend, the line search, the damping, the errors.

In lockstep (a cost map's cells) the kernel also takes the steps
:class:`.batch_step.LockstepSolves` solves there: Eq. 13 on the data
:func:`.lagrange.check_step` accepts, by a Cholesky factorisation in scratch arrays reused
row after row (P of Eq. 12 is positive definite), a step held by a bound by the box-QP shortcut
of :mod:`.box_qp`, a damped row by the same factorisation of P + mu I. These are the same
solutions as the general lockstep path's up to rounding.

The projection of ``closed-form`` with limits (Eq. 13 clipped into the bounds, no search)
is its common case too. The kernel needs Numba, a robot whose x and J are the compiled chain's
position rows (:attr:`.kinematics.robot.Robot.position_chain`), and an exact backend whose
Eq. 13 is the compiled kernel; otherwise :func:`fused_steps` returns None and every step takes
the general path.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ..kinematics import Robot
from ..kinematics.compiled import _stack, kernels
from .backends import StepSolver
from .box_qp import (
    ACTIVE_SET_UPDATES,
    _cholesky_solve,
    _clip,
    _solve_guess,
    active_set_row,
    box_workspace,
)
from .lagrange import OK, _eq12_sums, check_step, compiled, compiled_eq13, eq13_step
from .limits import JointLimits, StepBounds
from .steps import (
    COST_ROUNDING,
    DAMPING_GROWTH,
    FIRST_DAMPING,
    GOOD_AGREEMENT,
    MAX_DAMPINGS,
    MAX_HALVINGS,
    MODEL_AGREEMENT,
)

#: The backends (name and class) whose step within the bounds is Eq. 13's and whose bounded
#: step is exact: the kernel computes their common step. Any other, or a subclass, takes the
#: general path.
FUSED_BACKENDS = {"closed-form": "ClosedFormSolver", "daqp": "DaqpSolver"}

#: The smallest normal float, added to a first damping so that it is never 0.
TINY = float(np.finfo(float).tiny)

#: Modes of the kernel: no limits (the search's test), the projection of a backend without
#: bounds (no test), a bounded backend (a step outside the bounds goes to the general path).
FREE, PROJECTED, BOUNDED = 0, 1, 2


class FusedSteps(NamedTuple):
    """The steps of :func:`fused_steps`, for the rows where ``ok``.

    ``theta``, ``x``, ``J`` and ``damping`` are those of :class:`.steps.AcceptedSteps` (B
    rows); ``theta_dot`` (B, n) Eq. 13's or the box QP's steps [rad per step], before the
    advance's clip; ``bounds`` their bounds, arrays of shape (B, n) (infinite without
    limits); ``ok`` (B,) bool, the row's step is the common case, the others must take the
    general path.
    """

    theta: np.ndarray
    x: np.ndarray
    J: np.ndarray
    theta_dot: np.ndarray
    bounds: StepBounds
    damping: np.ndarray
    ok: np.ndarray


def _bounds_row(q: np.ndarray, box: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """:meth:`.limits.JointLimits.bounds` of one posture q (n,) into lo, hi.

    ``box`` (3, n) holds the position limits and v dt; comparisons as NumPy's ``maximum``
    and ``minimum`` make them, signed zeros included.
    """
    for i in range(q.shape[0]):
        a, b = box[0, i] - q[i], -box[2, i]
        low = a if a >= b else b
        a, b = box[1, i] - q[i], box[2, i]
        high = a if a <= b else b
        if low > high:  # outside by more than one step's travel: back at full speed
            low = high = -box[2, i] if q[i] > box[1, i] else box[2, i]
        lo[i], hi[i] = low, high


def _advance_row(q: np.ndarray, step: np.ndarray, box: np.ndarray, out: np.ndarray) -> None:
    """:meth:`.limits.JointLimits.advance` of one row into ``out``."""
    for i in range(q.shape[0]):
        lower, upper = box[0, i], box[1, i]
        out[i] = _clip(q[i] + step[i], lower if lower <= q[i] else q[i],
                       upper if upper >= q[i] else q[i])


def _bounded_step(P: np.ndarray, g: np.ndarray, step: np.ndarray,
                  bounds: tuple[np.ndarray, np.ndarray], was: tuple, updates: int,
                  work: tuple) -> bool:
    """Solve the box QP of one row by the shortcut of :class:`.batch_step.LockstepSolves`.

    First guess the bounds Eq. 13's ``step`` crosses, then the previous active set ``was``
    (two boolean arrays); where the KKT test passes (:func:`.box_qp.active_set_row`, in the
    scratch ``work`` of :func:`.box_qp.box_workspace`) the solution is written over ``step``
    and True returned.
    """
    lo, hi = bounds
    for i in range(step.shape[0]):
        work[2][i], work[3][i] = step[i] < lo[i], step[i] > hi[i]
    ok = active_set_row(P, g, work[2], work[3], bounds, updates, work)
    if not ok:
        ok = active_set_row(P, g, was[0], was[1], bounds, updates, work)
    if ok:
        for i in range(step.shape[0]):
            step[i] = work[0][i]
    return ok


def _spd_step(P: np.ndarray, g: np.ndarray, L: np.ndarray, step: np.ndarray) -> bool:
    """Write -P^-1 g into ``step`` (n,) by Cholesky (L (n, n) scratch); whether it is finite.

    P (n, n) symmetric; one that is not positive definite gives a non-finite step.
    """
    n = g.shape[0]
    total = 0.0
    for i in range(n):
        for j in range(i + 1):
            L[i, j] = P[i, j]
        step[i] = g[i]
    _cholesky_solve(L, step, n)
    for i in range(n):
        step[i] = -step[i]
        total += step[i]
    return np.isfinite(total)


def _damped_solve(bounds: tuple, settings: tuple, was: tuple, work: tuple) -> bool:
    """Write the step of Eq. 12 with mu I added to P into ``work[0]``; False: the general path.

    P and g are those :func:`_lockstep_row` left in ``work``; within the bounds of a bounded
    mode (the box-QP shortcut where the step leaves them), as
    :meth:`.batch_step.LockstepSolves.solve` solves it; arguments as :func:`_lockstep_row`'s
    (mu of ``settings`` > 0: P + mu I is positive definite).
    """
    mu, mode, updates = settings[0], settings[2], settings[3]
    step, L, box, P, g, damped = work
    for i in range(g.shape[0]):
        for j in range(g.shape[0]):
            damped[i, j] = P[i, j]
        damped[i, i] += mu
    if not _spd_step(damped, g, L, step):
        return False
    return (mode != BOUNDED or _within(step, bounds[0], bounds[1])
            or _bounded_step(damped, g, step, bounds, was, updates, box))


def _lockstep_row(data: tuple, weights: tuple, bounds: tuple, settings: tuple, was: tuple,
                  work: tuple, theta_dot: np.ndarray) -> bool:
    """Write the step of one row of a lockstep loop into ``work[0]``; False: the general path.

    ``data`` (J (m, n), c (n,), d (m,)) and ``weights`` as :func:`.lagrange.eq13_step` takes
    them, ``bounds`` (lower, upper) (n,) [rad per step], ``settings`` (damping mu of the row,
    Tikhonov damping, mode, box-QP updates), ``was`` the row's last active set, ``work`` the
    scratch arrays (step (n,), L (n, n), :func:`.box_qp.box_workspace`, P (n, n) and g (n,) of
    Eq. 12, P + mu I (n, n)). Eq. 13 on data :func:`.lagrange.check_step` accepts, solved by
    Cholesky; a step held by a bound by the box-QP shortcut (:func:`_bounded_step`), as
    :class:`.batch_step.LockstepSolves` solves them; ``theta_dot`` (n,) receives that step;
    then the projection into the bounds, or the re-solve of a damped row
    (:func:`_damped_solve`).
    """
    J, c, d = data
    W_theta, W_x = weights
    lo, hi = bounds
    mu, damping, mode, updates = settings
    step, L, box = work[0], work[1], work[2]
    if check_step(J, c, d, W_theta, W_x, lo, hi) != OK:
        return False
    P, g = _eq12_sums(J, c, d, W_theta, W_x, damping)
    if not _spd_step(P, g, L, step):
        return False
    if (mode == BOUNDED and not _within(step, lo, hi)
            and not _bounded_step(P, g, step, bounds, was, updates, box)):
        return False
    for i in range(step.shape[0]):
        theta_dot[i] = step[i]
        work[4][i] = g[i]
        for j in range(step.shape[0]):
            work[3][i, j] = P[i, j]
    if mode == PROJECTED:
        for i in range(step.shape[0]):
            step[i] = _clip(step[i], lo[i], hi[i])
    elif mu > 0:
        return _damped_solve(bounds, settings, was, work)
    return True


def _take(q: np.ndarray, step: np.ndarray, chain: tuple, out: tuple) -> None:
    """Advance q (n,) by ``step`` within the limits, with its kinematics, into ``out``.

    ``chain`` is (entries, blocks, world, rotations, box) (:mod:`oc_imitation.kinematics.compiled`
    and the limits' box of :func:`_bounds_row`), ``out`` (theta (n,), x (m,), J (m, n)).
    """
    entries, blocks, world, rotations, box = chain
    _advance_row(q, step, box, out[0])
    _stack(out[0], entries, blocks, world, out[1], out[2], rotations)


def _agrees(row: tuple, weights: tuple, out: tuple, share: float, rounding: float) -> bool:
    """Return whether the step to ``out`` passes the test of :func:`.steps.accept_steps` at ``share``.

    ``row`` is that of :func:`_accept_row`, ``out`` (theta (n,), x (m,), J (m, n)) the step
    taken; ``share`` of a predicted fall (0: the true cost must not rise by more than a
    predicted rise), with the slack ``rounding`` of the cost before the step.
    """
    q, J, c, d, theta_d, x_d = row[:6]
    fall, predicted, before = _falls_row(c, d, J, weights, (q, out[0]), (theta_d, out[1], x_d))
    wanted = share * predicted if predicted > 0 else predicted
    return fall >= wanted - rounding * abs(before)


def _step_cost_row(theta: np.ndarray, x: np.ndarray, theta_d: np.ndarray, x_d: np.ndarray,
                   weights: tuple) -> float:
    """:func:`.steps.step_cost` of one row as loops."""
    W_theta, W_x = weights
    cost = 0.0
    for i in range(theta.shape[0]):
        e = theta[i] - theta_d[i]
        cost += W_theta[i] * e * e
    for k in range(x.shape[0]):
        f = x[k] - x_d[k]
        cost += W_x[k] * f * f
    return 0.5 * cost


def _search_row(row: tuple, weights: tuple, bounds: tuple, limits: tuple, chain: tuple,
                work: tuple, out: tuple) -> None:
    """:func:`.steps.search_line` of one row: halve its step until the true cost does not rise.

    ``limits`` is (the most halvings, the cost's slack ``rounding``); a joint whose bounds
    exclude 0 keeps its full step; the step found is taken into ``out``.
    """
    q, J, c, d, theta_d, x_d, theta_dot = row[:7]
    W_theta, W_x = weights
    lo, hi = bounds
    halvings, rounding = limits
    before = 0.0
    for i in range(c.shape[0]):
        before += W_theta[i] * c[i] * c[i]
    for k in range(d.shape[0]):
        before += W_x[k] * d[k] * d[k]
    before *= 0.5
    limit = before + rounding * abs(before)
    step, scale = work[0], 1.0
    for _ in range(halvings):
        scale *= 0.5
        for i in range(step.shape[0]):
            step[i] = theta_dot[i] if (lo[i] > 0 or hi[i] < 0) else scale * theta_dot[i]
        _take(q, step, chain, out)
        if not _step_cost_row(out[0], out[1], theta_d, x_d, weights) > limit:
            return
    _take(q, theta_dot, chain, out)


def _accept_row(row: tuple, weights: tuple, bounds: tuple, settings: tuple, shares: tuple,
                chain: tuple, work: tuple, out: tuple) -> tuple[bool, float]:
    """:func:`.steps.accept_steps` of one lockstep row whose step the model got wrong.

    ``row`` (theta(t-1), J, c, d, theta_d(t), x_d(t), the undamped step, the previous step, the
    last active set); ``settings`` as :func:`_lockstep_row`'s; ``shares`` (model agreement,
    good agreement, damping growth, first damping, dampings, halvings, rounding); ``out`` the
    step taken (theta, x, J). A step that turns back on the previous one (or a damped row's)
    is damped until the test passes (Levenberg-Marquardt), any other that raises the true cost
    halved (:func:`_search_row`). Returns (taken, the damping handed on); not taken: a damped
    solve left the shortcut, and the row takes the general path.
    """
    q, J, c, d, theta_d, x_d, theta_dot, previous, was = row
    mu, damping, mode, updates = settings
    share, good, growth, first_damping, dampings, halvings, rounding = shares
    back = 0.0  # theta_dot . previous < 0: the step turns back
    for i in range(theta_dot.shape[0]):
        back += theta_dot[i] * previous[i]
    if not (mu > 0 or back < 0.0):
        if not _agrees(row, weights, out, 0.0, rounding):
            _search_row(row, weights, bounds, (halvings, rounding), chain, work, out)
        return True, 0.0
    first = _first_damping_row(J, weights, first_damping) + TINY
    for _ in range(dampings):
        mu = max(growth * mu, first)
        if not _damped_solve(bounds, (mu, damping, mode, updates), was, work):
            return False, 0.0
        _take(q, work[0], chain, out)
        if _agrees(row, weights, out, share, rounding):
            return True, _handed_on(mu, _agrees(row, weights, out, good, rounding), J, weights,
                                    (growth, first_damping))
    _take(q, theta_dot, chain, out)  # no damping helps: the undamped step
    return True, 0.0


def _within(step: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether no entry of ``step`` is outside [lo, hi] (the test of the lockstep solve)."""
    for i in range(step.shape[0]):
        if step[i] < lo[i] or step[i] > hi[i]:
            return False
    return True


def _falls_row(c: np.ndarray, d: np.ndarray, J: np.ndarray, weights: tuple, postures: tuple,
               after: tuple) -> tuple[float, float, float]:
    """:func:`.steps._gains` of one row as loops, and the cost before: (fall, predicted, before).

    ``c`` (n,), ``d`` (m,) and ``J`` (m, n) at theta(t-1); ``postures`` (theta(t-1),
    theta(t)); ``after`` (theta_d(t), x(theta(t)), x_d(t)). The true fall of the step cost
    (:func:`.steps.step_cost`) and the linear model's (:func:`.steps.model_fall`), summed
    row-wise without temporary arrays (they decide the test, they are not results).
    """
    W_theta, W_x = weights
    theta, new = postures
    theta_d, x_new, x_d = after
    before = cost_after = model = 0.0
    for i in range(c.shape[0]):
        e = new[i] - theta_d[i]
        s = c[i] + (new[i] - theta[i])
        before += W_theta[i] * c[i] * c[i]
        cost_after += W_theta[i] * e * e
        model += W_theta[i] * s * s
    for k in range(d.shape[0]):
        f = x_new[k] - x_d[k]
        s = d[k]
        for i in range(c.shape[0]):
            s += J[k, i] * (new[i] - theta[i])
        before += W_x[k] * d[k] * d[k]
        cost_after += W_x[k] * f * f
        model += W_x[k] * s * s
    return 0.5 * (before - cost_after), 0.5 * (before - model), 0.5 * before


def _first_damping_row(J: np.ndarray, weights: tuple, first_damping: float) -> float:
    """:func:`.steps._first_damping` of one row: ``first_damping`` times P's mean diagonal.

    J (m, n) at theta(t-1), P of Eq. 12 without the Tikhonov term.
    """
    W_theta, W_x = weights
    n, diagonal = W_theta.shape[0], 0.0
    for i in range(n):
        s = W_theta[i]
        for k in range(W_x.shape[0]):
            s += J[k, i] * W_x[k] * J[k, i]
        diagonal += s
    return first_damping * diagonal / n


def _handed_on(mu: float, good: bool, J: np.ndarray, weights: tuple, shares: tuple) -> float:
    """Return the damping a damped row that passed hands on (:func:`.steps.accept_steps`).

    Shrunk by the growth factor after a ``good`` step, then dropped to 0 below the first
    damping (:func:`_first_damping_row`, J (m, n) at theta(t-1)); ``shares`` is (growth,
    first damping).
    """
    growth, first_damping = shares
    mu = mu / growth if good else mu
    return 0.0 if mu < _first_damping_row(J, weights, first_damping) else mu


def _fused_rows(state: tuple, targets: tuple, weights: tuple, box: np.ndarray,
                settings: tuple, chain: tuple) -> tuple:
    """Run the kernel of :func:`fused_steps`: (theta, x, J, theta_dot, lower, upper, mu, ok)."""
    q, x, J, mu, was_lower, was_upper, previous = state
    theta_d, x_d = targets
    W_theta, W_x = weights
    damping, mode, shortcut, updates, shares, rounding = settings
    good, growth, first_damping = shares[1], shares[2], shares[3]
    B, n = q.shape
    m = x.shape[1]
    new, x_new, J_new = np.empty((B, n)), np.empty((B, m)), np.empty((B, m, n))
    theta_dot, lower, upper = np.empty((B, n)), np.empty((B, n)), np.empty((B, n))
    mu_new = np.zeros(B)
    ok = np.zeros(B, dtype=np.bool_)
    world = np.zeros((chain[0].shape[0], 15))
    world[0, 0] = world[0, 4] = world[0, 8] = 1.0
    kinematics = (chain[0], chain[1], world, np.empty((chain[1].shape[0], 3, 3)), box)
    c, d = np.empty(n), np.empty(m)
    work = (np.empty(n), np.empty((n, n)), box_workspace(n), np.empty((n, n)), np.empty(n),
            np.empty((n, n)))
    for b in range(B):
        if mu[b] > 0 and not shortcut:  # the backend's damped step: the general path
            continue
        for i in range(n):
            c[i] = q[b, i] - theta_d[b, i]
        for k in range(m):
            d[k] = x[b, k] - x_d[b, k]
        lo, hi = lower[b], upper[b]
        _bounds_row(q[b], box, lo, hi)
        if shortcut:
            if not _lockstep_row((J[b], c, d), weights, (lo, hi), (mu[b], damping, mode, updates),
                                 (was_lower[b], was_upper[b]), work, theta_dot[b]):
                continue
            step = work[0]
        else:
            step, status = eq13_step(J[b], c, d, W_theta, W_x, damping, lo, hi)
            if status > 1 or (status == 1 and mode == BOUNDED):
                continue
            for i in range(n):
                theta_dot[b, i] = step[i]
            if mode == PROJECTED:
                for i in range(n):
                    step[i] = _clip(step[i], lo[i], hi[i])
        out = (new[b], x_new[b], J_new[b])
        _take(q[b], step, kinematics, out)
        if mode == PROJECTED:
            ok[b] = True
            continue
        row = (q[b], J[b], c, d, theta_d[b], x_d[b], theta_dot[b], previous[b],
               (was_lower[b], was_upper[b]))
        if _agrees(row, weights, out, shares[0], rounding):
            ok[b] = True
            if mu[b] > 0:
                mu_new[b] = _handed_on(mu[b], _agrees(row, weights, out, good, rounding), J[b],
                                       weights, (growth, first_damping))
        elif shortcut:  # the test of accept_steps failed: damped or halved here too
            ok[b], mu_new[b] = _accept_row(row, weights, (lo, hi),
                                           (mu[b], damping, mode, updates),
                                           shares + (rounding,), kinematics, work, out)
    return new, x_new, J_new, theta_dot, lower, upper, mu_new, ok


@functools.cache
def _kernel() -> Callable | None:
    """:func:`_fused_rows` compiled by Numba, or None without it."""
    if compiled_eq13() is None or kernels() is None:  # both register what the kernel calls
        return None
    return compiled(_fused_rows, _first_damping_row, _handed_on, _bounds_row, _clip,
                    _advance_row, _within, _bounded_step, _spd_step, _damped_solve,
                    _lockstep_row, _take, _agrees, _step_cost_row, _search_row, _accept_row,
                    _falls_row, eq13_step, check_step, _eq12_sums, active_set_row,
                    box_workspace, _cholesky_solve, _solve_guess)


class FusedStep:
    """The kernel of :func:`fused_steps` bound to one loop's robot, solver and limits.

    Call it with the rows' state before step t (:class:`.reproduce` passes theta(t-1) (B, n),
    x(t-1) (B, m), J (B, m, n), the dampings (B,), the last active set and the last steps),
    the targets theta_d(t), x_d(t) and the weights of step t (n,), (m,); it returns :class:`FusedSteps`.
    """

    def __init__(self, kernel: Callable, chain: tuple, box: np.ndarray, settings: tuple):
        self._kernel, self._chain, self._box, self._settings = kernel, chain, box, settings
        self._no_active: tuple[np.ndarray, np.ndarray] | None = None  # read, never written

    def __call__(self, state: tuple, targets: tuple[np.ndarray, np.ndarray],
                 weights: tuple[np.ndarray, np.ndarray]) -> FusedSteps:
        """Return the common steps of the rows (see the class).

        ``state`` is (theta, x, J, damping, active, previous), active a
        :class:`.limits.StepBounds` or None (no active set: the first guess of the box QP
        alone), previous theta(t-1) - theta(t-2) (B, n) or None before the first step.
        """
        q, x, J, mu, active, previous = state
        if active is not None:
            was = active.lower, active.upper
        elif self._no_active is not None and self._no_active[0].shape == q.shape:
            was = self._no_active  # the kernel only reads the active set
        else:
            was = self._no_active = (np.zeros(q.shape, dtype=bool), np.zeros(q.shape, dtype=bool))
        if previous is None:  # before the first step: no step turns back
            previous = np.zeros(q.shape)
        new, x_new, J_new, theta_dot, lower, upper, mu_new, ok = self._kernel(
            (q, x, J, mu, *was, previous), targets, weights, self._box, self._settings,
            self._chain)
        return FusedSteps(new, x_new, J_new, theta_dot, StepBounds(lower, upper), mu_new, ok)


def fused_steps(robot: Robot, solver: StepSolver, bounded: bool,
                joint_limits: JointLimits | None, lockstep: bool) -> FusedStep | None:
    """Return the fused common step of a loop, or None where it does not apply (the module).

    Parameters
    ----------
    robot : Robot
    solver : StepSolver
        The loop's backend; the kernel applies to one of :data:`FUSED_BACKENDS` whose Eq. 13
        is compiled.
    bounded : bool
        The backend takes the bounds (else with limits the step is projected into them).
    joint_limits : JointLimits or None
        The loop's limits, None without.
    lockstep : bool
        The loop solves its bounded and damped steps as :class:`.batch_step.LockstepSolves`
        does (the box-QP shortcut, P + mu I), which the kernel then does too; else they are
        the backend's (:class:`.batch_step.RowSolves`), and take the general path.
    """
    chain = robot.position_chain
    kernel = _kernel()
    if (kernel is None or chain is None or not solver.compiled
            or FUSED_BACKENDS.get(solver.name) != type(solver).__name__):
        return None
    n = robot.n
    if joint_limits is None:
        box, mode = np.array([np.full(n, -np.inf), np.full(n, np.inf), np.full(n, np.inf)]), FREE
    else:
        box = np.array([joint_limits.lower, joint_limits.upper, joint_limits.v_dt])
        mode = BOUNDED if bounded else PROJECTED
    shares = (MODEL_AGREEMENT, GOOD_AGREEMENT, DAMPING_GROWTH, FIRST_DAMPING, MAX_DAMPINGS,
              MAX_HALVINGS)
    return FusedStep(kernel, (chain.entries, chain.blocks), box,
                     (solver.damping, mode, lockstep, ACTIVE_SET_UPDATES, shares, COST_ROUNDING))
