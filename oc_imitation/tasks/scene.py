"""``scene.html`` of ``oc-imitation run TASK``: the four reproductions of ``trajectories.png``
in 3-D (:func:`oc_imitation.scene.write_scene`), each dispatched through the Ruckig smoothing.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence

import numpy as np

from ..imitate import Imitation
from ..imitate.scene import object_track
from ..scene import dispatched_run, write_scene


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
