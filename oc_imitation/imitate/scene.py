"""``scene.html`` of a reproduction on a robot: the dispatched trajectory in 3-D.

:func:`write_reproduction_scene` is what ``oc-imitation reproduce`` writes beside
``trajectory.csv``: the robot moving along its dispatched (Ruckig) trajectory, the objects
where they are now (moving with their retrieved motion, like the ball), each hand's desired
path (the generalised demonstration transported to the objects, thin) and its reproduced path
(thick); and the frame axes the signal kinds draw (:meth:`~.kinds.SignalKind.axes`: for an end
effector with orientation signals, the tool's axes) at :data:`TOOL_SAMPLES` samples of its
reproduced path and of the demonstrations' mean (the desired pose); see
:mod:`oc_imitation.scene`.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..demonstrations.dataset import AXES, TASK_OBJECT
from ..demonstrations.kinds import drawn_axes
from ..kinematics import Robot
from ..scene import ToolAxes, scene_run, write_scene
from ..smoothing import Smoothed
from .imitation import Imitation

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
    """Place the frame axes the signal kinds draw at :data:`TOOL_SAMPLES` samples.

    Parameters
    ----------
    robot : Robot
        The controlled robot, with the rows its kinds asked for
        (:func:`~oc_imitation.demonstrations.kinds.equipped`).
    smoothed : Smoothed
        The dispatched trajectory: the reproduced frame by forward kinematics where it
        passes each chosen controller sample (:attr:`Smoothed.sample_times`).
    imitation : Imitation
        Its signals and frames say which kinds draw what.
    desired_x : array, shape (N, robot.m)
        The desired task vector (the demonstrations' mean, retrieved and transported to the
        objects).

    Returns
    -------
    dict of str to ToolAxes
        By name (:func:`~oc_imitation.demonstrations.kinds.drawn_axes`), e.g.
        ``reproduced_<frame>`` and ``demonstrated_<frame>`` of a tool whose orientation the
        model learnt.
    """
    at = np.unique(np.linspace(0, len(desired_x) - 1, TOOL_SAMPLES).round().astype(int))
    rows = np.minimum(np.searchsorted(smoothed.t, smoothed.sample_times[at] - 1e-9),
                      len(smoothed.t) - 1)
    drawn = drawn_axes(robot, imitation.frames, imitation.signals, smoothed.position[rows],
                       desired_x[at])
    return {name: ToolAxes(*axes) for name, axes in drawn.items()}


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
