"""A robot's URDF as a MuJoCo model: MuJoCo's own URDF import, made safe and faithful.

* Fixed links stay bodies (``<compiler fusestatic="false">``), so every URDF link, the end
  effectors' frames included, is a body of the same name.
* ``<visual>`` elements are left out (they do not act in the physics, and Collada meshes,
  which MuJoCo cannot read, are usually visuals). A ``<collision>`` mesh is used when it
  resolves inside the robot's own package (:mod:`oc_imitation.kinematics.meshpaths`) and is
  an STL or OBJ file; any other collision mesh is left out, and its link collides with its
  collision primitives (box, cylinder, sphere) only.
* The joints ``reproduce`` locked are fixed at their locked positions: each is removed and
  its child body placed as the joint held it (MuJoCo equalities on them, e.g. a mimic
  finger, go with them).
* The robot's geoms collide with the world (:data:`ROBOT_CONTYPE`, :data:`WORLD_CONTYPE`),
  not with each other: the controller does not avoid self-collision, and overlapping
  neighbour links of a URDF would otherwise push on each other.
* Gravity is compensated body by body (MuJoCo's ``gravcomp``), as a robot's own position
  controllers do; the torque it takes counts in the joints' effort.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..exceptions import RobotError
from ..kinematics.meshpaths import mesh_path

#: Contact bits: robot geoms are of type 1 and collide with type 2 (the world: table,
#: objects); world geoms are of type 2 and collide with both.
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 2
WORLD_CONTYPE, WORLD_CONAFFINITY = 2, 3
#: Mesh files MuJoCo reads.
MESH_SUFFIXES = (".stl", ".obj")


class RobotSpec(NamedTuple):
    """A robot ready to be completed into a MuJoCo scene.

    Attributes
    ----------
    spec : mujoco.MjSpec
        The robot (its world body holds the URDF's root link).
    efforts : dict of str to float
        URDF effort limit by joint [N m or N] (joints without a positive one left out).
    dropped_meshes : list of str
        The collision meshes left out (their URDF file names).
    links : tuple of str
        The robot's bodies (URDF links).
    """

    spec: Any
    efforts: dict[str, float]
    dropped_meshes: list[str]
    links: tuple[str, ...]


def usable_mesh(filename: str, urdf_dir: Path) -> Path | None:
    """Find the collision mesh MuJoCo may read for a URDF mesh ``filename``, or None.

    One that :func:`~oc_imitation.kinematics.meshpaths.mesh_path` confines to the robot's
    package and that MuJoCo reads (:data:`MESH_SUFFIXES`); any other falls back to the link's
    collision primitives.
    """
    found = mesh_path(filename, urdf_dir)
    if found.path is None or found.path.suffix.lower() not in MESH_SUFFIXES:
        return None
    return found.path


def _prepared_urdf(path: Path) -> tuple[str, dict[str, Path], list[str], dict[str, float]]:
    """Prepare the URDF for MuJoCo.

    Returns its text, its meshes by the names given them, the meshes dropped and the joints'
    effort limits.
    """
    try:
        root = ET.fromstring(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ET.ParseError) as exc:
        raise RobotError(path, f"cannot read the URDF ({exc})") from None
    meshes, dropped = _confine_meshes(root, path.parent)
    for old in root.findall("mujoco"):
        root.remove(old)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(extension, "compiler", fusestatic="false", discardvisual="false")
    return ET.tostring(root, encoding="unicode"), meshes, dropped, _efforts(root)


def _confine_meshes(root: ET.Element, urdf_dir: Path) -> tuple[dict[str, Path], list[str]]:
    """Drop the visuals and the unusable collision meshes of ``root``.

    In place: ``root`` is the caller's own parse of the URDF. The meshes kept are renamed
    ``meshK.stl`` (or ``.obj``); returns them by name, and the dropped file names.
    """
    meshes: dict[str, Path] = {}
    dropped: list[str] = []
    for link in root.iter("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
        for collision in link.findall("collision"):
            mesh = collision.find("geometry/mesh")
            if mesh is None:
                continue
            found = usable_mesh(mesh.get("filename", ""), urdf_dir)
            if found is None:
                dropped.append(mesh.get("filename", ""))
                link.remove(collision)
                continue
            name = f"mesh{len(meshes)}{found.suffix.lower()}"
            meshes[name] = found
            mesh.set("filename", name)
    return meshes, dropped


def _efforts(root: ET.Element) -> dict[str, float]:
    """Read the joints' positive URDF effort limits by name [N m or N]."""
    efforts = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        try:
            effort = float(limit.get("effort", "0")) if limit is not None else 0.0
        except ValueError:
            effort = 0.0
        if effort > 0 and np.isfinite(effort):
            efforts[joint.get("name", "")] = effort
    return efforts


def _lock(spec: Any, joint: Any, value: float) -> None:
    """Remove ``joint`` from ``spec``, its body placed as the joint at ``value`` held it."""
    import mujoco

    body = joint.parent
    axis = np.asarray(joint.axis, dtype=float)
    axis = axis / max(np.linalg.norm(axis), 1e-12)
    flat = np.zeros(9)
    mujoco.mju_quat2Mat(flat, np.asarray(body.quat, dtype=float))
    rot = flat.reshape(3, 3)
    if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
        turn = np.zeros(4)
        mujoco.mju_axisAngle2Quat(turn, axis, value)
        turn_mat = np.zeros(9)
        mujoco.mju_quat2Mat(turn_mat, turn)
        anchor = np.asarray(joint.pos, dtype=float)
        body.pos = np.asarray(body.pos) + rot @ (anchor - turn_mat.reshape(3, 3) @ anchor)
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, np.asarray(body.quat, dtype=float), turn)
        body.quat = quat
    else:  # slide
        body.pos = np.asarray(body.pos) + rot @ axis * value
    spec.delete(joint)


def _check_locked(path: Path, joints: dict, locked: Mapping[str, float]) -> None:
    import mujoco

    for name, value in locked.items():
        joint = joints.get(name)
        if joint is None or joint.type not in (mujoco.mjtJoint.mjJNT_HINGE,
                                               mujoco.mjtJoint.mjJNT_SLIDE):
            raise RobotError(path, f"locked joint {name!r} is not a hinge or slide joint of it")
        if not np.isfinite(value):
            raise RobotError(path, f"locked joint {name!r} has no position")


def robot_spec(urdf: str | os.PathLike, locked: Mapping[str, float]) -> RobotSpec:
    """Import ``urdf`` into MuJoCo as the module docstring says.

    Parameters
    ----------
    urdf : path-like
        The robot's URDF (untrusted: only meshes inside its package are read).
    locked : mapping of str to float
        Joints to fix, at these positions [rad or m] (``reproduction.json``'s
        ``locked_joints``; NaN, a joint of more than one degree of freedom, is refused).

    Raises
    ------
    RobotError
        The URDF does not parse, MuJoCo refuses it, or a locked joint is not one of its
        hinge or slide joints.
    """
    import mujoco

    path = Path(urdf)
    text, meshes, dropped, efforts = _prepared_urdf(path)
    try:
        spec = mujoco.MjSpec.from_string(text)
    except ValueError as exc:
        raise RobotError(path, f"MuJoCo cannot import it ({str(exc).splitlines()[0]})") from None
    for mesh in spec.meshes:
        mesh.file = str(meshes[Path(mesh.file).name])
    joints = {j.name: j for j in spec.joints}
    _check_locked(path, joints, locked)
    gone = set(locked)
    for eq in list(spec.equalities):
        if eq.name1 in gone or eq.name2 in gone:
            spec.delete(eq)
    for name, value in locked.items():
        _lock(spec, joints[name], float(value))
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = ROBOT_CONTYPE, ROBOT_CONAFFINITY
    links = []
    for body in spec.bodies:
        if body.name != "world":
            body.gravcomp = 1.0
            links.append(body.name)
    return RobotSpec(spec, efforts, dropped, tuple(links))
