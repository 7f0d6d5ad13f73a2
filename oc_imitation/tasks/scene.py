"""``scene.html`` of ``oc-imitation run TASK``: the four reproductions of ``trajectories.png``
in 3-D (:func:`oc_imitation.scene.write_scene`), each dispatched through the Ruckig smoothing.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence

import numpy as np

from ..demonstrations.dataset import AXES, TASK_OBJECT
from ..imitate import Imitation
from ..scene import dispatched_run, write_scene


def object_track(imitation: Imitation, name: str, position) -> np.ndarray:
    """Where object ``name`` is at each step with its start at ``position`` (3,) [m]: the
    start plus its retrieved displacement (the ball's lift in Sec. 4.3; 0 for a still
    object and on axes without a signal relative to it), array, shape (N, 3)."""
    motion = np.zeros((imitation.object_motion.shape[0], 3))
    for col, sig in enumerate(imitation.signals):
        target = imitation.task_object if sig.relative_to == TASK_OBJECT else sig.relative_to
        if target == name and sig.end_effector is not None and sig.axis in AXES:
            motion[:, AXES.index(sig.axis)] = imitation.object_motion[:, col]
    return np.asarray(position, dtype=float) + motion


def write_run_scene(path: str | os.PathLike, imitation: Imitation, positions: Iterable,
                    runs: Sequence[dict], demonstrated: dict, relative: dict,
                    title: str = "") -> None:
    """Write the run's ``scene.html``.

    Parameters
    ----------
    path : path-like
        Where to write it.
    imitation : Imitation
        The learnt task on its robot.
    positions : iterable of array-like (3,)
        The task's object at each reproduction [m].
    runs : sequence of dict
        Per position, ``"theta"``: the controller's joint angles, shape (N, n) [rad].
    demonstrated, relative : dict
        As for :func:`~oc_imitation.plots.trajectories.trajectories_figure`: one
        demonstration's hand path per end effector, in the object's frame where
        ``relative[ee]`` (then transported to each position).
    title : str
        The page's title (the task's name).
    """
    name = imitation.task_object
    scene_runs = []
    for k, (p, run) in enumerate(zip(positions, runs), 1):
        p = np.asarray(p, dtype=float)
        label = f"{k}: {name} at ({', '.join(f'{1000 * a:.0f}' for a in p)}) mm"
        demo = {ee: np.asarray(d) + (p if relative.get(ee, True) else 0.0)
                for ee, d in demonstrated.items()}
        objects = {other: where for other, where in imitation.objects.items() if other != name}
        objects[name] = object_track(imitation, name, p)
        scene_runs.append(dispatched_run(label, imitation.robot, run["theta"], 1.0 / imitation.dt,
                                         objects, demo))
    write_scene(path, imitation.robot, scene_runs, title=f"oc-imitation: {title}".rstrip(": "))
