"""``scene.html`` of ``oc-imitation run TASK``.

The four reproductions of ``trajectories.png`` in 3-D (:func:`oc_imitation.scene.write_scene`),
each dispatched through the Ruckig smoothing.
"""

from __future__ import annotations

import os

import numpy as np

from ..imitate import Imitation
from ..imitate.scene import object_track
from ..scene import dispatched_run, write_scene
from .steps import Demonstrated, Reproductions


def write_run_scene(path: str | os.PathLike, imitation: Imitation, reproductions: Reproductions,
                    demonstrated: Demonstrated, title: str = "") -> None:
    """Write the run's ``scene.html``.

    Parameters
    ----------
    path : path-like
        Where to write it.
    imitation : Imitation
        The learnt task on its robot.
    reproductions : Reproductions
        The task's object at each reproduction [m] and the controller's joint angles there.
    demonstrated : Demonstrated
        As drawn in ``trajectories.png``: one demonstration's hand path per end effector, in
        the object's frame where ``relative[ee]`` (then transported to each position).
    title : str
        The page's title (the task's name).
    """
    name = imitation.task_object
    scene_runs = []
    for k, (p, result) in enumerate(zip(*reproductions), 1):
        p = np.asarray(p, dtype=float)
        label = f"{k}: {name} at ({', '.join(f'{1000 * a:.0f}' for a in p)}) mm"
        demo = {ee: np.asarray(d) + (p if demonstrated.relative.get(ee, True) else 0.0)
                for ee, d in demonstrated.paths.items()}
        objects = {other: where for other, where in imitation.objects.items() if other != name}
        objects[name] = object_track(imitation, name, p)
        scene_runs.append(dispatched_run(label, imitation.robot, result.reproduction.theta,
                                         1.0 / imitation.dt, objects, demo))
    write_scene(path, imitation.robot, scene_runs, title=f"oc-imitation: {title}".rstrip(": "))
