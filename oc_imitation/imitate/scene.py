"""``scene.html`` of a reproduction on a robot: the dispatched trajectory in 3-D.

:func:`write_reproduction_scene` is what ``oc-imitation reproduce`` writes beside
``trajectory.csv``: the robot moving along its dispatched (Ruckig) trajectory, the objects
where they are now (moving with their retrieved motion, like the ball), each hand's desired
path (the generalised demonstration transported to the objects, thin) and its reproduced path
(thick); see :mod:`oc_imitation.scene`.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..demonstrations.dataset import AXES, TASK_OBJECT
from ..kinematics import Robot
from ..scene import scene_run, write_scene
from ..smoothing import Smoothed
from .imitation import Imitation


def object_track(imitation: Imitation, name: str, position: Any) -> np.ndarray:
    """Where object ``name`` is at each step with its start at ``position`` (3,) [m]: the
    start plus its retrieved displacement (the ball's lift in Sec. 4.3; 0 for a still
    object and on axes without a signal relative to it), array, shape (N, 3)."""
    motion = np.zeros((imitation.object_motion.shape[0], 3))
    for col, sig in enumerate(imitation.signals):
        target = imitation.task_object if sig.relative_to == TASK_OBJECT else sig.relative_to
        if target == name and sig.end_effector is not None and sig.axis in AXES:
            motion[:, AXES.index(sig.axis)] = imitation.object_motion[:, col]
    return np.asarray(position, dtype=float) + motion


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
    run = scene_run("reproduction", smoothed, tracks, desired)
    write_scene(path, robot, [run], title=title or "oc-imitation: reproduction", fixed=fixed)
