"""``oc-imitation simulate DIR``: a ``reproduce`` output folder in, its simulation out.

``simulation.json`` and ``simulation.csv`` are written into the folder (``docs/simulate.md``
defines their fields).

The folder's ``reproduction.json`` names the robot, the end effectors' frames, the locked
joints, the objects and the table and obstacles the links were kept out of; its ``trajectory.csv`` gives the set points. Nothing else is read but
the URDF it names and the collision meshes of that URDF's own package (:mod:`.robot`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..exceptions import InputError
from ..export.ros2 import JointTrajectory
from ..fileio import atomic_write_text, json_number, output_dir
from ..imitate.dispatch import LATER_OUTPUTS
from ..kinematics.collision import Obstacle
from ..resources import robot_path
from .carry import Carry, GripEvents
from .run import Scene, Simulation, scene_from
from .world import TABLE

#: The files ``simulate`` writes into the folder.
OUTPUTS = LATER_OUTPUTS
#: How far below its highest point [m] a free object that has left the robot must fall to
#: count as dropped.
DROP_FALL = 0.02


def read_trajectory_csv(path: str | os.PathLike) -> JointTrajectory:
    """``trajectory.csv`` (:func:`~oc_imitation.imitate.dispatch.trajectory_csv`) as arrays.

    Raises
    ------
    InputError
        The file is missing, its header is not ``t, joints, joints_vel, joints_acc``, or a
        value is not a finite number, or times do not increase.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read it ({getattr(exc, 'strerror', None) or exc}); "
                         "give a reproduce output folder") from None
    rows = list(csv.reader(io.StringIO(text)))
    header = rows[0] if rows else []
    n = (len(header) - 1) // 3
    joints = header[1:1 + n]
    expected = ["t", *joints, *(f"{j}_vel" for j in joints), *(f"{j}_acc" for j in joints)]
    if n < 1 or header != expected:
        raise InputError(path, "header is not t, the joints, their _vel and _acc columns")
    try:
        table = np.array(rows[1:], dtype=float)
    except ValueError:
        raise InputError(path, "a value is not a number, or a row has too few columns") from None
    if table.ndim != 2 or table.shape[0] < 1 or table.shape[1] != len(header) \
            or not np.all(np.isfinite(table)):
        raise InputError(path, f"needs rows of {len(header)} finite numbers")
    if np.any(np.diff(table[:, 0]) <= 0):
        raise InputError(path, "times (column t) do not increase")
    return JointTrajectory(tuple(joints), table[:, 0], table[:, 1:1 + n],
                           table[:, 1 + n:1 + 2 * n], table[:, 1 + 2 * n:])


def _urdf(robot: str, folder: Path) -> Path:
    path = Path(robot)
    if path.is_file():
        return path
    shipped = robot_path(robot)
    if shipped.is_file():
        return shipped
    raise InputError(folder / "reproduction.json", f"robot {robot!r}: no such URDF here (the "
                     "folder names it as reproduce was given it); give --robot URDF")


def read_folder(folder: str | os.PathLike, robot: str | os.PathLike | None = None) -> Scene:
    """Read the :class:`~.run.Scene` of a ``reproduce`` output folder.

    Parameters
    ----------
    folder : path-like
    robot : path-like, optional
        The URDF, instead of the one ``reproduction.json`` names.

    Raises
    ------
    InputError
        Not a reproduce output folder (a ``run`` folder has no ``trajectory.csv``: reproduce
        its ``model.npz`` first), or its files are malformed.
    """
    folder = Path(folder)
    info_path = folder / "reproduction.json"
    if not folder.is_dir():
        raise InputError(folder, "is not a folder; give a reproduce output folder")
    if not (folder / "trajectory.csv").is_file():
        hint = (f"; reproduce its model first: oc-imitation reproduce {folder / 'model.npz'} "
                "--robot URDF --simulate" if (folder / "model.npz").is_file() else "")
        raise InputError(folder, f"has no trajectory.csv: give a reproduce output folder{hint}")
    try:
        info = json.loads(info_path.read_text(encoding="utf-8"))
        frames, locked = dict(info["end_effectors"]), dict(info["locked_joints"])
        objects = {k: [float(a) for a in v] for k, v in info["objects"].items()}
        urdf = _urdf(str(info["robot"]) if robot is None else os.fspath(robot), folder)
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise InputError(info_path, f"not a reproduce summary ({type(exc).__name__}: {exc})") from None
    if any(v is None for v in locked.values()) or not all(
            len(p) == 3 and all(map(math.isfinite, p)) for p in objects.values()):
        raise InputError(info_path, "a locked joint or an object has no position")
    moving = tuple(o for o in info.get("moving_objects", []) if o in objects)
    return scene_from(urdf, read_trajectory_csv(folder / "trajectory.csv"), frames, locked,
                      objects, read_obstacles(info.get("obstacles", []), info_path)
                      )._replace(moving=moving)


def read_obstacles(entries: object, path: Path) -> tuple[Obstacle, ...]:
    """Read ``reproduction.json``'s ``obstacles`` (name, shape, center, size; m).

    Raises
    ------
    InputError
        Naming ``path``: an entry is not a box (3 positive sides) or a sphere (1 positive
        radius) with a finite centre.
    """
    items: list[Any] = entries if isinstance(entries, list) else [None]
    out = []
    for k, entry in enumerate(items):
        try:
            kind, name = str(entry["shape"]), str(entry["name"])
            centre = [float(a) for a in entry["center"]]
            size = [float(a) for a in entry["size"]]
        except (TypeError, KeyError, ValueError):
            kind, name, centre, size = "", "", [], []
        if len(size) != {"box": 3, "sphere": 1}.get(kind) or len(centre) != 3 \
                or not all(map(math.isfinite, centre + size)) or min(size) <= 0:
            raise InputError(path, f"obstacles[{k}] is not a box or sphere with a finite centre "
                             "and positive sizes")
        out.append(Obstacle(name, kind, (centre[0], centre[1], centre[2]), tuple(size)))
    return tuple(out)


class ObjectOutcome(NamedTuple):
    """What happened to an object: its rise [m], final displacement (3,) [m], dropped."""

    rise_m: float
    displacement_m: np.ndarray
    dropped: bool


def object_outcome(sim: Simulation, name: str, start: np.ndarray, end_s: float) -> ObjectOutcome:
    """Tell what happened to a free object.

    Its rise (highest minus ``start`` height), final displacement from ``start`` (3,) [m], and
    whether it was dropped: it had touched the robot, and at ``end_s`` (the
    trajectory's end) it is :data:`DROP_FALL` below its highest point so far.
    """
    path = sim.objects[name]
    rise = float(np.max(path[:, 2]) - start[2])
    k = min(int(np.searchsorted(sim.t, end_s)), len(sim.t) - 1)
    touched = any(name in c.bodies and (set(c.bodies) - {name}) <= set(sim.table_links)
                  for c in sim.contacts)
    fallen = float(np.max(path[:k + 1, 2]) - path[k, 2]) > DROP_FALL
    return ObjectOutcome(rise, path[-1] - start, bool(touched and fallen))


def _stats(error: np.ndarray, scale: float, digits: int) -> dict[str, float | None]:
    return {"max": json_number(scale * float(np.max(error)), digits),
            "rms": json_number(scale * float(np.sqrt(np.mean(error ** 2))), digits)}


def carried_dropped(sim: Simulation, carry: Carry, grip: GripEvents,
                    scene_frames: Mapping[str, str]) -> bool:
    """Tell whether the carried box was dropped.

    It was held, and just before the gripper opened it was :data:`DROP_FALL` farther from
    the hand than when the gripper took hold.
    """
    if grip.held_s is None:
        return False
    k = 3 * list(scene_frames).index(carry.hand)
    gap = np.linalg.norm(sim.objects[carry.name] - sim.hands[:, k:k + 3], axis=1)

    def at(s: float) -> int:
        return min(int(np.searchsorted(sim.t, s)), len(sim.t) - 1)

    return bool(gap[max(at(grip.opened_s) - 1, 0)] - gap[at(grip.held_s)] > DROP_FALL)


def carried_summary(sim: Simulation, carry: Carry, grip: GripEvents, scene: Scene) -> dict:
    """Build the ``carried`` entry of ``simulation.json`` for the box of ``carry``.

    When the gripper closed, held, opened and let go [s]; the box's final position and its
    offset (x, y, z) [m] from where it would stand on the target (on the table it stood on at
    the start); ``target_distance_mm``, the
    x-y distance of its centre from the target's; its final speed [m/s].
    """
    path = sim.objects[carry.name]
    target = np.array([*np.asarray(scene.objects[carry.target], float)[:2], grip.start[2]])
    speed = (float(np.linalg.norm(path[-1] - path[-2]) / (sim.t[-1] - sim.t[-2]))
             if len(path) > 1 else 0.0)

    def when(v: float | None) -> float | None:
        return None if v is None else json_number(v, 4)

    return {"source": carry.source, "target": carry.target, "hand": carry.hand,
            "closed_s": when(grip.closed_s), "held_s": when(grip.held_s),
            "opened_s": when(grip.opened_s), "released_s": when(grip.released_s),
            "final_position": [json_number(float(v), 5) for v in path[-1]],
            "target_offset_m": [json_number(float(v), 5) for v in path[-1] - target],
            "target_distance_mm": json_number(1e3 * float(np.linalg.norm(path[-1, :2]
                                                                         - target[:2])), 3),
            "final_speed_m_s": json_number(speed, 5)}


def simulation_summary(sim: Simulation, scene: Scene, free: tuple[str, ...] = (),
                       carry: Carry | None = None) -> dict:
    """Build the ``simulation.json`` object (``docs/simulate.md`` defines each field)."""
    joints = scene.trajectory.joints
    hands = {ee: _stats(np.linalg.norm(sim.hands[:, 3 * k:3 * k + 3]
                                       - sim.hands_ref[:, 3 * k:3 * k + 3], axis=1), 1e3, 3)
             for k, ee in enumerate(scene.frames)}
    ratio = {j: json_number(float(np.max(np.abs(sim.torque[:, k]))) / sim.efforts[j], 4)
             if j in sim.efforts else None for k, j in enumerate(joints)}
    links = set(sim.table_links)
    moved = {name: object_outcome(sim, name, scene.objects[name], float(scene.trajectory.t[-1]))
             for name in free
             if name in sim.objects}
    carried: dict[str, dict] = {}
    if carry is not None and sim.grip is not None:
        grip, path = sim.grip, sim.objects[carry.name]
        carried[carry.name] = carried_summary(sim, carry, grip, scene)
        moved[carry.name] = ObjectOutcome(float(np.max(path[:, 2]) - grip.start[2]),
                                          path[-1] - grip.start,
                                          carried_dropped(sim, carry, grip, scene.frames))
    return {
        "timestep_s": json_number(float(sim.t[1] - sim.t[0]) if len(sim.t) > 1 else 0.0, 6),
        "duration_s": json_number(float(sim.t[-1]), 6),
        "tracking_error_rad": {j: _stats(np.abs(sim.q[:, k] - sim.q_ref[:, k]), 1.0, 6)
                               for k, j in enumerate(joints)},
        "hand_error_mm": hands,
        "effort_peak": {j: json_number(float(np.max(np.abs(sim.torque[:, k]))), 6)
                        for k, j in enumerate(joints)},
        "effort_ratio": ratio,
        "joints_over_effort": [j for j, r in ratio.items() if r is not None and r > 1],
        "contacts": [{"bodies": list(c.bodies), "first_s": json_number(c.first_s, 4),
                      "peak_force_n": json_number(c.peak_force_n, 4)} for c in sim.contacts],
        "links_on_table": sorted({b for c in sim.contacts if TABLE in c.bodies
                                  for b in c.bodies if b in links}),
        "object_lift_m": {name: {"rise": json_number(o.rise_m, 5),
                                 "final_displacement": [json_number(v, 5)
                                                        for v in o.displacement_m]}
                          for name, o in moved.items()},
        "dropped": {name: o.dropped for name, o in moved.items()},
        "carried": carried,
        "meshes_not_loaded": list(sim.dropped_meshes),
    }


def simulation_csv(sim: Simulation, scene: Scene) -> str:
    """Write ``simulation.csv``'s text.

    Columns: ``t``, the simulated joints, each end effector's ``_x/_y/_z`` and each object's
    ``_x/_y/_z`` [s, rad or m, m].
    """
    axes = ("x", "y", "z")
    header = ["t", *scene.trajectory.joints,
              *(f"{ee}_{a}" for ee in scene.frames for a in axes),
              *(f"{o}_{a}" for o in sim.objects for a in axes)]
    table = np.column_stack([sim.t, sim.q, sim.hands, *sim.objects.values()])
    return "\n".join([",".join(header), *(",".join(repr(float(v)) for v in row)
                                          for row in table)]) + "\n"


def write_simulation(folder: str | os.PathLike, sim: Simulation, scene: Scene,
                     summary: dict) -> None:
    """Write ``simulation.json`` and ``simulation.csv`` into ``folder``."""
    out = output_dir(folder)
    atomic_write_text(out / "simulation.json", json.dumps(summary, indent=1) + "\n")
    atomic_write_text(out / "simulation.csv", simulation_csv(sim, scene))
