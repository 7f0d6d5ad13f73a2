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
each row has its own), by the larger weight then, with its switches smoothed over three
quarters of a phase (:func:`~oc_imitation.metric.timevarying.description_shares`). The
table's height, say, is then kept by whichever description holds it while x and y follow the
object. The retrieved posture is then conditioned on where the hand is to go
(:func:`.posture.conditioned_posture`), so that the joint and hand targets of Eq. 6 agree where
the objects moved.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ..control.reproduce import Desired, TaskWeights
from ..demonstrations.dataset import TASK_OBJECT, Signal
from ..kinematics.robot import Robot
from ..metric.schedule import WeightMode
from ..metric.timevarying import description_shares, object_over_time
from ..preprocessing.transfer import DROP_THRESHOLD
from .orientation import HOLD_RANGE, HOLD_WEIGHT, held_rows
from .posture import conditioned_posture

if TYPE_CHECKING:
    from ..model import TaskModel

#: Where the objects are now: the task's object's position (3,) [m], positions by object name,
#: or None (where they were in the demonstrations).
Placement = ArrayLike | Mapping[str, ArrayLike] | None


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
        (:func:`.posture.conditioned_posture`, W(t) only).
    hold : tuple of str
        Model end effectors whose orientation rows, seen from their start orientation
        (``Robot.references``), are held at 0 (:mod:`.orientation`, ``--orientation hold``).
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
    hold: tuple[str, ...] = ()

    @property
    def weight_mode(self) -> WeightMode:
        """What the controller weighs by: W(t) when ``weights_over_time`` is given."""
        return WeightMode.CONSTANT if self.weights_over_time is None else WeightMode.OVER_TIME

    @property
    def names(self) -> list[str]:
        """Signal names, in the model's column order."""
        return [s.name for s in self.signals]

    @property
    def task_object(self) -> str:
        """Name of the task's object (what ``<ee>_rel_<axis>`` signals are relative to)."""
        return next(iter(self.objects))


def imitate(model: TaskModel, robot: Robot, n_samples: int, dt: float, backend: str = "daqp",
            frames: Mapping[str, str] | None = None,
            objects: Mapping[str, object] | None = None,
            weights: WeightMode | None = None) -> Imitation:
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
    weights : WeightMode, optional
        What the controller weighs by; by default the model's own
        (:attr:`~oc_imitation.model.TaskModel.weight_mode`).
    """
    over_time = (model.weight_mode if weights is None else weights).over_time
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
                     model.retrieve_weights(n_samples) * model.kept_ if over_time else None,
                     model.retrieve_covariance(n_samples) if over_time else None,
                     len(model.loo_scores_))


def chosen(imitation: Imitation, ee: str) -> str:
    """``"relative"`` or ``"absolute"``.

    The description reproduced for end effector ``ee`` (Sec. 3's choice where both were recorded,
    else the one that was).
    """
    for rep in imitation.reps:
        if rep.hand == ee:
            return rep.chosen
    absolute = any(s.end_effector == ee and s.kind.hand_path and s.relative_to is None
                   for s in imitation.signals)
    return "absolute" if absolute else "relative"


def _chosen_object(imitation: Imitation, sig: Signal) -> str | None:
    """Return what the chosen relative description of ``sig``'s hand is relative to.

    Sec. 3 with several objects picks one; the signal's own ``relative_to`` for a hand not
    paired.
    """
    for rep in imitation.reps:
        if rep.hand == sig.end_effector:
            return rep.object
    return sig.relative_to


def object_positions(imitation: Imitation,
                     position: Placement = None) -> dict[str, np.ndarray]:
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


class _Controlled(NamedTuple):
    """Which controller row each of an imitation's signals sets (its kind says).

    Attributes
    ----------
    joints : dict of int to int
        Signal column -> joint index in q (the joint signals this robot has).
    hands : dict of str to dict of (str or None) to dict of int to int
        Model end effector -> description (None: absolute, else what it is relative to) ->
        row of x -> signal column: the hand paths Sec. 3 chooses between.
    own : dict of int to int
        Row of x -> signal column, for the rows no choice is made on (a kind that is not a
        hand path, e.g. an orientation): the signal sets its row throughout.
    """

    joints: dict[int, int]
    hands: dict[str, dict[str | None, dict[int, int]]]
    own: dict[int, int]


def _controlled(imitation: Imitation) -> _Controlled:
    """Return the rows of theta and x the imitation's signals set (:class:`_Controlled`)."""
    robot = imitation.robot
    joints: dict[int, int] = {}
    hands: dict[str, dict[str | None, dict[int, int]]] = {}
    own: dict[int, int] = {}
    for col, sig in enumerate(imitation.signals):
        joint = sig.kind.joint_name(sig.name)
        row = sig.kind.task_row(sig.parts, robot, imitation.frames)
        if joint is not None and joint in robot.joint_names:
            joints[col] = robot.joint_index(joint)
        elif row is not None and not sig.kind.hand_path:
            own[row] = col
        elif row is not None:
            hands.setdefault(str(sig.end_effector), {}).setdefault(sig.relative_to, {})[row] = col
    return _Controlled(joints, hands, own)


def _joint_targets(imitation: Imitation, joints: dict[int, int],
                   weight: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return theta_d (N, n), the joint weights and the joint ranges rho_theta (n,).

    The weights have ``weight``'s leading shape, then n. Each joint signal's retrieved path,
    weight and range are in its joint's column; the joints no signal names are at the middle of
    their range, at weight 0.
    """
    robot = imitation.robot
    theta_d = np.tile(robot.middle(), (imitation.retrieved.shape[0], 1))
    w_theta = np.zeros(weight.shape[:-1] + (robot.n,))
    rho_theta = robot.upper - robot.lower
    for col, j in joints.items():
        theta_d[:, j] = imitation.retrieved[:, col]
        w_theta[..., j] = weight[..., col]
        rho_theta[j] = imitation.signals[col].range
    return theta_d, w_theta, rho_theta


class _Blend(NamedTuple):
    """The descriptions one row of x follows.

    Attributes
    ----------
    cols : list of int
        Their signal columns.
    share : array, shape (N, len(cols)), or None
        Each one's share of the row at each step (they sum to 1); None: the one column,
        throughout.
    """

    cols: list[int]
    share: np.ndarray | None


def _chosen_rows(imitation: Imitation, controlled: _Controlled) -> dict[int, _Blend]:
    """Sec. 3 with the constant weights.

    Each hand's chosen description (absolute, or relative to the chosen object) sets its rows of x
    throughout.
    """
    out = {}
    for ee, by_description in controlled.hands.items():
        absolute = chosen(imitation, ee) == "absolute"
        for description, by_row in by_description.items():
            if (description is None) != absolute:
                continue  # the description Sec. 3 did not choose for this hand
            for row, col in by_row.items():
                if (description is not None
                        and description != _chosen_object(imitation, imitation.signals[col])):
                    continue  # relative to another object than the one chosen
                out[row] = _Blend([col], None)
    return out


def _shared_rows(imitation: Imitation, controlled: _Controlled,
                 W: np.ndarray) -> dict[int, _Blend]:
    """Sec. 3 at every instant with W(t) (see the module doc).

    Per hand the object its relative description is relative to, then per coordinate the shares of
    the absolute and that relative description, by their weights at t.
    """
    N = W.shape[0]
    out = {}
    for by_description in controlled.hands.values():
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
        for row in sorted({r for by_row in by_description.values() for r in by_row}):
            cols = [by_description[k][row] for k in kinds if row in by_description[k]]
            # another object's description is not a candidate while it is not the chosen one
            candidate = np.array([np.ones(N, dtype=bool) if k is None else frame == objects.index(k)
                                  for k in kinds if row in by_description[k]]).T
            out[row] = _Blend(cols, description_shares(np.where(candidate, W[:, cols], -1.0)))
    return out


def desired_at(imitation: Imitation,
               position: Placement = None) -> tuple[Desired, TaskWeights]:
    """Desired trajectories and controller weights with the objects moved.

    One builder for both weightings: the constant weights of Eq. 5 (``control_weight``, a
    row or one row per sample) with Sec. 3's choice made once, or W(t)
    (``weights_over_time``) with the choice made at every instant; see the module doc.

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
    desired, weights = desired_many(imitation, [position])
    return desired[0], weights


def desired_many(imitation: Imitation,
                 positions: Sequence[Placement]) -> tuple[list[Desired], TaskWeights]:
    """:func:`desired_at` of each of ``positions``; the weights, which do not depend on them, once.

    The rows each signal sets, the joint targets and the weights are built once; per position
    only the hand targets (and, with a covariance, the posture conditioned on them).
    """
    robot, signals = imitation.robot, imitation.signals
    controlled = _controlled(imitation)
    if imitation.weights_over_time is None:
        weight = imitation.control_weight  # (n_signals,), or (N, n_signals)
        rows = _chosen_rows(imitation, controlled)
    else:
        W = np.asarray(imitation.weights_over_time)
        weight = np.where(W >= DROP_THRESHOLD, W, 0.0)  # dropped at t: weight 0 at t
        rows = _shared_rows(imitation, controlled, W)
    rows.update({row: _Blend([col], None) for row, col in controlled.own.items()})
    theta_d, w_theta, rho_theta = _joint_targets(imitation, controlled.joints, weight)
    w_x = np.zeros(weight.shape[:-1] + (robot.m,))
    rho_x = np.ones(robot.m)
    held = held_rows(robot, imitation.frames, imitation.hold)
    for r in held:
        # rows no signal sets: the start orientation, seen from itself
        w_x[..., r], rho_x[r] = HOLD_WEIGHT, HOLD_RANGE
    for row, blend in rows.items():
        for k, col in enumerate(blend.cols):
            if blend.share is None:
                w_x[..., row] = weight[..., col]
            else:
                w_x[:, row] += blend.share[:, k] * weight[:, col]
        rho_x[row] = max(signals[col].range for col in blend.cols)
    condition = None if imitation.covariance is None else _PostureCondition.of(imitation,
                                                                                  controlled)
    out = []
    for position in positions:
        places = object_positions(imitation, position)
        x_d = np.zeros((imitation.retrieved.shape[0], robot.m))  # held rows: 0, as they start
        for row, blend in rows.items():
            for k, col in enumerate(blend.cols):
                target = _hand_target(imitation, col, places)
                if blend.share is None:
                    x_d[:, row] = target
                else:
                    x_d[:, row] += blend.share[:, k] * target
        theta = theta_d.copy()  # each position's own
        if condition is not None:
            theta = conditioned_posture(robot, theta, condition.covariance, x_d,
                                        condition.described, condition.known, imitation.dt)
        out.append(Desired(theta, x_d))
    return out, TaskWeights(w_theta, w_x, rho_theta, rho_x)


def _hand_target(imitation: Imitation, col: int, places: dict[str, np.ndarray]) -> np.ndarray:
    """Return signal ``col``'s retrieved path as a hand position [m] with the objects at ``places``.

    Its kind's :meth:`~oc_imitation.demonstrations.kinds.SignalKind.target`.
    """
    sig = imitation.signals[col]
    obj = imitation.task_object if sig.relative_to == TASK_OBJECT else sig.relative_to
    return sig.kind.target(sig.parts, imitation.retrieved[:, col],
                           None if obj is None else places[obj], imitation.object_motion[:, col])


class _PostureCondition(NamedTuple):
    """What :func:`.posture.conditioned_posture` reads besides theta_d and x_d, per imitation.

    theta_d is conditioned on the hand targets of the rows some description sets
    (``described``), each known to its coarsest resolution (``known`` [m], R's
    standard deviations), under the joints' ``covariance`` (:func:`joint_covariance`).
    """

    covariance: np.ndarray
    described: list[int]
    known: np.ndarray

    @classmethod
    def of(cls, imitation: Imitation, controlled: _Controlled) -> _PostureCondition:
        """Return the condition of ``imitation``'s posture, the same at every object position."""
        signals = imitation.signals
        resolution = np.zeros(imitation.robot.m)
        for by_description in controlled.hands.values():
            for by_row in by_description.values():
                for row, col in by_row.items():
                    resolution[row] = max(resolution[row], signals[col].resolution)
        for row, col in controlled.own.items():
            resolution[row] = signals[col].resolution
        described = [int(r) for r in np.flatnonzero(resolution > 0)]
        # the targets are the phases' medians over the demonstrations, each measured to the
        # resolution: known to resolution / sqrt(n_demos) (conditioned_posture's R)
        return cls(joint_covariance(imitation), described,
                   resolution[described] / np.sqrt(imitation.n_demos))


def joint_covariance(imitation: Imitation) -> np.ndarray:
    r""":math:`\Sigma_\theta(t)` of the robot's joints, array, shape (N, n, n) [rad^2].

    The phases' covariance (:attr:`Imitation.covariance`) of the joint signals this robot has, in
    its joint order; 0 for the joints no signal names.
    """
    robot = imitation.robot
    cov = np.asarray(imitation.covariance)
    S = np.zeros((len(cov), robot.n, robot.n))
    columns = _controlled(imitation).joints
    cols = list(columns)
    if cols:
        joints = np.array(list(columns.values()))
        S[:, joints[:, None], joints[None, :]] = cov[:, cols][:, :, cols]
    return S
