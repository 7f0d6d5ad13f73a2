r"""Collision geometry of a robot and its surroundings: distances and their Jacobians.

The robot's geometry is its URDF's ``<collision>`` elements, read by Pinocchio
(``buildGeomFromUrdfString``, :class:`pinocchio.GeometryModel`); distances between two
geometries are coal's (``pinocchio.computeDistance``). The surroundings are boxes and spheres
fixed in the robot's base frame (:class:`Obstacle`; a table is a box whose top is the table's
height, :func:`table`).

Meshes are untrusted input: a URDF may name only meshes inside its own package folder
(:func:`resolve_meshes`).

Pairs (:func:`collision_pairs`):

* self: every two geometries of the robot except those on the same or adjacent bodies, those
  the controlled joints cannot move relative to each other, those an SRDF's
  ``disable_collisions`` names, and those already touching at the reference posture;
* environment: every geometry the controlled joints move, against every obstacle, except those
  already touching it at the reference posture (a base standing on its table).

The distance d of a pair, with witness points :math:`p_1` on the first geometry and
:math:`p_2` on the second and coal's normal n (from the first towards the second), changes with
the joints as

.. math::
    \dot d = n^T \big(J_{p_2}(\theta) - J_{p_1}(\theta)\big)\,\dot\theta,
    \qquad J_p = J_{lin} - [p - o]_\times J_{ang},

where :math:`J_{lin}, J_{ang}` are the world-aligned Jacobian of the joint that carries the
point and o its origin (:meth:`CollisionModel.distances`).

Every measure of a pair starts coal's GJK the same way: from coal's default first direction,
and the hill climbing of its convex support functions from the vertices they reach at the
model's own posture (:attr:`CollisionModel.posture`). coal otherwise warm-starts a pair's GJK
from that pair's previous query, which moves the last bits of a distance (a tie between two
vertices) with the order of the queries. A pair's distance, normal and witness points are
thus a function of the posture alone, and :meth:`CollisionModel.near` remembers its last
postures' answers exactly.
"""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from operator import attrgetter, methodcaller
from pathlib import Path
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin

from ..exceptions import InputError, RobotError
from ..fast import numba_module
from .broadphase import BroadPhase
from .meshpaths import mesh_path
from .robot import Robot, _native_stderr, bound_continuous_joints

#: Half the side [m] of the box that stands for a table (its top is the table).
TABLE_HALF_SIDE = 5.0
#: Thickness [m] of the box that stands for a table: everything below its top is an obstacle.
TABLE_THICKNESS = 5.0

#: Tolerance [m] of coal's GJK and EPA: coal's default (1e-6) would leave the distances noisy
#: at the scale of one control step's motion.
GJK_TOLERANCE = 1e-9

#: Deepest penetration reported [m]: where coal's EPA gives up on a deep penetration it
#: returns -DBL_MAX, which is reported as this.
DEEPEST = 1.0

#: Postures whose close pairs :meth:`CollisionModel.near` remembers: a control step measures
#: theta(t-1) (its rows) and theta(t) (the posture it reaches), the next step theta(t) again;
#: with reproductions run in lockstep (a cost map kept above a table), each of a batch's rows
#: asks in turn, so the memory holds a posture per row.
REMEMBERED = 2048

#: The Levi-Civita symbol as a (9, 3) matrix: row 3a + b, column c holds epsilon_abc, so that
#: (p x n) . w is the outer product p n^T (flattened) times this matrix times w.
_LEVI_CIVITA = np.zeros((9, 3))
for _a, _b, _c in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI_CIVITA[3 * _a + _b, _c], _LEVI_CIVITA[3 * _b + _a, _c] = 1.0, -1.0

_MIN_DISTANCE = attrgetter("min_distance")
_NORMAL = attrgetter("normal")
_POINT1 = methodcaller("getNearestPoint1")


@dataclass(frozen=True)
class Obstacle:
    """A box or a sphere fixed in the robot's base frame.

    Attributes
    ----------
    name : str
    kind : {"box", "sphere"}
    center : tuple of 3 float
        Centre [m], base frame.
    size : tuple of float
        Box: its side lengths (sx, sy, sz) [m]; sphere: its radius (r,) [m].
    """

    name: str
    kind: str
    center: tuple[float, float, float]
    size: tuple[float, ...]

    def geometry(self) -> coal.CollisionGeometry:
        """Return the coal shape."""
        if self.kind == "box":
            return coal.Box(*self.size)
        return coal.Sphere(self.size[0])


def table(z: float) -> Obstacle:
    """Return a horizontal table whose top is at height z [m] of the base frame (a wide box)."""
    return Obstacle("table", "box", (0.0, 0.0, z - TABLE_THICKNESS / 2),
                    (2 * TABLE_HALF_SIDE, 2 * TABLE_HALF_SIDE, TABLE_THICKNESS))


def parse_obstacle(text: str, index: int = 0) -> Obstacle:
    """Read ``box:X,Y,Z,SX,SY,SZ`` or ``sphere:X,Y,Z,R`` (m, base frame).

    Raises
    ------
    InputError
        Naming ``--obstacle`` and what is wrong.
    """
    kind, _, rest = text.partition(":")
    kind = kind.strip().lower()
    counts = {"box": 6, "sphere": 4}
    if kind not in counts:
        raise InputError("--obstacle", f"{text!r}: expected box:X,Y,Z,SX,SY,SZ or sphere:X,Y,Z,R")
    try:
        values = [float(v) for v in rest.split(",")]
    except ValueError:
        values = []
    if len(values) != counts[kind] or not np.all(np.isfinite(values)):
        raise InputError("--obstacle", f"{text!r}: {kind} takes {counts[kind]} numbers "
                         f"({'X,Y,Z,SX,SY,SZ' if kind == 'box' else 'X,Y,Z,R'})")
    if min(values[3:]) <= 0:
        raise InputError("--obstacle", f"{text!r}: sizes must be > 0")
    return Obstacle(f"{kind}{index}", kind, (values[0], values[1], values[2]),
                    tuple(values[3:]))


def resolve_meshes(urdf: Path, root: ET.Element) -> None:
    """Point every ``<collision>`` mesh of a URDF tree at its file, in place, or refuse it.

    A mesh must be one :func:`~.meshpaths.mesh_path` allows: inside the robot's package, and
    there. A collision model without a link's geometry would let that link through
    obstacles, so a refused or missing mesh refuses the robot.

    Raises
    ------
    RobotError
        Naming the URDF and the mesh's :class:`~.meshpaths.MeshPath` problem.
    """
    for collision in root.iter("collision"):
        for mesh in collision.iter("mesh"):
            found = mesh_path(mesh.get("filename", ""), urdf.parent)
            if found.path is None:
                where = "; meshes are read only from inside the robot's package" \
                    if found.refused else ""
                raise RobotError(urdf, f"collision mesh {found.problem}{where}")
            mesh.set("filename", os.fspath(found.path))


def robot_geometry(urdf: str | os.PathLike, model: pin.Model) -> pin.GeometryModel:
    """Read the collision geometry of a URDF for its full Pinocchio ``model`` (``read_urdf``).

    Each mesh is replaced by its convex hull (coal's ``buildConvexHull``): a hull contains its
    mesh, so a distance to it is never larger than to the mesh, and coal gives convex shapes
    a signed distance (a penetration depth) and the normal of the witness points, which the
    Jacobian of :meth:`CollisionModel.distances` needs.

    Raises
    ------
    RobotError
        A mesh outside the package (:func:`resolve_meshes`) or geometry that does not parse.
    """
    path = Path(urdf)
    try:
        root = ET.fromstring(path.read_text())
    except (OSError, ET.ParseError) as err:
        raise RobotError(path, f"cannot read the URDF: {err}") from None
    bound_continuous_joints(root)
    resolve_meshes(path, root)
    try:
        with _native_stderr():
            geometry = pin.buildGeomFromUrdfString(model, ET.tostring(root, encoding="unicode"),
                                                   pin.GeometryType.COLLISION)
            for ob in geometry.geometryObjects:
                shape = ob.geometry
                if isinstance(shape, coal.BVHModelBase):
                    shape.buildConvexHull(True, "Qt")
                    ob.geometry = shape.convex
    except (RuntimeError, ValueError) as err:
        raise RobotError(path, f"collision geometry: {err}") from None
    return geometry


class PairDistance(NamedTuple):
    """The distances of the pairs at one posture, and their Jacobians.

    Attributes
    ----------
    distance : array, shape (k,)
        Signed distance of each pair [m] (< 0: penetrating, as far as coal measures it, at
        most :data:`DEEPEST`).
    jacobian : array, shape (k, n)
        d distance / d theta of each pair [m/rad], over the robot's controlled joints.
    environment : array of bool, shape (k,)
        Whether the pair is robot-obstacle (else robot-robot).
    """

    distance: np.ndarray
    jacobian: np.ndarray
    environment: np.ndarray


class MinDistances(NamedTuple):
    """The smallest distances over a trajectory [m] (inf where there is no such pair)."""

    self: float
    environment: float


class NearPairs(NamedTuple):
    """The pairs closer than a distance at one posture (:meth:`CollisionModel.near`).

    Attributes
    ----------
    pairs : array of int, shape (k,)
        The pairs' rows in :attr:`CollisionModel.pair_ids`.
    distance : array, shape (k,)
        Their signed distances [m], as in :class:`PairDistance`.
    jacobian : array, shape (k, n)
        d distance / d theta [m/rad].
    """

    pairs: np.ndarray
    distance: np.ndarray
    jacobian: np.ndarray


class Narrow(NamedTuple):
    """coal's measure of some pairs (:meth:`CollisionModel._narrow`).

    Attributes
    ----------
    distance : array, shape (k,)
        The pairs' signed distances [m], as in :class:`PairDistance`.
    close : array of int, shape (c,)
        The pairs closer than the distance asked for (indices into the k pairs).
    jacobian : array, shape (c, n)
        Their d distance / d theta [m/rad].
    """

    distance: np.ndarray
    close: np.ndarray
    jacobian: np.ndarray


def pair_rows(normal: np.ndarray, p1: np.ndarray, J: np.ndarray, moves: np.ndarray) -> np.ndarray:
    r"""Return the rows (k, n) :math:`n^T J_v + (p_1 \times n)^T J_\omega`, times ``moves``.

    ``normal`` and ``p1`` (k, 3) are coal's normals and first witness points [m], ``J``
    (6, n) the joints' world Jacobian :math:`(J_v; J_\omega)`, ``moves`` (k, n) +1, -1 or 0
    per pair and column (:meth:`CollisionModel._jacobian`). One product of
    :math:`[n, p_1 n^T]` (k, 12) and :math:`[J_v; E J_\omega]` (12, n), E the Levi-Civita
    symbol (:data:`_LEVI_CIVITA`). The same source runs under NumPy and Numba
    (:func:`compiled_pair_rows`).
    """
    k = normal.shape[0]
    outer = (p1.reshape(k, 3, 1) * normal.reshape(k, 1, 3)).reshape(k, 9)
    point = np.concatenate((normal, outer), axis=1)
    lever = np.concatenate((J[:3], _LEVI_CIVITA @ np.ascontiguousarray(J[3:])))
    return moves * (point @ lever)


@functools.cache
def compiled_pair_rows() -> Callable[..., np.ndarray]:
    """:func:`pair_rows` compiled by Numba (cached on disk), else :func:`pair_rows` itself."""
    numba = numba_module()
    return pair_rows if numba is None else numba.njit(cache=True, nogil=True)(pair_rows)


class CollisionModel:
    """A reduced :class:`~.robot.Robot`'s collision geometry, its obstacles and its pairs.

    Build it with :func:`collision_model`. Postures are the robot's controlled joints; the
    locked joints stay where :func:`collision_model` put them.

    Parameters
    ----------
    model : pinocchio.Model
        The URDF's full model.
    geometry : pinocchio.GeometryModel
        Its collision geometry, the robot's ``n_robot`` objects first, then the obstacles
        (fixed to the world).
    posture : array, shape (model.nq,)
        The full configuration; the controlled joints' entries are replaced by each posture.
    joints : sequence of int
        The controlled joints' ids in ``model``, in the robot's order (one dof each).
    n_robot : int
        Number of the robot's own geometry objects.
    """

    def __init__(self, model: pin.Model, geometry: pin.GeometryModel, posture: np.ndarray,
                 joints: Sequence[int], n_robot: int):
        self.model, self.geometry = model, geometry
        self.data, self.geometry_data = model.createData(), geometry.createData()
        self.posture = np.array(posture, dtype=float)
        # the controlled joints' entries in q (rows) and in the Jacobians' columns (1 dof each)
        self.rows = np.array([model.joints[j].idx_q for j in joints], dtype=int)
        self.columns = np.array([model.joints[j].idx_v for j in joints], dtype=int)
        self.joint_ids = tuple(int(j) for j in joints)
        self.n_robot = n_robot
        self._set_pairs()

    def set_pairs(self, pairs: Sequence[tuple[int, int]]) -> None:
        """Check these pairs of geometry objects (indices; self pairs, then environment ones)."""
        self.geometry.removeAllCollisionPairs()
        for a, b in pairs:
            self.geometry.addCollisionPair(pin.CollisionPair(a, b))
        self._set_pairs()

    def _set_pairs(self) -> None:
        pairs = self.geometry.collisionPairs
        self.pair_ids = np.array([[p.first, p.second] for p in pairs], dtype=int).reshape(-1, 2)
        self.environment = self.pair_ids[:, 1] >= self.n_robot
        self.geometry_data = self.geometry.createData()
        self._fresh = self._start_requests()
        self._bounds = BroadPhase.of(self)
        carried = self._bounds.carried
        self._moves = carried[self.pair_ids[:, 1]] - carried[self.pair_ids[:, 0]]
        self._remembered: dict[tuple[float, bytes], NearPairs] = {}

    def _start_requests(self) -> pin.GeometryData:
        """Return a GeometryData whose distance requests start every GJK alike (module docstring).

        coal starts GJK from a request's cached guess and support vertices and writes each
        query's own back into the request: :meth:`_narrow` restores these requests first. The
        guess is coal's default; the support vertices those of a query at :attr:`posture`.
        """
        start = self.geometry.createData()
        for request in start.distanceRequests:
            request.gjk_tolerance = GJK_TOLERANCE
            request.epa_tolerance = GJK_TOLERANCE
            request.gjk_initial_guess = coal.GJKInitialGuess.CachedGuess
        self.geometry_data.distanceRequests = start.distanceRequests
        pin.updateGeometryPlacements(self.model, self.data, self.geometry, self.geometry_data,
                                     self.posture)
        for i, request in enumerate(start.distanceRequests):
            result = pin.computeDistance(self.geometry, self.geometry_data, i)
            request.cached_support_func_guess = result.cached_support_func_guess
        return start

    def keep_pairs(self, keep: np.ndarray) -> None:
        """Check only the pairs where ``keep`` (n_pairs,) is True."""
        self.set_pairs([(int(a), int(b))
                        for (a, b), k in zip(self.pair_ids, keep, strict=True) if k])

    @property
    def n_pairs(self) -> int:
        """Number of pairs checked."""
        return len(self.pair_ids)

    def full_posture(self, theta: np.ndarray) -> np.ndarray:
        """Return the full model's configuration for the controlled angles theta (n,) [rad]."""
        q = self.posture.copy()
        q[self.rows] = theta
        return q

    def distances(self, theta: np.ndarray, within: float = np.inf) -> PairDistance:
        """Each pair's distance at theta (n,) [rad], and its Jacobian (module docstring).

        The Jacobian rows are computed for the pairs closer than ``within`` [m] only (zero
        rows for the others; ``within=0``: none).
        """
        self._place(theta)
        dist, close, rows = self._narrow(np.arange(self.n_pairs), within)
        J = np.zeros((self.n_pairs, len(self.columns)))
        J[close] = rows
        return PairDistance(dist, J, self.environment)

    def near(self, theta: np.ndarray, within: float) -> NearPairs:
        """Return the pairs closer than ``within`` [m] at theta (n,) [rad], with their Jacobians.

        The same pairs, distances and Jacobian rows as :meth:`distances` gives for them, but
        coal measures only the pairs whose bounding volumes (:class:`BroadPhase`) are closer
        than ``within``: a pair whose lower bound is farther cannot be closer.

        The answers at the :data:`REMEMBERED` postures asked last are kept and given again (the
        same read-only arrays): a pair's measure depends on the posture alone (module
        docstring).
        """
        theta = np.ascontiguousarray(theta, dtype=float)
        key = (float(within), theta.tobytes())
        found = self._remembered.pop(key, None)
        if found is not None:
            self._remembered[key] = found  # the most recent
            return found
        self._place(theta)
        candidates = np.flatnonzero(self._bounds.lower_bounds(self) <= within)
        dist, close, rows = self._narrow(candidates, within)
        found = NearPairs(candidates[close], dist[close], rows)
        for array in found:
            array.setflags(write=False)
        if len(self._remembered) >= REMEMBERED:
            del self._remembered[next(iter(self._remembered))]
        self._remembered[key] = found
        return found

    def forget(self) -> None:
        """Drop the postures :meth:`near` remembers: its next answers are measured afresh."""
        self._remembered.clear()

    def lower_bounds(self, theta: np.ndarray) -> np.ndarray:
        """Return the broad phase's lower bounds (n_pairs,) [m] on the distances at theta (n,).

        Each is at most the pair's distance when the pair is apart, and at most 0 when it
        penetrates (:class:`BroadPhase`).
        """
        self._place(theta)
        return self._bounds.lower_bounds(self)

    def _place(self, theta: np.ndarray) -> None:
        """Forward kinematics, joint Jacobians and geometry placements at theta (n,) [rad]."""
        q = self.full_posture(np.asarray(theta, dtype=float))
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.geometry, self.geometry_data)

    def _narrow(self, pairs: np.ndarray, within: float) -> Narrow:
        """Return coal's distances of the pairs (k,), and the rows of those closer than ``within``.

        The pairs are placed by :meth:`_place`. Only the pairs closer than ``within`` [m] have
        their witness points and normals read, and their Jacobian rows computed
        (:meth:`_jacobian`).
        """
        geom, gdata = self.geometry, self.geometry_data
        gdata.distanceRequests = self._fresh.distanceRequests  # coal's default guesses
        measure = pin.computeDistance
        results = [measure(geom, gdata, i) for i in pairs.tolist()]
        dist = np.fromiter(map(_MIN_DISTANCE, results), dtype=float, count=len(results))
        np.maximum(dist, -DEEPEST, out=dist)
        close = np.flatnonzero(dist < within)
        chosen = [results[i] for i in close.tolist()]
        return Narrow(dist, close, self._jacobian(pairs[close], chosen))

    def _jacobian(self, pairs: np.ndarray, results: Sequence[coal.DistanceResult]) -> np.ndarray:
        r"""Return d distance / d theta (k, n) of the pairs (k,) from coal's results (k,).

        The pairs are placed by :meth:`_place`. With coal's normal n and first witness point
        :math:`p_1` (the second is :math:`p_2 = p_1 + d\,n`, coal's convention) and the joints'
        world Jacobian :math:`(J_v; J_\omega)` (the velocity of the point at the world's
        origin, Pinocchio's ``data.J``), a point p of a body moves with
        :math:`J_p = J_v - [p]_\times J_\omega` over the columns of the joints that carry it
        (the module docstring's :math:`J_p` in other coordinates), so
        :math:`n^T J_p = n^T J_v + (p \times n)^T J_\omega`. As :math:`p_2 - p_1 = d\,n`,
        :math:`p_2 \times n = p_1 \times n`: the row is that of :math:`p_1` over the columns
        that move the second object less those that move the first.

        The rows of all pairs are one product: :math:`(p_1 \times n)^T J_\omega =
        \sum_{ab} p_{1a} n_b\, (E J_\omega)_{ab}` with the Levi-Civita symbol E
        (:data:`_LEVI_CIVITA`), so :math:`[n, p_1 n^T]` (k, 12) times
        :math:`[J_v; E J_\omega]` (12, n).
        """
        k = len(results)
        normal = np.array(list(map(_NORMAL, results))).reshape(k, 3)
        p1 = np.array(list(map(_POINT1, results))).reshape(k, 3)
        rows = compiled_pair_rows()
        return rows(normal, p1, self.data.J[:, self.columns], self._moves[pairs])

    def min_distances(self, thetas: np.ndarray) -> MinDistances:
        """Return the smallest self and environment distances [m] over postures (N, n) [rad].

        The check of a dispatched trajectory: every sample, every pair.
        """
        lo_self = lo_env = np.inf
        for theta in np.atleast_2d(np.asarray(thetas, dtype=float)):
            d = self.distances(theta, within=0.0).distance
            if (~self.environment).any():
                lo_self = min(lo_self, float(d[~self.environment].min()))
            if self.environment.any():
                lo_env = min(lo_env, float(d[self.environment].min()))
        return MinDistances(lo_self, lo_env)


def moving_joints(model: pin.Model, joint: int, controlled: set[int]) -> frozenset[int]:
    """Return the controlled joints that move a body carried by ``joint`` (its support)."""
    return frozenset(j for j in model.supports[joint] if j in controlled)


def srdf_pairs(srdf: str | os.PathLike) -> set[frozenset[str]]:
    """Read the link pairs an SRDF's ``disable_collisions`` names.

    Raises
    ------
    InputError
        Naming ``--srdf`` when the file is missing or does not parse.
    """
    try:
        root = ET.fromstring(Path(srdf).read_text())
    except (OSError, ET.ParseError) as err:
        raise InputError(srdf, f"cannot read the SRDF: {err}") from None
    return {frozenset((e.get("link1", ""), e.get("link2", "")))
            for e in root.iter("disable_collisions")}


def collision_pairs(model: CollisionModel, controlled: set[int], reference: np.ndarray,
                    disabled: set[frozenset[str]], touching: float = 0.0) -> list[tuple[int, int]]:
    """Set the pairs to check (module docstring): self pairs, then robot-obstacle pairs.

    Pairs closer than ``touching`` [m] at the posture ``reference`` (n,) [rad] are dropped.
    """
    geom, pin_model = model.geometry, model.model
    objects = geom.geometryObjects
    n_robot = model.n_robot
    moves = [moving_joints(pin_model, o.parentJoint, controlled) for o in objects[:n_robot]]
    link = [pin_model.frames[o.parentFrame].name for o in objects[:n_robot]]
    candidates = []
    for a in range(n_robot):
        ja = objects[a].parentJoint
        for b in range(a + 1, n_robot):
            jb = objects[b].parentJoint
            if (ja == jb or pin_model.parents[ja] == jb or pin_model.parents[jb] == ja
                    or moves[a] == moves[b] or frozenset((link[a], link[b])) in disabled):
                continue
            candidates.append((a, b))
        if moves[a]:
            candidates.extend((a, b) for b in range(n_robot, len(objects)))
    model.set_pairs(candidates)
    close = model.distances(reference, within=0.0).distance <= touching
    model.keep_pairs(~close)
    return [pair for pair, t in zip(candidates, close, strict=True) if not t]


def collision_model(urdf: str | os.PathLike, robot: Robot, locked: Mapping[str, float],
                    obstacles: Sequence[Obstacle] = (), srdf: str | os.PathLike | None = None,
                    reference: np.ndarray | None = None, touching: float = 0.0) -> CollisionModel:
    """Build the collision model of a (reduced) robot placed from ``urdf``.

    Parameters
    ----------
    urdf : path-like
        The robot's URDF (its ``<collision>`` elements).
    robot : Robot
        The controlled robot (its joints by name are the postures' columns).
    locked : mapping of str to float
        The other joints' angles [rad or m] (:attr:`..imitate.onrobot.Placement.locked`; NaN
        or missing: the neutral configuration).
    obstacles : sequence of Obstacle
    srdf : path-like, optional
        Its ``disable_collisions`` pairs are not checked.
    reference : array, shape (robot.n,), optional
        The posture at which pairs already touching are dropped [rad]; default the middle of
        the joint ranges.
    touching : float
        Pairs closer than this at ``reference`` count as touching [m] (the controller's
        safety margin: a pair it could not keep at the margin from the start).

    Raises
    ------
    RobotError, InputError
        A refused mesh (:func:`resolve_meshes`), an unreadable SRDF.
    """
    from .robot import read_urdf

    model = read_urdf(urdf)
    geometry = robot_geometry(urdf, model)
    n_robot = len(geometry.geometryObjects)
    for ob in obstacles:
        geometry.addGeometryObject(pin.GeometryObject(
            ob.name, 0, 0, pin.SE3(np.eye(3), np.array(ob.center)), ob.geometry()))
    q = pin.neutral(model)
    for name, value in locked.items():
        j = model.getJointId(name)
        if j < model.njoints and model.joints[j].nq == 1 and np.isfinite(value):
            q[model.joints[j].idx_q] = value
    ids = [model.getJointId(name) for name in robot.joint_names]
    collision = CollisionModel(model, geometry, q, ids, n_robot)
    reference = robot.middle() if reference is None else np.asarray(reference, dtype=float)
    disabled = srdf_pairs(srdf) if srdf is not None else set()
    collision_pairs(collision, set(ids), reference, disabled, touching)
    return collision
