"""A box the robot carries from one object to another, held by a suction gripper.

The box stands on the simulation's table at its source's x-y (:func:`start_position`). A robot
hand without fingers (HOAP-2's) carries a box when its end effector holds a suction cup on a
gimbal, as a vacuum gripper's cup on a ball joint: the cup is the hand's own
collision geometry, and its hold is a MuJoCo *connect* equality (a ball-and-socket point
constraint) between the hand's origin and the point of the box where that origin is when the
cup takes hold. The equality is inactive in the compiled model and switched on and off at
run time (``data.eq_active``):

* **The gripper closes and opens with the task's phases.** It closes at the *grasp instant*
  and opens at the *release instant* of the dispatched trajectory: the instants where the
  hand's set point (the forward kinematics of ``trajectory.csv``) passes nearest, in x-y, to
  the object the box stands on (:attr:`Carry.source`), resp. the one it goes to
  (:attr:`Carry.target`), as :func:`oc_imitation.tasks.pick_place.held_instant` finds them on
  the retrieved path. They are the reproduction's own timing (the demonstrations held the
  hand there), not where the box is.
* **It holds only what it touches.** While closed, the cup takes hold once a hand geom is
  within :attr:`Carry.capture` of the box's surface (the cup's seal), where the box is then
  (it is not pulled into place); if the hand never comes that close, nothing is held.
* **Held, the box hangs from the cup**, free to turn about it, so it stays level under
  gravity while the forearm turns; it moves only through the constraint and its contacts.
* **Released, the box is free.** At the release instant the equality is switched off and the
  box, a free body of the configured mass, size and friction, settles on the table under
  gravity and contact.

A point constraint is used rather than a weld (a rigid cup) or MuJoCo's adhesion actuator: a
rigid cup turns the box with the forearm (HOAP-2's forearm turns between the pads), so the
box would be set down on an edge and tip over; adhesion pulls only through
active contacts, and a hand's single sphere-on-face contact lets the box slide and swing
about it while carried.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np


@dataclass(frozen=True)
class Carry:
    """The carried box and its gripper.

    Attributes
    ----------
    hand : str
        The end effector (a model end effector, ``reproduction.json``'s ``end_effectors``
        key) whose frame holds the suction cup.
    source, target : str
        The objects the box is picked from (it stands on it at the start) and put on.
    name : str
        The box's body name.
    size : (float, float, float)
        Its edges along x, y, z [m].
    mass : float
        [kg].
    friction : (float, float, float)
        MuJoCo friction: sliding, torsional, rolling.
    capture : float
        Largest gap [m] between a hand geom and the box at which the closed gripper takes hold.
    """

    hand: str
    source: str
    target: str
    name: str = "cube"
    size: tuple[float, float, float] = (0.02, 0.02, 0.02)
    mass: float = 0.02
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    capture: float = 0.003


class GripEvents(NamedTuple):
    """Where the box started (3,) [m] and what the gripper did [s].

    Closed, took hold (None: never), opened, let go (None: it held nothing then).
    """

    start: np.ndarray
    closed_s: float
    held_s: float | None
    opened_s: float
    released_s: float | None


def start_position(carry: Carry, objects: Mapping[str, np.ndarray], table_top: float
                   ) -> np.ndarray:
    """Where the box's centre starts (3,) [m]: on the table, at ``carry.source``'s x-y.

    The source marks a place on the table (a pad); the box stands on the table's top
    ``table_top`` [m] there, the table the robot's links keep above (:func:`.world.scene_table`).
    """
    x, y = np.asarray(objects[carry.source], dtype=float)[:2]
    return np.array([x, y, table_top + carry.size[2] / 2])


def grip_instants(carry: Carry, t: np.ndarray, hand: np.ndarray,
                  objects: Mapping[str, np.ndarray]) -> tuple[float, float]:
    """Return the grasp and release instants [s] (module docstring).

    Parameters
    ----------
    carry : Carry
    t : array, shape (S,)
        Times [s].
    hand : array, shape (S, 3)
        The hand's set point (forward kinematics of the dispatched trajectory) [m].
    objects : dict of str to array, shape (3,)
        Where the objects are [m].
    """
    def nearest(name: str) -> float:
        gap = np.linalg.norm(hand[:, :2] - np.asarray(objects[name], float)[:2], axis=1)
        return float(t[int(np.argmin(gap))])

    return nearest(carry.source), nearest(carry.target)


def add_suction(spec: Any, carry: Carry, frame: str) -> None:
    """Add the gripper's connect equality between the body ``frame`` and the box, inactive.

    In place: ``spec`` is the simulation's own model under construction; the equality is
    named ``<box>_suction``.
    """
    import mujoco

    spec.add_equality(name=f"{carry.name}_suction", type=mujoco.mjtEq.mjEQ_CONNECT,
                      objtype=mujoco.mjtObj.mjOBJ_BODY, name1=frame, name2=carry.name,
                      active=False, data=[0.0] * 12)


class Suction:
    """The gripper at run time: a point constraint switched on and off in a compiled model.

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The simulation's own (the constraint's anchors are written into ``model``).
    carry : Carry
    frame : str
        The body holding the cup.
    """

    def __init__(self, model: Any, data: Any, carry: Carry, frame: str) -> None:
        self.model, self.data, self.capture = model, data, carry.capture
        self.eq = model.equality(f"{carry.name}_suction").id
        self.hand, self.box = model.body(frame).id, model.body(carry.name).id
        self.hand_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == self.hand]
        self.box_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == self.box]
        self.held_s: float | None = None
        self.released_s: float | None = None

    def _touching(self) -> bool:
        import mujoco

        return any(mujoco.mj_geomDistance(self.model, self.data, h, b, self.capture, None)
                   <= self.capture for h in self.hand_geoms for b in self.box_geoms)

    def _hold_here(self) -> None:
        """Pin the hand's origin to the point of the box where it is now (both anchors)."""
        d = self.data
        rot = d.xmat[self.box].reshape(3, 3)
        on_box = rot.T @ (d.xpos[self.hand] - d.xpos[self.box])
        self.model.eq_data[self.eq, :6] = [0.0, 0.0, 0.0, *on_box]

    def update(self, closed: bool) -> None:
        """Take hold (closed and touching) or let go (opened), at ``data.time``."""
        held = bool(self.data.eq_active[self.eq])
        if closed and not held and self.held_s is None and self._touching():
            self._hold_here()
            self.data.eq_active[self.eq] = 1
            self.held_s = float(self.data.time)
        elif not closed and held:
            self.data.eq_active[self.eq] = 0
            self.released_s = float(self.data.time)
