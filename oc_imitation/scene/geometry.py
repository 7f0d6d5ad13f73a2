"""What the 3-D scene draws: the robot's visual geometry from its URDF, tubes, object looks.

The robot is drawn from the ``<visual>`` elements of its URDF, through Pinocchio's geometry
model (the one :class:`pinocchio.visualize.MeshcatVisualizer` displays). A mesh is used where
its file resolves inside the robot's package (:mod:`.meshes`: ``package://`` paths in the
package folder that holds the URDF, as ROS and ``example-robot-data`` lay them out), coal
reads it and it fits the page's budget; any other visual mesh is dropped with a warning, and
the joints of the links that lost a visual that way are drawn as a stick figure: a sphere at
the joint and a cylinder from its parent joint (and one on to each end effector they carry). A URDF without any visual is drawn entirely that way.
"""

from __future__ import annotations

import re
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, NamedTuple

import coal
import numpy as np
import pinocchio as pin

from ..exceptions import InputWarning, RobotError
from ..kinematics import Robot
from ..kinematics.meshpaths import mesh_path
from ..kinematics.robot import bound_continuous_joints, frame_id, urdf_tree
from .meshes import MAX_MESH_BYTES, mesh_bytes, over_budget

#: Stick-figure colours and sizes [m] for joints without a visual of their own.
STICK_RGBA = np.array([0.55, 0.58, 0.65, 1.0])
JOINT_RGBA = np.array([0.22, 0.23, 0.27, 1.0])
STICK_RADIUS = 0.008


class Look(NamedTuple):
    """How an object of a task is drawn.

    Attributes
    ----------
    shape : {"sphere", "cylinder", "box"}
        A cylinder stands on the table (axis z).
    size : tuple of float
        Sphere: (radius,); cylinder: (radius, height); box: (x, y, z) [m].
    rgba : tuple of float
        Colour, each in [0, 1].
    """

    shape: str
    size: tuple
    rgba: tuple


#: The paper's objects (Sec. 4): the fondue pan (its centre 2 cm above the table of
#: ``problems/fondue.toml``), the ball grasped with two hands, the nail, the S figure's sheet.
#: Objects of other names are drawn as :data:`DEFAULT_LOOK`.
LOOKS = {
    "pan": Look("cylinder", (0.045, 0.04), (0.70, 0.16, 0.12, 0.6)),  # see the stirring inside
    "ball": Look("sphere", (0.035,), (0.90, 0.45, 0.10, 1.0)),
    "nail": Look("cylinder", (0.004, 0.04), (0.35, 0.35, 0.38, 1.0)),
    "sheet": Look("box", (0.21, 0.297, 0.001), (1.0, 1.0, 1.0, 1.0)),
}
DEFAULT_LOOK = Look("sphere", (0.015,), (0.20, 0.65, 0.30, 1.0))


def half_height(look: Look) -> float:
    """Half the vertical extent of ``look`` [m] (for putting the table under it)."""
    return {"sphere": look.size[0], "cylinder": look.size[-1] / 2}.get(look.shape, look.size[-1] / 2)


def resolved_urdf(path: str | Path) -> tuple[str, set[str]]:
    """Make every readable mesh path of a URDF absolute; say which links lost a visual.

    A mesh outside the robot's package (:func:`~oc_imitation.kinematics.meshpaths.mesh_path`)
    is refused with one :class:`InputWarning` naming its link; the meshes that do not resolve
    are named in one warning. Their ``<visual>`` elements are removed (the links become a stick figure).

    Returns
    -------
    xml : str
        The URDF with resolving mesh filenames replaced by absolute paths and the
        ``<visual>`` elements of the others removed.
    dropped : set of str
        Names of the links whose visuals were removed.
    """
    path = Path(path)
    root = urdf_tree(path)
    dropped: set[str] = set()
    missing: list[tuple[str, str]] = []
    for link in root.iter("link"):
        name = link.get("name", "")
        for visual in list(link.findall("visual")):
            mesh = visual.find("geometry/mesh")
            if mesh is None:
                continue
            found = mesh_path(mesh.get("filename", ""), path.parent)
            if found.path is None:
                link.remove(visual)
                dropped.add(name)
                if found.refused:
                    warnings.warn(f"{path}: link {name!r}: mesh {found.problem}; meshes are read "
                                  "only from inside the robot's package; drawn as a stick figure",
                                  InputWarning, stacklevel=2)
                else:
                    missing.append((name, found.problem))
            else:
                mesh.set("filename", str(found.path))
    if missing:
        links = ", ".join(dict.fromkeys(name for name, _ in missing))
        warnings.warn(f"{path}: the meshes of link(s) {links} do not resolve (the first: "
                      f"{missing[0][1]}); those links are drawn as a stick figure",
                      InputWarning, stacklevel=2)
    bound_continuous_joints(root)  # the joints as the controller's model has them
    return ET.tostring(root, encoding="unicode"), dropped


def _visual_geometry(model: pin.Model, root: ET.Element, source: Path) -> tuple[pin.GeometryModel, set[str]]:
    """Build Pinocchio's visual geometry of the URDF tree ``root`` (meshes read by coal).

    Returns it and the links whose meshes coal could not read (dropped, with one warning).
    """
    dropped: set[str] = set()
    while True:
        xml = ET.tostring(root, encoding="unicode")
        try:
            return pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL), dropped
        except (ValueError, RuntimeError) as exc:
            text = str(exc)
            bad = [(link, visual) for link in root.iter("link")
                   for visual in link.findall("visual")
                   if (mesh := visual.find("geometry/mesh")) is not None
                   and mesh.get("filename", "") in text]
            if not bad:  # not a mesh of ours: all meshes go
                bad = [(link, visual) for link in root.iter("link")
                       for visual in link.findall("visual")
                       if visual.find("geometry/mesh") is not None]
            if not bad:
                raise RobotError(source, f"URDF visuals do not load ({text.splitlines()[-1:]})"
                                 ) from None
            names = sorted({link.get("name", "") for link, _ in bad})
            warnings.warn(f"{source}: the meshes of link(s) {', '.join(names)} cannot be read "
                          "as meshes; drawn as a stick figure", InputWarning, stacklevel=2)
            for link, visual in bad:
                link.remove(visual)
            dropped.update(names)


def _cap_meshes(visual: pin.GeometryModel, source: Path) -> set[int]:
    """Remove, in place, the largest meshes beyond :data:`.meshes.MAX_MESH_BYTES`.

    Each distinct mesh is counted once; one warning. Returns the joints that carried them.
    """
    sizes: dict[str, int] = {}
    for g in visual.geometryObjects:
        geometry = g.geometry
        if g.meshPath and isinstance(geometry, coal.BVHModelBase):
            sizes[g.meshPath] = mesh_bytes(geometry.num_vertices, geometry.num_tris)
    left = over_budget(sizes, MAX_MESH_BYTES)
    if not left:
        return set()
    gone = [g for g in visual.geometryObjects if g.meshPath in left]
    joints = {g.parentJoint for g in gone}
    for g in gone:
        visual.removeGeometryObject(g.name)
    total = sum(sizes[k] for k in left)
    warnings.warn(f"{source}: {len(left)} mesh(es) ({total / 2**20:.1f} MiB) exceed the page's "
                  f"{MAX_MESH_BYTES / 2**20:.0f} MiB of mesh data; their links are drawn as a "
                  "stick figure", InputWarning, stacklevel=2)
    return joints


class VisualRobot(NamedTuple):
    """The robot as drawn: the URDF's full kinematic model and its visual geometry.

    Attributes
    ----------
    model : pinocchio.Model
        All joints of the URDF (a reduced controller model may have fewer).
    visual : pinocchio.GeometryModel
        What is drawn, placed on the joints of ``model``.
    columns : array of int, shape (model.nq,)
        For each configuration variable of ``model``, the column of the robot's joint
        trajectory that drives it, or -1 where it stays at ``rest``.
    rest : array, shape (model.nq,)
        Configuration of the joints the trajectory does not drive [rad or m].
    """

    model: pin.Model
    visual: pin.GeometryModel
    columns: np.ndarray
    rest: np.ndarray

    def configuration(self, q: np.ndarray) -> np.ndarray:
        """Full configurations from trajectory rows, array, shape (n_frames, model.nq)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        full = np.tile(self.rest, (q.shape[0], 1))
        driven = self.columns >= 0
        full[:, driven] = q[:, self.columns[driven]]
        return full


def visual_robot(robot: Robot, fixed: dict[str, float] | None = None) -> VisualRobot:
    """Make the drawable robot of ``robot`` (from its URDF ``robot.source`` when it has one).

    Parameters
    ----------
    robot : Robot
        The robot whose joint trajectory is drawn (its ``joint_names`` order the columns).
    fixed : dict of str to float, optional
        Positions of URDF joints outside ``robot.joint_names`` (e.g. locked fingers) [rad
        or m]; default 0 clipped into their limits.
    """
    source = Path(robot.source) if robot.source and str(robot.source).endswith(".urdf") else None
    capped: set[int] = set()
    if source is not None and source.is_file():
        xml, dropped = resolved_urdf(source)
        model = pin.buildModelFromXML(xml)
        visual, unread = _visual_geometry(model, ET.fromstring(xml), source)
        dropped |= unread
        capped = _cap_meshes(visual, source)
    else:
        model, visual, dropped = robot.model, pin.GeometryModel(), set()
    if model.nq != model.nv:
        raise ValueError("only robots with revolute/prismatic joints can be drawn")
    names = [model.names[j] for j in range(1, model.njoints)]
    columns = np.array([robot.joint_names.index(n) if n in robot.joint_names else -1
                        for n in names], dtype=int)
    rest = np.clip(np.zeros(model.nq), model.lowerPositionLimit, model.upperPositionLimit)
    for name, value in (fixed or {}).items():
        if name in names:
            rest[names.index(name)] = value
    if visual.ngeoms == 0:
        bare = set(range(1, model.njoints))
    else:
        bare = ({f.parentJoint for f in model.frames if f.name in dropped} | capped) - {0}
    _add_sticks(model, visual, bare, robot.end_effectors)
    return VisualRobot(model, visual, columns, rest)


def _segment(name: str, joint: int, start: np.ndarray, end: np.ndarray) -> pin.GeometryObject | None:
    """Make a cylinder on ``joint`` from ``start`` to ``end`` (its frame) [m]; None if too short."""
    axis = end - start
    length = float(np.linalg.norm(axis))
    if length < 1e-6:
        return None
    rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), axis / length)
    placement = pin.SE3(rotation.toRotationMatrix(), (start + end) / 2)
    geom = pin.GeometryObject(name, joint, placement, coal.Cylinder(STICK_RADIUS, length))
    geom.meshColor = STICK_RGBA
    return geom


def _add_sticks(model: pin.Model, visual: pin.GeometryModel, bare: set[int],
                end_effectors: Any) -> None:
    """Stick figure for the ``bare`` joints (in place): sphere, link from the parent, tips."""
    shown = {g.parentJoint for g in visual.geometryObjects}
    origin = np.zeros(3)
    for j in sorted(bare):
        ball = pin.GeometryObject(f"stick_joint_{model.names[j]}", j, pin.SE3.Identity(),
                                  coal.Sphere(1.6 * STICK_RADIUS))
        ball.meshColor = JOINT_RGBA
        visual.addGeometryObject(ball)
        parent = model.parents[j]
        link = _segment(f"stick_link_{model.names[j]}", parent, origin,
                        model.jointPlacements[j].translation)
        if link is not None and (parent in bare or parent not in shown):
            visual.addGeometryObject(link)
    for name in end_effectors:
        if not model.existFrame(name):
            continue
        frame = model.frames[frame_id(model, name)]
        if frame.parentJoint not in bare:
            continue
        tip = _segment(f"stick_tip_{name}", frame.parentJoint, origin, frame.placement.translation)
        if tip is not None:
            visual.addGeometryObject(tip)
        hand = pin.GeometryObject(f"stick_ee_{name}", frame.parentJoint, frame.placement,
                                  coal.Sphere(1.4 * STICK_RADIUS))
        hand.meshColor = JOINT_RGBA
        visual.addGeometryObject(hand)


def tube(points: np.ndarray, radius: float, sides: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Make a tube of ``radius`` [m] along a polyline, as a triangle mesh.

    A line with a width that WebGL draws, unlike ``linewidth``.

    Parameters
    ----------
    points : array, shape (n, 3)
        The path [m]; repeated points are skipped.

    Returns
    -------
    vertices : array, shape (n_kept * sides, 3)
    faces : array of int, shape (2 * (n_kept - 1) * sides, 3)
    """
    points = np.asarray(points, dtype=float)
    keep = np.r_[True, np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9]
    points = points[keep]
    if len(points) < 2:
        points = np.vstack([points[:1], points[:1] + [0.0, 0.0, 1e-4]])
    step = np.diff(points, axis=0)
    step /= np.linalg.norm(step, axis=1, keepdims=True)
    # at a point, the mean of the directions in and out; where the path turns back on
    # itself they cancel, and the way out is taken
    tangent = np.vstack([step[:1], step[:-1] + step[1:], step[-1:]])
    size = np.linalg.norm(tangent, axis=1, keepdims=True)
    turned = size[:, 0] < 1e-6
    tangent[turned] = np.vstack([step, step[-1:]])[turned]
    tangent /= np.where(turned[:, None], 1.0, size)
    # a normal carried along the path (parallel transport), so the tube does not twist
    normal = np.empty_like(points)
    seed = np.eye(3)[np.argmin(np.abs(tangent[0]))]
    n = np.cross(tangent[0], seed)
    for k, t in enumerate(tangent):
        n = n - np.dot(n, t) * t
        n /= np.linalg.norm(n)
        normal[k] = n
    binormal = np.cross(tangent, normal)
    angle = 2 * np.pi * np.arange(sides) / sides
    ring = (np.cos(angle)[None, :, None] * normal[:, None] + np.sin(angle)[None, :, None] * binormal[:, None])
    vertices = (points[:, None] + radius * ring).reshape(-1, 3)
    first = np.arange(len(points) - 1)[:, None] * sides  # each ring's first vertex
    side = np.arange(sides)[None, :]
    a, b = first + side, first + (side + 1) % sides
    faces = np.concatenate([np.stack([a, b, a + sides], -1), np.stack([b, b + sides, a + sides], -1)])
    return vertices, faces.reshape(-1, 3)


def rgb_int(rgba: Any) -> int:
    """``0xRRGGBB`` of an RGBA colour with components in [0, 1]."""
    r, g, b = (round(255 * float(c)) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def node_name(text: str) -> str:
    """Make a MeshCat path element from free text (MeshCat splits paths at ``/``)."""
    return _SAFE.sub("_", text) or "_"
