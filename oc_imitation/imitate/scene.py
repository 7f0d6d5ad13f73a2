"""``scene.html`` of a reproduction on a robot: the dispatched trajectory in 3-D.

:func:`write_reproduction_scene` is what ``oc-imitation reproduce`` writes beside
``trajectory.csv``: the robot moving along its dispatched (Ruckig) trajectory, the objects
where they are now (moving with their retrieved motion, like the ball), each hand's desired
path (the generalised demonstration transported to the objects, thin) and its reproduced path
(thick); for an end effector with orientation signals, the tool's axes at
:data:`TOOL_SAMPLES` samples of its reproduced path and of the demonstrations' mean (the
desired pose); see :mod:`oc_imitation.scene`.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pinocchio as pin

from ..demonstrations.dataset import AXES, TASK_OBJECT
from ..kinematics import Robot
from ..scene import ToolAxes, scene_run, write_scene
from ..smoothing import Smoothed
from .imitation import Imitation
from .orientation import learnt_orientations

#: Samples of the task (evenly spaced over the controller's samples) at which a tool's
#: axes are drawn.
TOOL_SAMPLES = 8


def object_track(imitation: Imitation, name: str, position: Any) -> np.ndarray:
    """Place object ``name`` at each step, its start at ``position`` (3,) [m].

    The start plus its retrieved displacement (the ball's lift in Sec. 4.3; 0 for a still
    object and on axes without a signal relative to it), array, shape (N, 3).
    """
    motion = np.zeros((imitation.object_motion.shape[0], 3))
    for col, sig in enumerate(imitation.signals):
        target = imitation.task_object if sig.relative_to == TASK_OBJECT else sig.relative_to
        if target == name and sig.end_effector is not None and sig.axis in AXES:
            motion[:, AXES.index(sig.axis)] = imitation.object_motion[:, col]
    return np.asarray(position, dtype=float) + motion


def tool_axes(robot: Robot, smoothed: Smoothed, imitation: Imitation,
              desired_x: np.ndarray) -> dict[str, ToolAxes]:
    """Place the axes of each tool whose orientation the model learnt at :data:`TOOL_SAMPLES`.

    Parameters
    ----------
    robot : Robot
        The controlled robot, with the learnt orientations among its rows
        (:meth:`~oc_imitation.kinematics.Robot.orientation_rows`).
    smoothed : Smoothed
        The dispatched trajectory: the reproduced frame by forward kinematics where it
        passes each chosen controller sample (:attr:`Smoothed.sample_times`).
    imitation : Imitation
        Its signals say which end effectors have orientation signals.
    desired_x : array, shape (N, robot.m)
        The desired positions [m] and rotation vectors [rad] (the demonstrations' mean,
        retrieved and transported to the objects).

    Returns
    -------
    dict of str to ToolAxes
        ``reproduced_<frame>`` and ``demonstrated_<frame>`` per such end effector.
    """
    frames = [imitation.frames[ee] for ee in sorted(learnt_orientations(imitation.signals))
              if ee in imitation.frames and imitation.frames[ee] in robot.orientations]
    if not frames:
        return {}
    at = np.unique(np.linspace(0, len(desired_x) - 1, TOOL_SAMPLES).round().astype(int))
    rows = np.minimum(np.searchsorted(smoothed.t, smoothed.sample_times[at] - 1e-9),
                      len(smoothed.t) - 1)
    reproduced = [(robot.forward(q), robot.rotation_vectors(q)) for q in smoothed.position[rows]]
    out = {}
    for frame in frames:
        e = robot.end_effectors.index(frame)
        out[f"reproduced_{frame}"] = ToolAxes(
            np.array([x[robot.frame_rows(frame)] for x, _ in reproduced]),
            np.array([pin.exp3(r[e]) for _, r in reproduced]))
        out[f"demonstrated_{frame}"] = ToolAxes(
            desired_x[at, robot.frame_rows(frame)],
            np.array([pin.exp3(v) for v in desired_x[at, robot.orientation_rows(frame)]]))
    return out


def write_reproduction_scene(path: str | os.PathLike, robot: Robot, smoothed: Smoothed,
                             imitation: Imitation, objects: dict, desired_x: np.ndarray,
                             fixed: dict | None = None, title: str = "") -> None:
    """Write ``scene.html`` of one reproduction.

    Parameters
    ----------
    path : path-like
        Where to write it.
    robot : Robot
        The robot that was controlled (e.g. the reduced one of ``reproduce``).
    smoothed : Smoothed
        The dispatched trajectory of ``robot``'s joints.
    imitation : Imitation
        The model on that robot (for the objects' retrieved motion).
    objects : dict of str to array-like (3,)
        Where the objects are now [m].
    desired_x : array, shape (N, robot.m)
        The desired hand paths of the reproduction (``Desired.x_d``) [m], drawn thin.
    fixed : dict of str to float, optional
        URDF joints the controller did not move (locked), at their positions [rad or m].
    title : str
        The page's title.
    """
    tracks = {name: object_track(imitation, name, p) for name, p in objects.items()}
    desired = {ee: desired_x[:, robot.frame_rows(ee)] for ee in robot.end_effectors}
    run = scene_run("reproduction", smoothed, tracks, desired,
                    tool_axes(robot, smoothed, imitation, desired_x))
    write_scene(path, robot, [run], title=title or "oc-imitation: reproduction", fixed=fixed)
