"""Plausibility of where ``reproduce`` is told the objects are, before any work.

A position given in millimetres instead of metres is a place a thousand times beyond any arm:
the controller would only report "NOT feasible" and a hand error of hundreds of metres. An
object farther from the robot's base than :data:`REACH_FACTOR` times the robot's longest
chain (:func:`chain_reach`, an upper bound of how far any of its frames gets) is refused,
with a reminder that positions are in metres.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from ..exceptions import InputError

#: How many times the robot's reach an object may be from its base.
REACH_FACTOR = 3.0


def chain_reach(model: pin.Model) -> float:
    """Return the longest chain of ``model`` [m].

    Over its frames, the sum of the lengths of the joint placements from the base to the frame,
    and of the frame's own offset (no posture puts a frame farther from the base origin).
    """
    longest = 0.0
    for frame in model.frames:
        joints = [j for j in model.supports[frame.parentJoint] if j > 0]
        length = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in joints)
        longest = max(longest, length + float(np.linalg.norm(frame.placement.translation)))
    return longest


def check_reach(urdf: str | os.PathLike, objects: Mapping[str, object]) -> None:
    """Refuse an object more than :data:`REACH_FACTOR` times the robot's reach from its base.

    See the module docstring.

    Parameters
    ----------
    urdf : path-like
        The robot.
    objects : mapping of str to array-like (3,)
        Where ``--object`` puts each object [m], robot base frame.

    Raises
    ------
    InputError
        Naming the object, its distance, the robot's reach and "positions are in metres".
    """
    if not objects:
        return
    from ..kinematics.robot import read_urdf

    reach = chain_reach(read_urdf(urdf))
    for name, position in objects.items():
        distance = float(np.linalg.norm(np.asarray(position, dtype=float)))
        if reach > 0 and distance > REACH_FACTOR * reach:
            raise InputError("--object", f"{name} is {distance:.3g} m from the robot's base, "
                             f"more than {REACH_FACTOR:g} times its reach ({reach:.3g} m); "
                             "positions are in metres")
