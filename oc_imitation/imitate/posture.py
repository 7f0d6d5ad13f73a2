r"""The retrieved posture conditioned on where the hands are to go (W(t), Sec. 5).

The Gaussian conditioning of GMR through the robot's forward kinematics, followed in time.

:func:`conditioned_posture` is what :func:`~oc_imitation.imitate.imitation.desired_at` calls
with time-varying weights, so that the joint and hand targets of Eq. 6 agree where the
objects moved.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.interpolate import BPoly

from ..control.limits import JointLimits
from ..kinematics.robot import Robot

#: Gauss-Newton steps of :func:`conditioned_posture` at one instant (the hand targets are a few
#: cm from the retrieved posture's hand; the steps stop earlier once they no longer move it).
CONDITION_STEPS = 30
#: Samples solved again at once from the posture before a jump (:func:`conditioned_posture`).
REPAIR_WINDOW = 8
#: Largest change of the posture's step between two samples where a fold's jump is spread, as
#: a fraction of v dt (:func:`conditioned_posture`): under a jerk limit j = v / dt^2 (full
#: speed within one control step; the smoothing's defaults are lower,
#: :mod:`~oc_imitation.kinematics.limits_file`) a joint's velocity changes by
#: Delta v in no less than 2 sqrt(Delta v / j), so by at most v / 4 within one control period;
#: steps changing faster fall behind the samples' clock (the dispatched stream lags).
FOLD_STEP_CHANGE = 0.25
#: Largest step of the posture where a fold's jump is spread, as a fraction of v dt
#: (:func:`conditioned_posture`): the hand leaves its target there, and the controller's
#: step adds its correction to the posture's, so a spread at v dt itself would leave the
#: controller no margin and the dispatched stream behind its clock.
FOLD_SPEED = 0.5
#: Halvings of a Gauss-Newton step that does not lower the posterior's energy.
BACKTRACKS = 8
#: Largest change of a joint in one Gauss-Newton step of :func:`conditioned_posture` [rad].
MAX_STEP = 0.3
#: A Gauss-Newton step moving no joint by more than this has converged [rad] (the steps
#: converge linearly where the hand cannot reach its target: well below the encoders' 5e-3).
TOLERANCE = 1e-8


def conditioned_posture(robot: Robot, theta_d: np.ndarray, covariance: np.ndarray,
                        x_d: np.ndarray, hand_rows: list[int], resolution: np.ndarray,
                        dt: float) -> np.ndarray:
    r"""Return the retrieved posture conditioned on where the hand is to go (W(t), Sec. 5).

    With the objects moved, the hand target x_d(t) of the chosen description is no longer
    where the retrieved posture puts the hand, and Eq. 6 would settle between two targets no
    posture meets at once. The demonstrations say how the posture changes when the hand goes
    elsewhere: a phase's joint angles varied with the objects in the proportions of its
    covariance :math:`\Sigma_\theta(t)`
    (:func:`~oc_imitation.metric.timevarying.phase_covariance`). With the prior
    :math:`\theta \sim \mathcal N(\theta_d, \Sigma_\theta)` within the joint limits and the
    hand observed at x_d, :math:`x_d = \mathrm{FK}(\theta) + \varepsilon`,
    :math:`\varepsilon \sim \mathcal N(0, R)` (R: the target's own uncertainty, the tracker's
    resolution / sqrt(n_demos) since x_d is a median over the demonstrations), the posture at
    each instant is a mode of the posterior (GMR's Gaussian conditioning, through the forward
    kinematics), the minimum of

    .. math::
        E(\theta) = (\theta - \theta_d)^T \Sigma_\theta^+ (\theta - \theta_d)
        + (x_d - \mathrm{FK}(\theta))^T R^{-1} (x_d - \mathrm{FK}(\theta)),
        \quad \theta_{lower} \le \theta \le \theta_{upper},

    by Gauss-Newton (iterated Kalman) steps

    .. math::
        \theta_{i+1} = \theta_d + \Sigma_\theta H_i^T (H_i \Sigma_\theta H_i^T + R_a)^{+}
        \left(y - h(\theta_i) - H_i (\theta_d - \theta_i)\right),

    where h stacks FK and the joints held at a limit (an exact observation of each, so the
    joints it correlates with take their share) and R_a is R bordered by zeros. The held set
    follows the KKT conditions of the linearised bounded problem; a step moves no joint by
    more than :data:`MAX_STEP` (a trust region) and is halved until it lowers E.

    FK makes the posterior multimodal where the demonstrations varied the posture widely,
    and a mode chosen at each instant alone may jump between samples faster than the robot
    moves. The modes are therefore followed in time: where the posture changes between two
    samples by more than the velocity limit allows in one control period (v dt,
    :class:`~oc_imitation.control.limits.JointLimits`; no limit: no check), that instant and
    the next :data:`REPAIR_WINDOW` are solved again from the posture before the jump
    (continuation). Where the mode ends (a fold), the samples before the jump are replaced by
    a quintic Hermite curve to the posture after it, over the fewest samples that keep each
    step within :data:`FOLD_SPEED` v dt and each change of step within
    :data:`FOLD_STEP_CHANGE` v dt, what the controller and the dispatched stream follow under
    the smoothing's default limits; the hand leaves its target during the spread. The joints
    that varied with the objects take the displacement, a joint the demonstrations kept
    still keeps its angle, and a hand direction no varied joint moves stays where it is (R
    bounds the step). The weights W(t) are not changed.

    Parameters
    ----------
    robot : Robot
    theta_d : array, shape (N, n)
        Retrieved posture, robot joint order [rad].
    covariance : array, shape (N, n, n)
        :math:`\Sigma_\theta(t)`, robot joint order [rad^2] (0 for a joint no demonstration
        varied or no signal names).
    x_d : array, shape (N, m)
        Hand targets of the chosen descriptions [m].
    hand_rows : list of int
        Rows of x_d that some description sets.
    resolution : array, shape (len(hand_rows),)
        The targets' uncertainty [m], the square root of R's diagonal.
    dt : float
        Control period [s] (the jumps the robot cannot follow: v dt).

    Returns
    -------
    array, shape (N, n)
    """
    if not hand_rows or not np.any(covariance):
        return theta_d
    # a target known exactly (zero resolution) as known to a micron: E stays finite
    R = np.diag(np.maximum(np.asarray(resolution, dtype=float), 1e-6) ** 2)
    N = len(theta_d)
    S = np.asarray(covariance, dtype=float)
    prior = np.asarray(theta_d, dtype=float)
    problem = _Posterior(robot, prior, S, np.linalg.pinv(S, hermitian=True),
                         np.asarray(x_d, dtype=float)[:, hand_rows], list(hand_rows), R)
    # every instant at once (one batched kinematics pass per step), each from its prior
    theta = problem.mode(np.arange(N), prior)
    v_dt = JointLimits(robot.lower, robot.upper, robot.velocity_limit, dt).v_dt
    t = 1
    while t < N:  # a jump the robot cannot follow at t: the next samples from the posture before
        jumps = np.flatnonzero(np.any(np.abs(np.diff(theta[t - 1:], axis=0)) > v_dt, axis=1))
        if not len(jumps):
            break
        t += int(jumps[0])
        window = np.arange(t, min(t + REPAIR_WINDOW, N))
        theta[window] = problem.mode(window, np.repeat(theta[t - 1:t], len(window), axis=0))
        t += 1  # t continues from t - 1 now, or jumps whatever the start (a fold)
    # the folds left, once the samples after each are settled, each with the jumps right after it
    jumped = np.any(np.abs(np.diff(theta, axis=0)) > v_dt, axis=1)
    t = 0
    while np.any(jumped[t:]):
        t += int(np.argmax(jumped[t:]))
        end = t + 1
        while end < N - 1 and jumped[end]:
            end += 1
        moving = np.any(np.diagonal(S[t:end + 1], axis1=1, axis2=2) > 0, axis=0)
        _spread_fold(theta, t, end, v_dt, moving, robot)
        t = end
    return theta


def _spread_fold(theta: np.ndarray, t: int, end: int, v_dt: np.ndarray, moving: np.ndarray,
                 robot: Robot) -> None:
    """Spread the jumps of ``theta`` at the folds over the samples before them, in place.

    Each jump from ``theta[t]`` to ``theta[end]`` (one jump: end = t + 1) is spread over the
    fewest samples before ``end`` that keep the spread's steps within
    :data:`FOLD_SPEED` v dt, the steps into and out of it within v dt, and the change of
    step within :data:`FOLD_STEP_CHANGE` v dt (up to two steps after the spread: the new mode
    moves fast near the fold). The ``moving`` joints go from the posture n samples before,
    with its step, to ``theta[end]``, with the step after it, along a quintic Hermite curve
    (no acceleration at its ends; scipy's ``BPoly.from_derivatives``). The joints no
    demonstration varied there keep their angles.
    A fold too near the start for that (from sample 0 on) ends the curve at a later sample
    instead; with none that keeps every bound, the first that keeps the steps within v dt,
    else the jump stays.
    """
    N, n_joints = theta.shape
    within_v_dt = None
    for last in range(end, N):
        step_after = theta[min(last + 1, N - 1)] - theta[last]
        for n in range(last - t + 1, last + 1):
            a = last - n
            step_before = theta[a] - theta[a - 1] if a else np.zeros(n_joints)
            curve = BPoly.from_derivatives(
                [0, n], [np.array([theta[a], step_before, np.zeros(n_joints)]),
                         np.array([theta[last], step_after, np.zeros(n_joints)])])
            trial = theta.copy()
            trial[a + 1:last, moving] = np.clip(curve(np.arange(1, n)), robot.lower,
                                                robot.upper)[:, moving]
            # with the step into the spread and the two out of it (a mode moves fast near a fold)
            around = trial[max(a - 1, 0):last + 3]
            if np.all(np.abs(np.diff(around, axis=0)) <= v_dt):
                if (np.all(np.abs(np.diff(trial[a:last + 1], axis=0)) <= FOLD_SPEED * v_dt)
                        and np.all(np.abs(np.diff(around, 2, axis=0)) <= FOLD_STEP_CHANGE * v_dt)):
                    theta[:] = trial
                    return
                within_v_dt = trial if within_v_dt is None else within_v_dt
    if within_v_dt is not None:
        theta[:] = within_v_dt


class _Posterior(NamedTuple):
    """The posteriors of :func:`conditioned_posture`, one per instant (arrays by instant)."""

    robot: Robot
    prior: np.ndarray  # (N, n) theta_d
    S: np.ndarray  # (N, n, n) Sigma_theta
    S_pinv: np.ndarray  # (N, n, n)
    goal: np.ndarray  # (N, k) x_d's described rows
    rows: list[int]
    R: np.ndarray  # (k, k)

    def energy(self, idx: np.ndarray, theta: np.ndarray, R_inv: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """E(theta) of the instants ``idx``, shape (B,), with FK's and J's described rows at theta."""
        d = theta - self.prior[idx]
        x, J = self.robot.forward_and_jacobian_batch(theta)
        x, J = x[:, self.rows], J[:, self.rows]
        gap = self.goal[idx] - x
        return (np.einsum("bi,bij,bj->b", d, self.S_pinv[idx], d)
                + np.einsum("bi,ij,bj->b", gap, R_inv, gap)), x, J

    def mode(self, idx: np.ndarray, start: np.ndarray) -> np.ndarray:
        """Return the modes reached from ``start`` (B, n) at the instants ``idx``, shape (B, n)."""
        robot, S, prior = self.robot, self.S[idx], self.prior[idx]
        B, n = start.shape
        # the start within the prior's support (a joint with no variance at its angle there)
        theta = prior + np.einsum("bij,bj->bi", S @ self.S_pinv[idx], start - prior)
        theta = np.clip(theta, robot.lower, robot.upper)
        R_inv = np.linalg.inv(self.R)
        E, x, J = self.energy(idx, theta, R_inv)
        held = np.zeros((B, n), dtype=bool)  # the active set, carried from step to step
        limit = np.zeros((B, n))  # the limit each held joint is held at
        live = np.arange(B)  # the instants still moving
        for _ in range(CONDITION_STEPS):
            th = theta[live]
            step, held[live], limit[live] = self.bounded_step(idx[live], th, x[live], J[live],
                                                              held[live], limit[live])
            # a trust region: FK is far from linear over larger steps, and a long first step
            # from the prior lands in a far mode (or at the limits) as often as in the near one
            alpha = np.minimum(1.0, MAX_STEP / np.maximum(np.abs(step).max(axis=1), 1e-300))
            trial = np.clip(th + alpha[:, None] * step, robot.lower, robot.upper)
            E_trial, x_trial, J_trial = self.energy(idx[live], trial, R_inv)
            worse = E_trial > E[live] * (1 + 1e-12) + 1e-12  # beyond rounding
            for _ in range(BACKTRACKS):  # halve the steps that raised E
                if not worse.any():
                    break
                w = np.flatnonzero(worse)
                alpha[w] *= 0.5
                trial[w] = np.clip(th[w] + alpha[w, None] * step[w], robot.lower, robot.upper)
                E_trial[w], x_trial[w], J_trial[w] = self.energy(idx[live[w]], trial[w], R_inv)
                worse[w] = E_trial[w] > E[live[w]] * (1 + 1e-12) + 1e-12
            keep = ~worse  # no decrease: converged there
            moved = np.where(keep, np.abs(trial - th).max(axis=1), 0.0)
            better = live[keep]
            theta[better], E[better] = trial[keep], E_trial[keep]
            x[better], J[better] = x_trial[keep], J_trial[keep]
            live = live[moved > TOLERANCE]
            if not len(live):
                break
        return theta

    def bounded_step(self, idx: np.ndarray, theta: np.ndarray, x: np.ndarray, J: np.ndarray,
                     held: np.ndarray, limit: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Take the Gauss-Newton step at ``theta`` (B, n) within the joint limits.

        Returns the step, its active set ``held`` (B, n) and the limits they are held at
        ``limit`` (B, n).

        The linearised problem is a Gaussian conditioning with the held joints as noise-free
        observations of their limits; the set is updated until consistent (every joint
        inside or held, every held joint's multiplier pulling it outwards; the primal-dual
        active set method, at most 2 n + 1 rounds), starting from the last step's set. A
        joint with no variance cannot move and is never held.
        """
        robot, S, prior = self.robot, self.S[idx], self.prior[idx]
        k, n = len(self.rows), theta.shape[1]
        gap = self.goal[idx] - x - np.einsum("bij,bj->bi", J, prior - theta)
        movable = np.diagonal(S, axis1=1, axis2=2) > 0
        R_a = np.zeros((k + n, k + n))
        R_a[:k, :k] = self.R
        eye = np.eye(n)
        for _ in range(2 * n + 1):
            if held.any():
                H = np.concatenate([J, held[:, :, None] * eye], axis=1)
                HS = H @ S
                # the row of a joint not held is zero: a 1 on its diagonal leaves its
                # multiplier 0 (its innovation is 0) and the system regular
                M = HS @ H.transpose(0, 2, 1) + R_a
                M[:, k:, k:] += np.eye(n) * ~held[:, None, :]
                innovation = np.concatenate([gap, held * (limit - prior)], axis=1)
                try:
                    nu = np.linalg.solve(M, innovation[..., None])[..., 0]
                except np.linalg.LinAlgError:  # held joints varied only together
                    nu = np.einsum("bij,bj->bi", np.linalg.pinv(M, hermitian=True), innovation)
                pull = nu[:, k:]  # the limits' multipliers, signed
            else:  # R > 0: positive definite
                HS = J @ S
                nu = np.linalg.solve(HS @ J.transpose(0, 2, 1) + self.R, gap[..., None])[..., 0]
                pull = np.zeros_like(theta)
            target = prior + np.einsum("bji,bj->bi", HS, nu)
            release = held & np.where(limit >= robot.upper, pull > 0, pull < 0)
            free = movable & ~held  # past a limit beyond rounding
            over, under = free & (target > robot.upper + 1e-12), free & (target < robot.lower - 1e-12)
            if not (release | over | under).any():
                break
            limit = np.where(over, robot.upper, np.where(under, robot.lower, limit))
            held = (held & ~release) | over | under
        return target - theta, held, limit
