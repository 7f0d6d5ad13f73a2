"""``scene.html`` of ``oc-imitation run TASK``: the four reproductions of ``trajectories.png``
in 3-D (:func:`oc_imitation.scene.write_scene`), each dispatched through the Ruckig smoothing.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence

import numpy as np

from ..scene import dispatched_run, write_scene
from .imitation import AXES, Imitation


def object_motion(imitation: Imitation) -> np.ndarray:
    """The task's object's retrieved displacement from its start, array, shape (N, 3) [m]
    (0 on axes without a relative signal; the ball's lift in Sec. 4.3)."""
    motion = np.zeros((imitation.object_motion.shape[0], 3))
    for a, axis in enumerate(AXES):
        for ee in imitation.robot.end_effectors:
            name = f"{ee}_rel_{axis}"
            if name in imitation.names:
                motion[:, a] = imitation.object_motion[:, imitation.names.index(name)]
                break
    return motion


def write_run_scene(path: str | os.PathLike, imitation: Imitation, positions: Iterable,
                    runs: Sequence[dict], demonstrated: dict, relative: dict) -> None:
    """Write the run's ``scene.html``.

    Parameters
    ----------
    path : path-like
        Where to write it.
    imitation : Imitation
        The learnt task on its robot.
    positions : sequence of array-like (3,)
        The task's object at each reproduction [m].
    runs : sequence of dict
        Per position, ``"theta"``: the controller's joint angles, shape (N, n) [rad].
    demonstrated, relative : dict
        As for :func:`~oc_imitation.plots.trajectories.trajectories_figure`: one
        demonstration's hand path per end effector, in the object's frame where
        ``relative[ee]`` (then transported to each position).
    """
    config, robot = imitation.config, imitation.robot
    name = config.task_object.name
    motion = object_motion(imitation)
    scene_runs = []
    for k, (p, run) in enumerate(zip(positions, runs), 1):
        p = np.asarray(p, dtype=float)
        label = f"{k}: {name} at ({', '.join(f'{1000 * a:.0f}' for a in p)}) mm"
        demo = {ee: np.asarray(d) + (p if relative.get(ee, True) else 0.0)
                for ee, d in demonstrated.items()}
        track = p + motion if np.ptp(motion, axis=0).max() > 0 else p
        scene_runs.append(dispatched_run(label, robot, run["theta"], config.simulator.rate_hz,
                                         {name: track}, demo))
    write_scene(path, robot, scene_runs, title=f"oc-imitation: {config.name}")
