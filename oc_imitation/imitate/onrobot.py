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
from collections.abc import Mapping
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

from ..exceptions import InputError, RobotError
from ..kinematics.robot import (
    Robot,
    chain_joints,
    continuous_joint_limits,
    middle_of_range,
    read_urdf,
    reduced_model,
)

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
          source: str | os.PathLike | None = None) -> Placement:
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
    matched = [s.name for s in signals if s.group == "joint" and s.name in one_dof]
    dropped = [s.name for s in signals
               if (s.group == "joint" and s.name not in matched)
               or (s.group in ("hand", "relative") and s.end_effector is not None
                   and s.end_effector not in used)]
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
