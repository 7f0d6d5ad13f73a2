"""The robot a model was learnt on, and whether another robot's joints are the same joints.

A model's joint signals are matched to a robot's joints by name. A UR5's model on a UR10
finds every joint name, but the UR10's links are longer: its joints at the UR5's angles put
the hand elsewhere, and the controller trades the hand's path for those angles. The model
therefore records the robot of its demonstrations (:func:`robot_record`: the URDF's robot
name and, per one-degree-of-freedom joint, its Pinocchio type and its placement in its parent
joint's frame), and :func:`differing_joints` names the joints whose geometry differs on
another robot.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any
from xml.etree import ElementTree as ET

import numpy as np
import pinocchio as pin

from .robot import read_urdf

#: Placements closer than this are the same [m, and rad of rotation]: a URDF's printed digits.
SAME_PLACEMENT = 1e-4


def _urdf_name(path: str | os.PathLike) -> str:
    try:
        return ET.parse(os.fspath(path)).getroot().get("name") or ""
    except (ET.ParseError, OSError):
        return ""


def _joint_entry(model: pin.Model, j: int) -> dict[str, Any]:
    placement = model.jointPlacements[j]
    return {"type": model.joints[j].shortname(),
            "translation": [float(v) for v in placement.translation],
            "rotation": [float(v) for v in pin.log3(placement.rotation)]}


def robot_record(path: str | os.PathLike) -> dict[str, Any]:
    """Describe the robot of the URDF at ``path``: the ``robot`` entry of a model file.

    ``{"name": ..., "joints": {joint: {"type", "translation" [m], "rotation" [rad, a rotation
    vector]}}}`` for every one-degree-of-freedom joint, its placement in its parent joint's
    frame.

    Raises
    ------
    RobotError
        The URDF is missing or does not parse (:func:`.robot.read_urdf`).
    """
    model = read_urdf(path)
    joints = {model.names[j]: _joint_entry(model, j) for j in range(1, model.njoints)
              if model.joints[j].nq == 1}
    return {"name": _urdf_name(path), "joints": joints}


def differing_joints(record: Mapping[str, Any], model: pin.Model,
                     names: Sequence[str]) -> list[str]:
    """Name the joints among ``names`` whose type or placement differs on ``model``.

    Compared with the ``record`` of :func:`robot_record`; a joint the record lacks is not
    compared.
    """
    known = record.get("joints", {}) if record else {}
    out = []
    for name in names:
        if name not in known or not model.existJointName(name):
            continue
        here, there = _joint_entry(model, model.getJointId(name)), known[name]
        if (here["type"] != there.get("type")
                or np.linalg.norm(np.subtract(here["translation"], there["translation"]))
                > SAME_PLACEMENT
                or np.linalg.norm(np.subtract(here["rotation"], there["rotation"]))
                > SAME_PLACEMENT):
            out.append(name)
    return out
