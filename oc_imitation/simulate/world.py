"""What the robot acts on in the simulation: the table and the task's objects as bodies.

* Each object of the reproduction is a body where the reproduction put it, shaped as the 3-D
  scene draws it (:data:`~oc_imitation.scene.geometry.LOOKS`). An object the task moves (a
  *free* object: the ball) gets a free joint, :data:`OBJECT_MASS` and
  :data:`OBJECT_FRICTION`, and collides with the robot and the table; a carried box
  (:mod:`.carry`) is a free object of its own size, mass and friction. Any other object is
  fixed and does not collide: it is where the hands act (the pan the hand stirs inside), not
  an obstacle.
* The table (:func:`scene_table`): the table the reproduction kept its links above (its
  obstacle named :data:`TABLE`: ``reproduce --table``, a task config's ``[table]``), so that
  the links meet in physics the table the controller avoided. A reproduction that declared
  none gets a fixed box whose top is under the lowest free object, or the lowest object when
  none is free (the objects rest on it, as in the task configs), :data:`TABLE_HALF_SIZE`
  about the objects' mean position in x-y; there is no table when it has no object either.
* The reproduction's other obstacles are fixed boxes and spheres that collide with the robot.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..kinematics.collision import Obstacle
from ..scene.geometry import DEFAULT_LOOK, LOOKS, Look, half_height
from .robot import WORLD_CONAFFINITY, WORLD_CONTYPE

#: Half extents of the table's box (x, y, thickness/2) [m].
TABLE_HALF_SIZE = (0.15, 0.15, 0.01)
#: Mass of a free object [kg] (the paper's light ball; a small cube).
OBJECT_MASS = 0.05
#: MuJoCo friction of free objects and the table (sliding, torsional, rolling).
OBJECT_FRICTION: tuple[float, float, float] = (1.0, 0.005, 0.0001)
#: Name of the table's body.
TABLE = "table"


class WorldObject(NamedTuple):
    """An object of the simulation.

    Attributes
    ----------
    name : str
        The body's name (the object's name in ``reproduction.json``).
    look : Look
        Its shape and size [m].
    position : array, shape (3,)
        Its centre at the start [m], robot base frame.
    free : bool
        Moved by the task (a free body that collides), else fixed and not colliding.
    mass : float
        Of a free object [kg].
    friction : (float, float, float)
        Of a free object (MuJoCo's sliding, torsional, rolling).
    """

    name: str
    look: Look
    position: np.ndarray
    free: bool
    mass: float = OBJECT_MASS
    friction: tuple[float, float, float] = OBJECT_FRICTION


def world_objects(places: Mapping[str, Any], free: Sequence[str] = ()) -> list[WorldObject]:
    """Make the objects at ``places`` (name -> (3,) [m]); those named in ``free`` are free."""
    return [WorldObject(name, LOOKS.get(name, DEFAULT_LOOK), np.asarray(p, dtype=float),
                        name in free) for name, p in places.items()]


def table_top(objects: Sequence[WorldObject]) -> float | None:
    """Height of the table's top [m]: under the lowest free object, else the lowest object.

    The objects the robot moves rest on the table; fixed ones (which do not collide) mark
    places on it. None without objects.
    """
    if not objects:
        return None
    resting = [o for o in objects if o.free] or list(objects)
    return float(min(o.position[2] - half_height(o.look) for o in resting))


class TableBox(NamedTuple):
    """The simulation's table: its top [m], its centre (x, y) [m] and half sides (x, y) [m]."""

    top: float
    centre: tuple[float, float]
    half_size: tuple[float, float]


def scene_table(objects: Sequence[WorldObject],
                obstacles: Sequence[Obstacle] = ()) -> TableBox | None:
    """Return the simulation's table (module docstring), or None.

    Parameters
    ----------
    objects : sequence of WorldObject
        The reproduction's objects (not a carried box, which stands on the table).
    obstacles : sequence of Obstacle
        The reproduction's obstacles; a box named :data:`TABLE` is the table.
    """
    declared = [o for o in obstacles if o.name == TABLE and o.kind == "box"]
    if declared:
        box = declared[0]
        return TableBox(box.center[2] + box.size[2] / 2, (box.center[0], box.center[1]),
                        (box.size[0] / 2, box.size[1] / 2))
    top = table_top(objects)
    if top is None:
        return None
    centre = np.mean([o.position for o in objects], axis=0)
    return TableBox(top, (float(centre[0]), float(centre[1])), TABLE_HALF_SIZE[:2])


def _geom_shape(look: Look) -> tuple[Any, list[float]]:
    import mujoco

    if look.shape == "sphere":
        return mujoco.mjtGeom.mjGEOM_SPHERE, [look.size[0], 0.0, 0.0]
    if look.shape == "cylinder":
        return mujoco.mjtGeom.mjGEOM_CYLINDER, [look.size[0], look.size[1] / 2, 0.0]
    return mujoco.mjtGeom.mjGEOM_BOX, [s / 2 for s in look.size]


def add_world(spec: Any, objects: Sequence[WorldObject], table: TableBox | None,
              obstacles: Sequence[Obstacle] = ()) -> None:
    """Add ``table``, the ``obstacles`` other than the table, and ``objects`` to ``spec``'s world.

    In place: ``spec`` is the simulation's own model under construction.
    """
    import mujoco

    world = spec.worldbody
    collides = {"contype": WORLD_CONTYPE, "conaffinity": WORLD_CONAFFINITY,
                "friction": list(OBJECT_FRICTION)}
    if table is not None:
        body = world.add_body(name=TABLE, pos=[*table.centre, table.top - TABLE_HALF_SIZE[2]])
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[*table.half_size, TABLE_HALF_SIZE[2]],
                      rgba=[0.6, 0.5, 0.4, 1.0], **collides)
    for obstacle in obstacles:
        if obstacle.name == TABLE:
            continue
        grey = (0.5, 0.5, 0.5, 1.0)
        kind, size = _geom_shape(Look(obstacle.kind, obstacle.size, grey))
        body = world.add_body(name=obstacle.name, pos=list(obstacle.center))
        body.add_geom(type=kind, size=size, rgba=list(grey), **collides)
    for obj in objects:
        kind, size = _geom_shape(obj.look)
        body = world.add_body(name=obj.name, pos=list(obj.position))
        if obj.free:
            body.add_freejoint()
            body.add_geom(type=kind, size=size, mass=obj.mass, friction=list(obj.friction),
                          contype=WORLD_CONTYPE, conaffinity=WORLD_CONAFFINITY,
                          rgba=list(obj.look.rgba))
        else:
            body.add_geom(type=kind, size=size, contype=0, conaffinity=0, mass=0.0,
                          rgba=list(obj.look.rgba))
