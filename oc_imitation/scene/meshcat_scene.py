"""``scene.html``: the reproductions in 3-D, one self-contained page (MeshCat's static export).

The robot is drawn by Pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer` from its
URDF (:func:`.geometry.visual_robot`, meshes as geometry only: :func:`geometry_only_visualizer`) into a
MeshCat :class:`~meshcat.Visualizer` whose window is an in-process :class:`.page.StaticPage`
(no server, no socket); its motion
is a MeshCat :class:`~meshcat.animation.Animation` keyed at ``fps`` from the dispatched joint
trajectory (the Ruckig samples of :func:`~oc_imitation.smoothing.smooth`), so it plays at real
time. Beside it: the table, the task's objects where the reproduction put them (moving when
they move, like the ball), each hand's demonstrated path transported to the object (thin
tube) and its reproduced path, by forward kinematics of the dispatched trajectory (thick
tube, one colour per reproduction as in ``trajectories.png``); for a tool whose orientation
the task reproduces, its axes (a triad: x red, y green, z blue) at a few samples of the
reproduced path and of the demonstrations' mean (:class:`ToolAxes`). :meth:`.page.StaticPage.html`
packs MeshCat's viewer and the scene into one file that needs no network, each distinct mesh
stored once; a small player (``player.html``) adds play/pause, a time slider, the choice of
reproduction and the ``#t=SECONDS`` (and ``&run=K``) address of a moment, which opens paused
there.
"""

from __future__ import annotations

import html
import json
import os
import warnings
from collections.abc import Sequence
from importlib.resources import files
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..fileio import atomic_write_text
from ..kinematics import Robot
from ..smoothing import Smoothed, smooth
from .geometry import (
    DEFAULT_LOOK,
    LOOKS,
    Look,
    VisualRobot,
    half_height,
    node_name,
    rgb_int,
    tube,
    visual_robot,
)
from .page import StaticPage

#: Colours of reproductions 1, 2, ... (matplotlib's tab10, as in ``trajectories.png``).
RUN_COLOURS = (0x1F77B4, 0xFF7F0E, 0x2CA02C, 0xD62728, 0x9467BD, 0x8C564B, 0xE377C2, 0x7F7F7F)
DEMO_COLOUR = 0x222222
TABLE_RGBA = (0.76, 0.60, 0.42, 1.0)
BACKGROUND = (0.93, 0.95, 0.98)
#: Tube radii of the reproduced (thick) and demonstrated (thin) hand paths [m].
THICK, THIN = 0.0025, 0.0009
#: Height of a hand's path above the table at its lowest [m] (room for the hand itself).
HAND_CLEARANCE = 0.02
#: Margin of the table around what stands on it, and its thickness [m].
TABLE_MARGIN, TABLE_THICKNESS = 0.06, 0.02
#: Length of a tool triad's axes [m].
TRIAD_LENGTH = 0.04


class ToolAxes(NamedTuple):
    """A tool's frame at a few samples, drawn as triads.

    Attributes
    ----------
    position : array, shape (k, 3)
        The frame's origin [m], robot base frame.
    rotation : array, shape (k, 3, 3)
        Its rotation in the base frame (columns: the tool's x, y, z axes).
    """

    position: np.ndarray
    rotation: np.ndarray


class SceneRun(NamedTuple):
    """One reproduction to animate.

    Attributes
    ----------
    label : str
        Shown in the player's menu (e.g. ``"1: pan at (60, -120, -30) mm"``).
    t : array, shape (n,)
        Times of the dispatched samples [s], increasing from 0.
    q : array, shape (n, robot.n)
        Dispatched joint positions [rad or m], columns in ``robot.joint_names`` order.
    objects : dict of str to array, shape (n, 3) or (3,)
        Each object's position at ``t`` (or fixed) [m], robot base frame.
    demonstrated : dict of str to array, shape (n_demo, 3)
        Per end effector, the demonstrated hand path already transported to where the
        reproduction put the object [m] (drawn as a thin tube).
    tools : dict of str to ToolAxes
        Tool frames drawn as triads, by name (``reproduced_<ee>``, ``demonstrated_<ee>``);
        none by default.
    """

    label: str
    t: np.ndarray
    q: np.ndarray
    objects: dict
    demonstrated: dict
    tools: dict = {}


def scene_run(label: str, smoothed: Smoothed, objects: dict, demonstrated: dict,
              tools: dict | None = None) -> SceneRun:
    """Make a :class:`SceneRun` of a dispatched (Ruckig-smoothed) trajectory.

    Parameters
    ----------
    label : str
        See :class:`SceneRun`.
    smoothed : Smoothed
        The dispatched trajectory (:func:`~oc_imitation.smoothing.smooth`).
    objects : dict of str to array, shape (N, 3) or (3,)
        Object positions at the controller's N samples (or fixed) [m]; they are re-timed to
        when the smoothed trajectory passes each sample (:attr:`Smoothed.sample_times`).
    demonstrated : dict of str to array, shape (n_demo, 3)
        See :class:`SceneRun`.
    tools : dict of str to ToolAxes, optional
        See :class:`SceneRun`.
    """
    timed = {}
    for name, p in objects.items():
        p = np.asarray(p, dtype=float)
        timed[name] = p if p.ndim == 1 else np.column_stack(
            [np.interp(smoothed.t, smoothed.sample_times, p[:, a]) for a in range(3)])
    return SceneRun(label, smoothed.t, smoothed.position, timed, dict(demonstrated),
                    dict(tools or {}))


def dispatched_run(label: str, robot: Robot, theta: np.ndarray, rate_hz: float,
                   objects: dict, demonstrated: dict, dispatch_hz: float = 500.0) -> SceneRun:
    """Make a :class:`SceneRun` from the controller's samples, smoothed by Ruckig for dispatch.

    By :func:`~oc_imitation.smoothing.smooth` with its default limits, then
    :func:`scene_run`.

    Parameters
    ----------
    theta : array, shape (N, robot.n)
        The controller's joint angles at ``rate_hz`` [rad].
    objects, demonstrated : dict
        See :func:`scene_run`.
    """
    smoothed = smooth(theta, robot, rate_hz=rate_hz, dispatch_hz=dispatch_hz)
    return scene_run(label, smoothed, objects, demonstrated)


def _at(t: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """``values`` (n, k) sampled at ``t`` (n,), linearly interpolated at ``times``."""
    return np.column_stack([np.interp(times, t, values[:, c]) for c in range(values.shape[1])])


def _track(t: np.ndarray, p: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Return an object's position at the key ``frames`` (n_frames, 3), or (3,) if still."""
    if p.ndim == 1 or np.ptp(p, axis=0).max() == 0:
        return np.atleast_2d(p)[0]
    return _at(t, p, frames)


def _placed(objects: dict) -> dict:
    """Keep the objects whose position is known throughout.

    A task without objects, e.g. a drawn figure, has only a placeholder of unknown, NaN,
    position: it is neither drawn nor framed.
    """
    return {name: p for name, p in objects.items() if np.all(np.isfinite(p))}


def _object(vis: Any, look: Look) -> None:
    import meshcat.geometry as mg

    see_through = look.rgba[3] < 1  # front faces only and no depth: no sorting artefacts
    material = mg.MeshPhongMaterial(color=rgb_int(look.rgba), opacity=float(look.rgba[3]),
                                    transparent=see_through, side=0 if see_through else 2,
                                    depthWrite=not see_through)
    if look.shape == "sphere":
        vis.set_object(mg.Sphere(look.size[0]), material)
    elif look.shape == "cylinder":  # MeshCat's cylinders stand along y; turn them onto z
        vis["upright"].set_object(mg.Cylinder(look.size[1], look.size[0]), material)
        vis["upright"].set_transform(np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0],
                                               [0, 0, 0, 1]]))
    else:
        vis.set_object(mg.Box(list(look.size)), material)


def _translation(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _path(vis: Any, points: np.ndarray, radius: float, colour: int) -> None:
    import meshcat.geometry as mg

    vertices, faces = tube(points, radius)
    vis.set_object(mg.TriangularMeshGeometry(vertices, faces), mg.MeshLambertMaterial(color=colour))


def write_scene(path: str | os.PathLike, robot: Robot, runs: Sequence[SceneRun], title: str = "",
                fps: float = 25.0, table_z: float | None = None, looks: dict | None = None,
                fixed: dict | None = None) -> Path:
    """Write ``scene.html``: the robot doing each reproduction, in a browser, offline.

    Parameters
    ----------
    path : path-like
        The HTML file to write (atomically).
    robot : Robot
        Its URDF (``robot.source``) gives what is drawn; ``robot.end_effectors`` are the
        hands whose reproduced paths are drawn.
    runs : sequence of SceneRun
        The reproductions, selectable in the page (the first shown on open).
    title : str
        Page title.
    fps : float
        Key frames per second of the animation [Hz]; the viewer interpolates between them.
    table_z : float, optional
        Height of the table top [m]; default just under the lowest object and
        :data:`HAND_CLEARANCE` under the lowest hand path, and not above the robot's base.
    looks : dict of str to Look, optional
        How objects are drawn, by name, over :data:`.geometry.LOOKS`.
    fixed : dict of str to float, optional
        Positions of URDF joints the trajectory does not drive (see :func:`.visual_robot`).

    Returns
    -------
    Path
        ``path``.
    """
    with warnings.catch_warnings():  # meshcat 0.3 imports pyzmq's deprecated ioloop
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
    from meshcat.animation import Animation

    if not runs:
        raise ValueError("write_scene needs at least one reproduction")
    looks = {**LOOKS, **(looks or {})}
    drawn = visual_robot(robot, fixed)
    # a still robot (one sample) still gets a clip: three.js loops a 0 s clip to NaN
    duration = max([float(r.t[-1]) for r in runs] + [1.0 / fps])
    frames = np.arange(int(np.floor(duration * fps + 1e-9)) + 1) / fps
    if frames[-1] < duration - 1e-9:
        frames = np.append(frames, duration)
    configurations = [drawn.configuration(_at(r.t, np.asarray(r.q, float), frames)) for r in runs]
    hands = [_at(r.t, _hand_paths(robot, np.asarray(r.q, float)), frames) for r in runs]
    objects = [_placed({name: _track(r.t, np.asarray(p, float), frames)
                        for name, p in r.objects.items()}) for r in runs]

    window = StaticPage()
    vis = meshcat.Visualizer(window=window)
    meshes: dict[str, object] = {}
    anim = Animation(default_framerate=fps)
    bounds: list[np.ndarray] = []
    low = np.inf
    for k, (run, qs, x, objs) in enumerate(zip(runs, configurations, hands, objects,
                                                            strict=True)):
        viz = geometry_only_visualizer(drawn, meshes)
        viz.initViewer(viewer=vis)
        _draw_run(vis, anim, viz, f"run_{k + 1}", frames * fps, qs, objs, bounds)
        colour = RUN_COLOURS[k % len(RUN_COLOURS)]
        paths = [(f"reproduced_{ee}", x[:, 3 * e:3 * e + 3], THICK, colour)
                 for e, ee in enumerate(robot.end_effectors)]
        paths += [(f"demonstrated_{ee}", np.asarray(d, float), THIN, DEMO_COLOUR)
                  for ee, d in run.demonstrated.items()]
        for name, points, radius, rgb in paths:
            _path(vis[f"run_{k + 1}/paths/{node_name(name)}"], points, radius, rgb)
            bounds.append(points)
        for name, axes in run.tools.items():
            _triads(vis[f"run_{k + 1}/tools/{node_name(name)}"], axes)
        for name, p in objs.items():
            look = looks.get(name, DEFAULT_LOOK)
            node = vis[f"run_{k + 1}/objects/{node_name(name)}"]
            _object(node, look)
            node.set_transform(_translation(p if p.ndim == 1 else p[0]))
            low = min(low, float(np.atleast_2d(p)[:, 2].min()) - half_height(look))
            bounds.append(np.atleast_2d(p))
        low = min(low, float(x[:, 2::3].min()) - HAND_CLEARANCE)
    points = np.vstack([np.atleast_2d(b) for b in bounds])
    # never above the robot's base (a Panda's objects may be in the air above it)
    table_top = min(low, 0.0) if table_z is None else float(table_z)
    _table(vis, points, table_top)
    centre, radius = _framing(points, table_top)
    vis.set_transform(_translation(-centre))  # the viewer orbits its origin: move the scene
    _camera(vis, radius)
    vis.set_animation(anim, play=True, repetitions=float("inf"))
    # the static page runs each command from a data: URL, asynchronously; the player waits
    # for all of them before it makes the copies and applies the #t= address
    config = {"commands": len(window.commands()), "duration": duration, "title": title,
              "copies": window.copies,
              "runs": [{"node": f"run_{k + 1}", "label": r.label} for k, r in enumerate(runs)]}
    page = window.html(html.escape(title or "oc-imitation scene"), _player(config))
    out = Path(path)
    atomic_write_text(out, page)
    return out


def _draw_run(vis: Any, anim: Any, viz: Any, root: str, keys: np.ndarray, qs: np.ndarray, objects: dict,
              bounds: list) -> None:
    """Draw the robot of one reproduction under ``root``, keyed at frame numbers ``keys``.

    With its configurations ``qs`` (n_keys, nq) and the moving ``objects``; where its parts
    go is added to ``bounds`` (for the camera).
    """
    viz.loadViewerModel(rootNodeName=f"{root}/robot")
    # loading placed every part as if all joints were at the origin; the still pose must be
    # the animation's first frame (three.js writes an animated value only when it changes,
    # so a stale one could survive a seek to t = 0)
    viz.display(qs[0])
    for i, (key, q) in enumerate(zip(keys, qs, strict=True)):
        with anim.at_frame(vis, key) as frame:  # fractional frame numbers: exact times
            viz.viewer = frame
            viz.display(q)
            for name, p in objects.items():
                if p.ndim == 2:
                    frame[f"{root}/objects/{node_name(name)}"].set_transform(_translation(p[i]))
        if i % 5 == 0 or i == len(keys) - 1:
            bounds.extend(g.translation for g in viz.visual_data.oMg)
    viz.viewer = vis


def _hand_paths(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Stacked end-effector positions of each row of ``q`` (n, robot.n), shape (n, 3E) [m]."""
    return np.array([robot.forward(row) for row in q])


def _triads(vis: Any, axes: ToolAxes) -> None:
    """One MeshCat triad (x red, y green, z blue) per sample of ``axes``, nodes ``0``, ``1``, ..."""
    import meshcat.geometry as mg

    for i, (p, R) in enumerate(zip(axes.position, axes.rotation, strict=True)):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        vis[str(i)].set_object(mg.triad(TRIAD_LENGTH))
        vis[str(i)].set_transform(T)


def _table(vis: Any, points: np.ndarray, top: float) -> None:
    import meshcat.geometry as mg

    lo, hi = points[:, :2].min(axis=0) - TABLE_MARGIN, points[:, :2].max(axis=0) + TABLE_MARGIN
    size = [float(hi[0] - lo[0]), float(hi[1] - lo[1]), TABLE_THICKNESS]
    vis["table"].set_object(mg.Box(size), mg.MeshLambertMaterial(color=rgb_int(TABLE_RGBA)))
    vis["table"].set_transform(_translation(np.r_[(lo + hi) / 2, top - TABLE_THICKNESS / 2]))


def _framing(points: np.ndarray, table_top: float) -> tuple[np.ndarray, float]:
    """Centre and radius [m] of what the camera must show: the robot, objects and paths."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    lo[2] = min(lo[2], table_top)
    centre = (lo + hi) / 2
    return centre, max(float(np.linalg.norm(hi - lo)) / 2, 0.05)


#: Direction from the scene's centre to the camera: in front of the robot (+x), a little to
#: its right (-y) and above, looking back at it.
VIEW = np.array([1.0, -0.4, 0.75]) / np.linalg.norm([1.0, -0.4, 0.75])


def _camera(vis: Any, radius: float) -> None:
    """Frame the sphere of ``radius`` about the origin (round the scene's bounding box).

    With MeshCat's default camera (vertical field of view 75 deg), seen from :data:`VIEW`.
    """
    distance = 1.1 * radius / np.sin(np.radians(75.0 / 2))  # room for perspective
    eye = distance * VIEW
    # MeshCat's camera lives in a y-up frame rotated from the scene's z-up one
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(eye[0]), float(eye[2]), float(-eye[1])])
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    vis["/Background"].set_property("top_color", list(BACKGROUND))
    vis["/Background"].set_property("bottom_color", list(BACKGROUND))


def _player(config: dict) -> str:
    """Return the player's controls and script, with ``config`` in it."""
    player = files("oc_imitation.scene").joinpath("player.html").read_text()
    data = json.dumps(config).replace("</", "<\\/")
    return player.replace("/*CONFIG*/null", data)


def geometry_only_visualizer(drawn: VisualRobot, meshes: dict) -> Any:
    """Make Pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer` of ``drawn``.

    Of ``drawn`` (a :class:`.geometry.VisualRobot`); it draws a mesh from the vertices and
    triangles coal read (:func:`mesh_geometry`, kept in ``meshes`` by file), never from the mesh
    file itself: Pinocchio's Collada loader would embed every texture image the file names.
    """
    from pinocchio.visualize import MeshcatVisualizer

    class GeometryOnly(MeshcatVisualizer):
        def loadMeshFromFile(self, geometry_object: Any) -> Any:  # noqa: N802 - Pinocchio's hook
            key = f"{geometry_object.meshPath}|{list(geometry_object.meshScale)}"
            if key not in meshes:
                meshes[key] = mesh_geometry(geometry_object)
            return meshes[key]

    return GeometryOnly(drawn.model, None, drawn.visual)


def mesh_geometry(geometry_object: Any) -> Any:
    """Make a MeshCat triangle mesh of a geometry object's coal mesh.

    In the mesh file's own units (coal scaled it by ``meshScale``, which the viewer applies
    again in the placement), or None where coal holds no triangles.
    """
    import coal
    import meshcat.geometry as mg

    mesh = geometry_object.geometry
    scale = np.asarray(geometry_object.meshScale, dtype=float)
    if not isinstance(mesh, coal.BVHModelBase) or mesh.num_tris == 0 or np.any(scale == 0):
        return None
    triangles = (mesh.tri_indices(k) for k in range(mesh.num_tris))
    faces = np.array([(t[0], t[1], t[2]) for t in triangles], dtype=np.uint32)
    vertices = (np.asarray(mesh.vertices(), dtype=float) / scale).astype(np.float32)
    return mg.TriangularMeshGeometry(vertices, faces)
