"""Putting a learnt model on a robot from a URDF.

Putting a learnt model on a robot from a URDF: which frames play its end effectors, which
signals that robot can imitate, which joints it leaves free (Sec. 2, Fig. 2: the embodiment).

* Each model end effector is played by a frame of the robot: the one given, else the frame of
  the same name. An end effector with no frame on this robot, or given none (``NAME=``), is
  dropped with its signals.
* Joint signals are matched to the robot's joints by name; those with no joint of that name
  are dropped, so a model learnt on one robot reproduces on another through its hand and
  relative signals.
* The joints that move the used frames, and the joints a joint signal names, are the
  controller's variables; every other joint of the URDF (fingers, a head, mimic joints) is
  locked at the start posture (:meth:`~oc_imitation.kinematics.Robot.reduced`).
* The start posture: theta_d(0) where a joint signal names the joint, the middle of the
  joint's range elsewhere, each overridable by name.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

from ..exceptions import InputError, InputWarning, RobotError
from ..kinematics.embodiment import differing_joints
from ..kinematics.robot import (
    Robot,
    chain_joints,
    continuous_joint_limits,
    middle_of_range,
    read_urdf,
    reduced_model,
)
from .imitation import Imitation

if TYPE_CHECKING:
    from ..model import TaskModel


class Placement(NamedTuple):
    """A model placed on a robot (:func:`place`).

    Attributes
    ----------
    robot : Robot
        The reduced robot: its joints are the controller's variables, its end effectors the
        used frames.
    frames : dict of str to str
        Model end effector -> the frame that plays it (the dropped ones left out).
    dropped_signals : list of str
        Signals this robot cannot imitate (a joint it lacks, an end effector with no frame).
    locked : dict of str to float
        Joints locked at the start posture [rad or m] (NaN for a joint of more than one
        degree of freedom).
    start : array, shape (robot.n,)
        theta(0) of the reproduction [rad].
    continuous : dict of str to (float, float)
        The controller's joints that the URDF makes continuous, with the limits they are
        held within [rad] (:func:`~oc_imitation.kinematics.robot.bound_continuous_joints`).
    """

    robot: Robot
    frames: dict[str, str]
    dropped_signals: list[str]
    locked: dict[str, float]
    start: np.ndarray
    continuous: dict[str, tuple[float, float]]


def place(model: TaskModel, urdf: str | os.PathLike, frames: Mapping[str, str] | None = None,
          start: Mapping[str, float] | None = None, n_samples: int = 100,
          source: str | os.PathLike | None = None, joint_signals: str = "keep") -> Placement:
    """Put a fitted :class:`~oc_imitation.model.TaskModel` on the robot of ``urdf``.

    Parameters
    ----------
    model : TaskModel
        Fitted (or loaded).
    urdf : path-like
        The robot's URDF (``package://`` mesh paths need not resolve).
    frames : mapping of str to str, optional
        Model end effector -> frame of this robot; unnamed ones default to the frame of the
        same name.
    start : mapping of str to float, optional
        Start angle [rad] by joint name, any joint of the URDF.
    n_samples : int
        Samples of the retrieval whose first one gives theta_d(0).
    source : path-like, optional
        The model's file, for messages.
    joint_signals : str
        Which of the joint signals this robot has to apply (:func:`chosen_joint_signals`):
        ``"keep"``, ``"drop"`` or joint-signal names separated by commas.

    Raises
    ------
    InputError
        An end effector that the model lacks, a frame or a start joint the URDF lacks, or no
        end effector of the model left on this robot.
    """
    frames, start = dict(frames or {}), dict(start or {})
    model_ees = list(model.end_effectors_)
    if not model_ees:
        raise InputError(source, "the model has no hand or relative signals (named "
                         "<end effector>_<axis>, group hand or relative in signals.toml): "
                         "nothing says which frame of the robot is to imitate it")
    pin_model = read_urdf(urdf)
    unknown = [ee for ee in frames if ee not in model_ees]
    if unknown:
        raise InputError("--end-effector", f"{', '.join(unknown)} is not an end effector of the "
                         f"model ({', '.join(model_ees) or 'it has none'})")
    all_frames = sorted({f.name for f in pin_model.frames if f.name != "universe"})
    for ee, frame in frames.items():
        if frame and not pin_model.existFrame(frame):
            raise RobotError(urdf, f"no frame named {frame!r} (for {ee}); frames are: "
                             f"{', '.join(all_frames)}")
    # an end effector given no frame (NAME=) is dropped like one this robot has no frame for
    used = {ee: frames.get(ee, ee) for ee in model_ees
            if frames.get(ee, ee) and pin_model.existFrame(frames.get(ee, ee))}
    shared = sorted({f for f in used.values() if list(used.values()).count(f) > 1})
    if shared:
        raise InputError("--end-effector", "; ".join(
            f"{' and '.join(ee for ee, f in used.items() if f == frame)} would share frame "
            f"{frame!r}; give each its own --end-effector NAME=FRAME" for frame in shared))
    if not used:
        raise RobotError(urdf, f"none of the model's end effectors ({', '.join(model_ees)}) is a "
                         "frame of this robot; give --end-effector NAME=FRAME")
    still = [f"{frame!r} (for {ee})" for ee, frame in used.items()
             if not chain_joints(pin_model, frame)]
    if still:
        raise RobotError(urdf, f"no joint moves frame {', '.join(still)}: it is fixed to the "
                         "robot's base; give --end-effector NAME=FRAME with a frame an arm moves")
    names = [pin_model.names[j] for j in range(1, pin_model.njoints)]
    joint = {n: pin_model.joints[pin_model.getJointId(n)] for n in names}
    one_dof = [n for n in names if joint[n].nq == 1]  # revolute and prismatic
    bad = [j for j in start if j not in names]
    if bad:
        raise InputError("--start", f"{', '.join(bad)}: no such joint in {os.fspath(urdf)} "
                         f"(joints: {', '.join(names)})")
    bad = [j for j in start if j not in one_dof]
    if bad:
        raise InputError("--start", f"{', '.join(bad)}: not a revolute or prismatic joint")
    signals = model.signals_
    matched = chosen_joint_signals(
        model, pin_model, [s.name for s in signals if s.kind.joint_name(s.name) in one_dof],
        joint_signals, os.fspath(urdf))
    dropped = [s.name for s in signals
               if (s.kind.joint_name(s.name) is not None and s.name not in matched)
               or (s.end_effector is not None and s.end_effector not in used)]
    lower, upper = pin_model.lowerPositionLimit, pin_model.upperPositionLimit
    q0 = middle_of_range(lower, upper, pin.neutral(pin_model))  # the full model's (nq,)
    if matched:
        first = model.retrieve(n_samples)[0]
        for name in matched:
            q0[joint[name].idx_q] = first[[s.name for s in signals].index(name)]
    q0 = np.clip(q0, lower, upper)
    for name, value in start.items():
        q0[joint[name].idx_q] = float(value)
    keep = set(matched).union(*(chain_joints(pin_model, f) for f in used.values()))
    # locked first, so that a wheel or another joint Robot cannot hold may be locked away
    robot = Robot(reduced_model(pin_model, sorted(keep), q0), tuple(used.values()),
                  source=os.fspath(urdf))
    locked = {name: float(q0[joint[name].idx_q]) if joint[name].nq == 1 else float("nan")
              for name in names if name not in keep}
    q = np.array([q0[joint[n].idx_q] for n in robot.joint_names])
    continuous = {name: limits for name, limits in continuous_joint_limits(urdf).items()
                  if name in robot.joint_names}
    return Placement(robot, used, dropped, locked, q, continuous)


def chosen_joint_signals(model: TaskModel, pin_model: pin.Model, matched: list[str], choice: str,
                         urdf: str) -> list[str]:
    """Return the joint signals to apply, of those whose joint this robot has (``matched``).

    ``choice`` is ``"keep"`` (all), ``"drop"`` (none: the hands and relative signals only) or
    joint-signal names separated by commas. Where the model records the robot it was learnt
    on (``model.robot_``) and a kept joint's geometry differs here
    (:func:`~oc_imitation.kinematics.embodiment.differing_joints`), one
    :class:`~oc_imitation.exceptions.InputWarning` says so.

    Raises
    ------
    InputError
        A name in ``choice`` that is not a joint signal of the model.
    """
    if choice == "drop":
        return []
    if choice != "keep":
        names = [n.strip() for n in choice.split(",") if n.strip()]
        joint_signals = [s.name for s in model.signals_ if s.kind.joint_name(s.name) is not None]
        unknown = [n for n in names if n not in joint_signals]
        if unknown or not names:
            raise InputError("--joint-signals", f"{', '.join(unknown) or choice!r}: expected "
                             f"keep, drop or joint signals of the model "
                             f"({', '.join(joint_signals) or 'it has none'})")
        matched = [n for n in matched if n in names]
    differing = differing_joints(getattr(model, "robot_", {}), pin_model, matched)
    if differing:
        learnt_on = model.robot_.get("name") or "the robot it was learnt on"
        warnings.warn(InputWarning(
            f"{urdf}: joint(s) {', '.join(differing)} share their names with {learnt_on}'s, "
            f"not their geometry: the model's joint signals are applied by name (give "
            f"--joint-signals drop to reproduce through the hand and relative signals only)"),
            stacklevel=2)
    return matched


def unplaced(imitation: Imitation, dropped: Sequence[str]) -> Imitation:
    """``imitation`` without the ``dropped`` signals.

    Their controller weights (constant and W(t)) set to 0, so that a joint signal dropped by
    choice is not applied by name.
    """
    cols = [k for k, s in enumerate(imitation.signals) if s.name in dropped]
    if not cols:
        return imitation
    weight = np.array(imitation.control_weight, dtype=float)
    weight[..., cols] = 0.0
    over_time = imitation.weights_over_time
    if over_time is not None:
        over_time = np.array(over_time, dtype=float)
        over_time[..., cols] = 0.0
    return imitation._replace(control_weight=weight, weights_over_time=over_time)
