"""From a learnt task model to the controller's targets with the objects moved (Sec. 3).

The model gives the weights w_i, which signals are kept, and the retrieved trajectories of
every signal. Sec. 3: for each hand, the absolute or the relative description is reproduced,
whichever has the larger weights (the model's ``representations_``). With the object at a new
position p, the desired hand path is then

* relative chosen: x_d(t) = p + o_d(t) + x_rel_d(t), with x_rel_d the retrieved path relative
  to the object and o_d its retrieved motion from where it started (0 for a still object; the
  ball's lift in Sec. 4.3, where the object moves with the hands);
* absolute chosen: x_d(t) = x_abs_d(t) (the retrieved absolute path),

and theta_d(t) is the retrieved joint trajectory, for the robot's joints that carry the name
of a joint signal (the others are held at the middle of their range, at weight 0). The controller weights
are the model's (0 for dropped signals and for the representation not chosen). The
hand-to-hand signals of the ball task (``hands_rel_*``) are implied by the two hands' relative
paths and have no row of their own in the controller.

With time-varying weights W(t) (:mod:`oc_imitation.metric.timevarying`, the paper's Sec. 5)
the controller weighs each joint and hand row by w_i(t) at step t (0 where dropped at t), and
Sec. 3's choice of the description is made at every instant: the object the relative
description is relative to by the mean weight of its coordinates
(:func:`~oc_imitation.metric.timevarying.object_over_time`, as Sec. 3 compares
representations), then absolute or relative for each hand coordinate (Eq. 6 is diagonal, so
each row has its own), by the larger weight then, with its switches smoothed over about one
phase (:func:`~oc_imitation.metric.timevarying.description_shares`). The table's height, say, is
then kept by whichever description holds it while x and y follow the object. The retrieved
posture is then conditioned on where the hand is to go (:func:`conditioned_posture`), so
that the joint and hand targets of Eq. 6 agree where the objects moved.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from ..control.limits import JointLimits
from ..control.reproduce import Desired, TaskWeights
from ..demonstrations.dataset import AXES, HANDS, TASK_OBJECT, Signal
from ..kinematics.robot import Robot
from ..metric.timevarying import WEIGHT_MODES, description_shares, object_over_time
from ..preprocessing.transfer import DROP_THRESHOLD


class Imitation(NamedTuple):
    """A learnt task bundled with the robot that reproduces it.

    Attributes
    ----------
    robot : Robot
        The imitator; its ``end_effectors`` are the frames of ``frames``' values.
    signals : tuple of Signal
        The model's signals, in its column order.
    frames : dict of str to str
        Model end effector -> the robot frame that plays it.
    weight : array, shape (n_signals,)
        w_i of Eq. 5 (reported).
    control_weight : array, shape (n_signals,) or (n_samples, n_signals)
        Weights the controller uses (0 for dropped or not-chosen signals); constant, or one
        row per sample (time-varying weights, as ``TaskWeights`` takes them).
    retrieved : array, shape (n_samples, n_signals)
        Generalised trajectories (Sec. 2.2) of every signal.
    reps : list of Representation
        The absolute/relative choice per hand (Sec. 3).
    object_motion : array, shape (n_samples, n_signals)
        The object's retrieved displacement from its start, in the relative signals' columns
        (:meth:`~oc_imitation.model.TaskModel.retrieve_object_motion`).
    objects : dict of str to array, shape (3,)
        Where each object was in the demonstrations [m], the task's object first.
    dt : float
        Control period [s].
    backend : str
        Solver backend (:func:`~oc_imitation.control.available_backends`).
    weights_over_time : array, shape (n_samples, n_signals) or None
        W(t) of the kept signals (0 for the others) when the controller weighs by the
        time-varying weights; None: the constant weights ``control_weight`` (Eq. 5).
    covariance : array, shape (n_samples, n_signals, n_signals) or None
        Sigma(t), the signals' covariance across the demonstrations
        (:meth:`~oc_imitation.model.TaskModel.retrieve_covariance`), with W(t): the retrieved
        posture is conditioned on the hand target through it; None with constant weights.
    n_demos : int
        Demonstrations the model was learnt from: the retrieved hand targets, medians over
        them, are known to the tracker's resolution / sqrt(n_demos)
        (:func:`conditioned_posture`, W(t) only).
    """

    robot: Robot
    signals: tuple[Signal, ...]
    frames: dict[str, str]
    weight: np.ndarray
    control_weight: np.ndarray
    retrieved: np.ndarray
    reps: list
    object_motion: np.ndarray
    objects: dict[str, np.ndarray]
    dt: float
    backend: str
    weights_over_time: np.ndarray | None = None
    covariance: np.ndarray | None = None
    n_demos: int = 1

    @property
    def names(self) -> list[str]:
        """Signal names, in the model's column order."""
        return [s.name for s in self.signals]

    @property
    def task_object(self) -> str:
        """Name of the task's object (what ``<ee>_rel_<axis>`` signals are relative to)."""
        return next(iter(self.objects))


def imitate(model, robot: Robot, n_samples: int, dt: float, backend: str = "daqp",
            frames: Mapping[str, str] | None = None,
            objects: Mapping[str, object] | None = None,
            weights: str | None = None) -> Imitation:
    """Bundle a fitted :class:`~oc_imitation.model.TaskModel` with a robot for reproduction.

    Parameters
    ----------
    model : TaskModel
        Fitted.
    robot : Robot
        The imitator.
    n_samples : int
        Samples of the retrieved trajectories (steps of a reproduction).
    dt : float
        Control period [s].
    backend : str
        Solver backend.
    frames : mapping of str to str, optional
        Model end effector -> robot frame; by default every robot end effector plays the
        model end effector of the same name.
    objects : mapping of str to array-like (3,), optional
        Where the objects were in the demonstrations [m], the task's object first; by
        default the model's ``objects_``.
    weights : {"constant", "time-varying"}, optional
        What the controller weighs by; by default the model's own ``weights``.
    """
    mode = model.weights if weights is None else weights
    if mode not in WEIGHT_MODES:
        raise ValueError(f"weights must be one of {WEIGHT_MODES}, got {mode!r}")
    frames = {f: f for f in robot.end_effectors} if frames is None else dict(frames)
    missing = [f for f in frames.values() if f not in robot.end_effectors]
    if missing:
        raise ValueError(f"frames {missing} are not end effectors of {robot!r}")
    objects = model.objects_ if objects is None else objects
    return Imitation(robot, tuple(model.signals_), frames,
                     np.asarray(model.weights_, dtype=float),
                     np.asarray(model.controller_weights_, dtype=float),
                     np.asarray(model.retrieve(n_samples), dtype=float),
                     list(model.representations_),
                     np.asarray(model.retrieve_object_motion(n_samples), dtype=float),
                     {name: np.asarray(p, dtype=float).reshape(3) for name, p in objects.items()},
                     float(dt), backend,
                     model.retrieve_weights(n_samples) * model.kept_
                     if mode == "time-varying" else None,
                     model.retrieve_covariance(n_samples) if mode == "time-varying" else None,
                     len(model.loo_scores_))


def chosen(imitation: Imitation, ee: str) -> str:
    """``"relative"`` or ``"absolute"``: the description reproduced for end effector ``ee``
    (Sec. 3's choice where both were recorded, else the one that was)."""
    for rep in imitation.reps:
        if rep.hand == ee:
            return rep.chosen
    absolute = any(s.end_effector == ee and s.relative_to is None for s in imitation.signals)
    return "absolute" if absolute else "relative"


def _chosen_object(imitation: Imitation, sig: Signal) -> str | None:
    """What the chosen relative description of ``sig``'s hand is relative to (Sec. 3 with
    several objects picks one); the signal's own ``relative_to`` for a hand not paired."""
    for rep in imitation.reps:
        if rep.hand == sig.end_effector:
            return rep.object
    return sig.relative_to


def object_positions(imitation: Imitation, position=None) -> dict[str, np.ndarray]:
    """Where the objects are now [m]: the demonstrated places, overridden by ``position``.

    Parameters
    ----------
    position : array-like (3,), mapping of str to array-like (3,), or None
        The task's object's new position, or new positions by object name.
    """
    out = dict(imitation.objects)
    if position is None:
        return out
    if isinstance(position, Mapping):
        unknown = [k for k in position if k not in out]
        if unknown:
            raise KeyError(f"objects {unknown} are not in the model ({', '.join(out)})")
        out.update({k: np.asarray(v, dtype=float).reshape(3) for k, v in position.items()})
    else:
        out[imitation.task_object] = np.asarray(position, dtype=float).reshape(3)
    return out


def desired_at(imitation: Imitation, position=None) -> tuple[Desired, TaskWeights]:
    """Desired trajectories and controller weights with the objects moved.

    Parameters
    ----------
    imitation : Imitation
    position : array-like (3,), mapping of str to array-like (3,), or None
        The task's object's new position [m] (robot base frame), or new positions by object
        name; None: where they were in the demonstrations.

    Returns
    -------
    Desired
        ``theta_d`` (N, n) and ``x_d`` (N, m).
    TaskWeights
        Weights and ranges of the robot's joints and hand rows.
    """
    robot, signals = imitation.robot, imitation.signals
    places = object_positions(imitation, position)
    if imitation.weights_over_time is not None:
        return _desired_over_time(imitation, places)
    N = imitation.retrieved.shape[0]
    theta_d = np.tile(robot.middle(), (N, 1))  # joints no signal names: weight 0
    weight = imitation.control_weight  # (n_signals,), or (N, n_signals) when time-varying
    w_theta = np.zeros(weight.shape[:-1] + (robot.n,))
    rho_theta = robot.upper - robot.lower
    x_d = np.zeros((N, robot.m))
    w_x = np.zeros(weight.shape[:-1] + (robot.m,))
    rho_x = np.ones(robot.m)
    rows = {ee: robot.end_effectors.index(frame) for ee, frame in imitation.frames.items()}
    for col, sig in enumerate(signals):
        if sig.group == "joint" and sig.name in robot.joint_names:
            j = robot.joint_index(sig.name)
            theta_d[:, j] = imitation.retrieved[:, col]
            w_theta[..., j] = weight[..., col]
            rho_theta[j] = sig.range
            continue
        if (sig.end_effector not in rows or sig.group not in ("hand", "relative")
                or sig.relative_to == HANDS):
            continue
        if (sig.relative_to is None) != (chosen(imitation, sig.end_effector) == "absolute"):
            continue  # the description Sec. 3 did not choose for this hand
        if sig.relative_to is not None and sig.relative_to != _chosen_object(imitation, sig):
            continue  # relative to another object than the one chosen
        row = 3 * rows[sig.end_effector] + AXES.index(sig.axis)
        x_d[:, row] = _hand_target(imitation, col, places)
        w_x[..., row] = weight[..., col]
        rho_x[row] = sig.range
    return Desired(theta_d, x_d), TaskWeights(w_theta, w_x, rho_theta, rho_x)


def _hand_target(imitation: Imitation, col: int, places: dict[str, np.ndarray]) -> np.ndarray:
    """Signal ``col``'s retrieved path as a hand position [m] with the objects at ``places``:
    p + o_d(t) + x_rel_d(t) for a relative signal, x_abs_d(t) for an absolute one."""
    sig = imitation.signals[col]
    path = imitation.retrieved[:, col]
    if sig.relative_to is None:
        return path
    obj = imitation.task_object if sig.relative_to == TASK_OBJECT else sig.relative_to
    return path + places[obj][AXES.index(str(sig.axis))] + imitation.object_motion[:, col]


def _desired_over_time(imitation: Imitation,
                       places: dict[str, np.ndarray]) -> tuple[Desired, TaskWeights]:
    """:func:`desired_at` with W(t): per-step weights (N, n) and (N, m), see the module doc."""
    robot, signals = imitation.robot, imitation.signals
    W = np.asarray(imitation.weights_over_time)
    N = W.shape[0]
    controlled = np.where(W >= DROP_THRESHOLD, W, 0.0)  # dropped at t: weight 0 at t
    theta_d = np.tile(robot.middle(), (N, 1))  # joints no signal names: weight 0
    w_theta = np.zeros((N, robot.n))
    rho_theta = robot.upper - robot.lower
    x_d = np.zeros((N, robot.m))
    w_x = np.zeros((N, robot.m))
    rho_x = np.ones(robot.m)
    rows = {ee: robot.end_effectors.index(frame) for ee, frame in imitation.frames.items()}
    # end effector -> description (None: absolute, else what it is relative to) -> axis -> col
    hands: dict[str, dict[str | None, dict[str, int]]] = {}
    for col, sig in enumerate(signals):
        if sig.group == "joint" and sig.name in robot.joint_names:
            j = robot.joint_index(sig.name)
            theta_d[:, j] = imitation.retrieved[:, col]
            w_theta[:, j] = controlled[:, col]
            rho_theta[j] = sig.range
        elif (sig.end_effector in rows and sig.group in ("hand", "relative")
              and sig.relative_to != HANDS):
            hands.setdefault(str(sig.end_effector), {}).setdefault(
                sig.relative_to, {})[str(sig.axis)] = col
    for ee, by_description in hands.items():
        # ties go to the absolute description (Sec. 3), then to the config's order
        kinds = sorted(by_description, key=lambda k: k is not None)
        # the object each instant's relative description is relative to: the largest mean
        # weight over its coordinates (Sec. 3's rule between representations, at each instant)
        objects = [k for k in kinds if k is not None]
        variance = (None if imitation.covariance is None else
                    [np.diagonal(imitation.covariance, axis1=1, axis2=2)[
                        :, list(by_description[o].values())] for o in objects])
        frame = object_over_time([W[:, list(by_description[o].values())] for o in objects],
                                 variance)
        for axis in AXES:
            cols = [by_description[k][axis] for k in kinds if axis in by_description[k]]
            if not cols:
                continue
            row = 3 * rows[ee] + AXES.index(axis)
            # another object's description is not a candidate while it is not the chosen one
            candidate = np.array([np.ones(N, dtype=bool) if k is None else frame == objects.index(k)
                                  for k in kinds if axis in by_description[k]]).T
            share = description_shares(np.where(candidate, W[:, cols], -1.0))
            for k, col in enumerate(cols):
                x_d[:, row] += share[:, k] * _hand_target(imitation, col, places)
                w_x[:, row] += share[:, k] * controlled[:, col]
            rho_x[row] = max(signals[col].range for col in cols)
    if imitation.covariance is not None:  # the rows some description sets, at their resolution
        resolution = np.zeros(robot.m)
        for ee, by_description in hands.items():
            for axes in by_description.values():
                for axis, col in axes.items():
                    row = 3 * rows[ee] + AXES.index(axis)
                    resolution[row] = max(resolution[row], signals[col].resolution)
        described = [int(r) for r in np.flatnonzero(resolution > 0)]
        # the targets are the phases' medians over the demonstrations, each measured to the
        # resolution: known to resolution / sqrt(n_demos) (conditioned_posture's R)
        theta_d = conditioned_posture(imitation, theta_d, x_d, described,
                                      resolution[described] / np.sqrt(imitation.n_demos))
    return Desired(theta_d, x_d), TaskWeights(w_theta, w_x, rho_theta, rho_x)


#: Gauss-Newton steps of :func:`conditioned_posture` at one instant (the hand targets are a few
#: cm from the retrieved posture's hand; the steps stop earlier once they no longer move it).
CONDITION_STEPS = 30
#: Samples solved again at once from the posture before a jump (:func:`conditioned_posture`).
REPAIR_WINDOW = 8
#: Halvings of a Gauss-Newton step that does not lower the posterior's energy.
BACKTRACKS = 8
#: Largest change of a joint in one Gauss-Newton step of :func:`conditioned_posture` [rad].
MAX_STEP = 0.3
#: A Gauss-Newton step moving no joint by more than this has converged [rad] (the steps
#: converge linearly where the hand cannot reach its target: well below the encoders' 5e-3).
TOLERANCE = 1e-8


def conditioned_posture(imitation: Imitation, theta_d: np.ndarray, x_d: np.ndarray,
                        hand_rows: list[int], resolution: np.ndarray) -> np.ndarray:
    r"""The retrieved posture conditioned on where the hand is to go (W(t), Sec. 5).

    The phase means are retrieved signal by signal; with the objects moved, the hand target
    x_d(t) of the chosen description is no longer where the retrieved posture puts the hand,
    and Eq. 6 settles between two targets no posture meets at once: the hand stops a
    fraction of the way (5-10 % of the objects' displacement on pick-place). But the
    demonstrations say how the posture changes when the hand goes elsewhere: a phase's joint
    angles varied between them with the objects, in the joints and the proportions of the
    phase's covariance :math:`\Sigma_\theta(t)`
    (:func:`~oc_imitation.metric.timevarying.phase_covariance`). With the posture
    :math:`\theta \sim \mathcal N(\theta_d, \Sigma_\theta)` within the joint limits and the
    hand at x_d, :math:`x_d = \mathrm{FK}(\theta) + \varepsilon`,
    :math:`\varepsilon \sim \mathcal N(0, R)` with R the uncertainty of the target itself
    (:func:`desired_at` passes the tracker's resolution / sqrt(n_demos): x_d is the phases'
    median over the demonstrations, each sample measured to the resolution; the resolution
    itself, the accuracy of one sample, left the posture up to 13 mm short where the
    demonstrations varied it little and Eq. 6 split the rest), the posture returned at each
    instant is a mode of the posterior (the Gaussian conditioning of GMR, with the robot's
    forward kinematics as the link between posture and hand), the minimum of

    .. math::
        E(\theta) = (\theta - \theta_d)^T \Sigma_\theta^+ (\theta - \theta_d)
        + (x_d - \mathrm{FK}(\theta))^T R^{-1} (x_d - \mathrm{FK}(\theta)),
        \quad \theta_{lower} \le \theta \le \theta_{upper},

    by Gauss-Newton (iterated Kalman) steps

    .. math::
        \theta_{i+1} = \theta_d + \Sigma_\theta H_i^T (H_i \Sigma_\theta H_i^T + R_a)^{+}
        \left(y - h(\theta_i) - H_i (\theta_d - \theta_i)\right),

    where h stacks FK and the joints held at a limit (an exact, noise-free observation of
    each: the Gaussian is conditioned on the limit, so the joints it correlates with take
    their share), R_a is R bordered by zeros. A joint the step takes past a limit is held; a
    held joint whose multiplier (its row of the bracketed solve) pulls it back inside is let
    go, until the set agrees with its step (the KKT conditions of the linearised bounded
    problem). A step moves no joint by more than :data:`MAX_STEP` (a trust region) and is
    halved until it lowers E.

    FK makes the posterior multimodal where the demonstrations varied the posture widely
    (several postures put the hand on the target), and full steps from the prior at each
    instant on its own landed in one mode at t and another at t + 1, or at the limits: on
    pick-place the posture jumped by up to 2.4 rad in one sample (the old clip-and-hold
    steps), which the controller cannot follow. The modes are
    therefore followed in time: every instant is solved from its prior at once, and where
    the posture then changes between two samples by more than the robot's velocity limit
    allows in one control period (v dt, :class:`~oc_imitation.control.limits.JointLimits`;
    no limit: no check), that instant and the next few (:data:`REPAIR_WINDOW`) are solved
    again from the posture before the jump (continuation: the mode the posture is on, as long
    as it exists; where it ends, a fold, the jump is left). The joints that varied
    with the objects take the displacement, a joint the demonstrations kept still keeps its
    angle, and the posture's components that do not move the hand stay as demonstrated; a
    hand direction no varied joint moves stays where it is (R bounds the step). The weights
    W(t) are not changed.

    Parameters
    ----------
    imitation : Imitation
        With :attr:`Imitation.covariance`.
    theta_d : array, shape (N, n)
        Retrieved posture, robot joint order [rad].
    x_d : array, shape (N, m)
        Hand targets of the chosen descriptions [m].
    hand_rows : list of int
        Rows of x_d that some description sets.
    resolution : array, shape (len(hand_rows),)
        The targets' uncertainty [m], the square root of R's diagonal.

    Returns
    -------
    array, shape (N, n)
    """
    robot, signals = imitation.robot, imitation.signals
    cov = np.asarray(imitation.covariance)
    cols = [c for c, s in enumerate(signals) if s.group == "joint" and s.name in robot.joint_names]
    if not cols or not hand_rows:
        return theta_d
    joints = [robot.joint_index(signals[c].name) for c in cols]
    # a target known exactly (zero resolution) as known to a micron: E stays finite
    R = np.diag(np.maximum(np.asarray(resolution, dtype=float), 1e-6) ** 2)
    N = len(theta_d)
    S = np.zeros((N, robot.n, robot.n))
    S[:, np.array(joints)[:, None], np.array(joints)[None, :]] = cov[:, cols][:, :, cols]
    prior = np.asarray(theta_d, dtype=float)
    problem = _Posterior(robot, prior, S, np.linalg.pinv(S, hermitian=True),
                         np.asarray(x_d, dtype=float)[:, hand_rows], list(hand_rows), R)
    # every instant at once (one batched kinematics pass per step), each from its prior
    theta = problem.mode(np.arange(N), prior)
    v_dt = JointLimits(robot.lower, robot.upper, robot.velocity_limit, imitation.dt).v_dt
    t = 1
    while t < N:  # a jump the robot cannot follow at t: the next samples from the posture before
        jumps = np.flatnonzero(np.any(np.abs(np.diff(theta[t - 1:], axis=0)) > v_dt, axis=1))
        if not len(jumps):
            break
        t += int(jumps[0])
        window = np.arange(t, min(t + REPAIR_WINDOW, N))
        theta[window] = problem.mode(window, np.repeat(theta[t - 1:t], len(window), axis=0))
        t += 1  # t continues from t - 1 now, or jumps whatever the start (a fold)
    return theta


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
        """E(theta) of the instants ``idx``, shape (B,), with FK and J at theta."""
        d = theta - self.prior[idx]
        x, J = self.robot.forward_and_jacobian_batch(theta)
        gap = self.goal[idx] - x[:, self.rows]
        return (np.einsum("bi,bij,bj->b", d, self.S_pinv[idx], d)
                + np.einsum("bi,ij,bj->b", gap, R_inv, gap)), x, J[:, self.rows]

    def mode(self, idx: np.ndarray, start: np.ndarray) -> np.ndarray:
        """The modes reached from ``start`` (B, n) at the instants ``idx``, shape (B, n)."""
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
        """The Gauss-Newton step at ``theta`` (B, n) within the joint limits, its active set
        ``held`` (B, n) and the limits they are held at ``limit`` (B, n).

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
