r"""The broad phase of a collision model: cheap lower bounds on its pairs' distances.

A pair whose bound is farther than the distance asked for cannot be closer, so coal need not
measure it (:meth:`.collision.CollisionModel.near`). Each object is bounded by a sphere about
the centre of its local AABB and by that AABB turned with it (an oriented box), fixed to the
deepest controlled joint that carries it (:class:`BroadPhase`), so that a posture's bounds
need only the controlled joints' world placements.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

from ..fast import numba_module

if TYPE_CHECKING:
    from .collision import CollisionModel

#: Taken off the box bounds of :func:`box_bounds` [m]: ten times coal's GJK tolerance
#: (:data:`.collision.GJK_TOLERANCE`), so that neither their rounding nor coal's can skip a
#: pair that coal measures within the distance asked for.
BOUND_SLACK = 1e-8


@dataclass(frozen=True)
class BroadPhase:
    """Bounding volumes of a :class:`CollisionModel`'s objects: lower bounds on its pairs' distances.

    Each robot object is bounded by a sphere around the centre of its local AABB
    (``aabb_center``; :func:`bounding_radius`), fixed to the deepest controlled joint that
    carries it; an obstacle box by itself; any other obstacle by its sphere. A pair's bound is
    the distance between its two spheres (the sphere of the first and the box of the second),
    never more than coal's distance of the two objects when they are apart, since each sphere
    contains its object (and at most 0 when they penetrate).

    With Numba (the ``fast`` extra) the bound is tighter, by :func:`box_bounds` compiled: each
    object is also bounded by its local AABB turned with it (an oriented box), and a pair's
    bound is the largest of its spheres' distance, each sphere's distance to the other's box,
    and the gaps between the two boxes along each box's three axes (separating axes: the
    projections of two sets on a unit axis are never farther apart than the sets), less
    :data:`BOUND_SLACK`.

    Build it with :meth:`of`; what does not change between postures is computed there once.

    Attributes
    ----------
    carried : array, shape (n_objects, n)
        1 where the controlled joint (column) moves the object, else 0.
    joints : array of int, shape (j,)
        The controlled joints that carry a sphere (Pinocchio ids).
    moving : array of int, shape (k,)
        The objects the controlled joints move.
    joint_of : array of int, shape (k,)
        Each moving object's joint, an index into ``joints``.
    local : array, shape (k, 4)
        Each moving object's sphere centre in its joint's frame [m], homogeneous.
    centres : array, shape (n_objects, 3)
        The spheres' centres in the world [m] (the moving ones' are replaced at each posture).
    first, second : array of int, shape (n_pairs,)
        The pairs' objects.
    reach : array, shape (n_pairs,)
        The first's radius plus the second's (the second's 0 when it is a box) [m].
    box_pairs : array of int, shape (b,)
        The pairs whose second object is a box.
    box_frame : array, shape (b, 3, 3)
        That box's orientation in the world (columns: its axes).
    half : array, shape (b, 3)
        Its half sides [m].
    boxes : array, shape (n_objects, 8)
        Each object's joint (an index into ``joints``; -1: not moved), the centre of its
        local AABB (in that joint's frame, else in the world) and its half sides [m], and its
        sphere's radius [m] (:func:`box_bounds`).
    axes : array, shape (n_objects, 3, 3)
        The axes of each object's AABB (columns), in its joint's frame, else in the world.
    pairs : array of int, shape (n_pairs, 2)
        ``first`` and ``second`` side by side.
    """

    carried: np.ndarray
    joints: np.ndarray
    moving: np.ndarray
    joint_of: np.ndarray
    local: np.ndarray
    centres: np.ndarray
    first: np.ndarray
    second: np.ndarray
    reach: np.ndarray
    box_pairs: np.ndarray
    box_frame: np.ndarray
    half: np.ndarray
    boxes: np.ndarray
    axes: np.ndarray
    pairs: np.ndarray

    @classmethod
    def of(cls, collision: CollisionModel) -> BroadPhase:
        """Bound the objects and pairs of ``collision`` (placed at its ``posture``).

        Fills each shape's local AABB, coal's cache (``computeLocalAABB``), where it is not yet.
        """
        model, geom = collision.model, collision.geometry
        data, gdata = model.createData(), geom.createData()
        pin.updateGeometryPlacements(model, data, geom, gdata, collision.posture)
        controlled = list(collision.joint_ids)
        objects = geom.geometryObjects
        carried = np.array([[float(j in model.supports[o.parentJoint]) for j in controlled]
                            for o in objects]).reshape(len(objects), len(controlled))
        radius, centres = np.empty(len(objects)), np.empty((len(objects), 3))
        boxes, axes = np.empty((len(objects), 8)), np.empty((len(objects), 3, 3))
        moving, anchor, local = [], [], []
        for g, ob in enumerate(objects):
            shape = ob.geometry
            if shape.aabb_radius < 0:  # not computed yet
                shape.computeLocalAABB()
            radius[g] = bounding_radius(shape)
            centres[g] = gdata.oMg[g].act(np.asarray(shape.aabb_center))
            extent = np.asarray(shape.aabb_local.max_) - np.asarray(shape.aabb_local.min_)
            boxes[g] = [-1.0, *centres[g], *(extent / 2 + _swept_radius(shape)), radius[g]]
            axes[g] = gdata.oMg[g].rotation
            if carried[g].any():
                deepest = max((j for j, on in zip(controlled, carried[g], strict=True) if on),
                              key=lambda j: len(model.supports[j]))
                moving.append(g)
                anchor.append(deepest)
                local.append([*data.oMi[deepest].actInv(centres[g]), 1.0])
                boxes[g, 1:4] = local[-1][:3]
                axes[g] = data.oMi[deepest].rotation.T @ axes[g]
        joints = np.array(sorted(set(anchor)), dtype=int)
        joint_of = np.searchsorted(joints, np.array(anchor, dtype=int))
        boxes[moving, 0] = joint_of
        a, b = collision.pair_ids[:, 0], collision.pair_ids[:, 1]
        box = np.array([isinstance(ob.geometry, coal.Box) and g >= collision.n_robot
                        for g, ob in enumerate(objects)], dtype=bool)
        box_pairs = np.flatnonzero(box[b])
        frames = np.array([gdata.oMg[int(g)].rotation for g in b[box_pairs]]).reshape(-1, 3, 3)
        half = np.array([objects[int(g)].geometry.halfSide for g in b[box_pairs]]).reshape(-1, 3)
        for k in np.flatnonzero(box).tolist():
            centres[k] = gdata.oMg[k].translation
        return cls(carried, joints, np.array(moving, dtype=int), joint_of,
                   np.array(local).reshape(-1, 4), centres, a, b,
                   radius[a] + np.where(box[b], 0.0, radius[b]), box_pairs, frames, half,
                   boxes, axes, np.ascontiguousarray(collision.pair_ids, dtype=np.int64))

    def placements(self, collision: CollisionModel) -> np.ndarray:
        """Return the world placements (j, 4, 4) of ``joints`` at ``collision.data``'s posture."""
        oMi = collision.data.oMi
        return np.array([oMi[j].homogeneous for j in self.joints.tolist()]).reshape(-1, 4, 4)

    def lower_bounds(self, collision: CollisionModel) -> np.ndarray:
        """Lower bounds (n_pairs,) [m] on the pairs' distances at the posture of ``collision.data``.

        :func:`box_bounds` compiled with Numba, else :meth:`sphere_bounds`.
        """
        kernel = compiled_box_bounds()
        if kernel is None:
            return self.sphere_bounds(collision)
        return kernel(self.placements(collision), self.boxes, self.axes, self.pairs,
                      np.empty(len(self.pairs)))

    def sphere_bounds(self, collision: CollisionModel) -> np.ndarray:
        """Return the spheres' lower bounds (n_pairs,) [m] at ``collision.data``'s posture."""
        placements = self.placements(collision)
        centres = self.centres.copy()
        centres[self.moving] = np.einsum("kij,kj->ki", placements[self.joint_of, :3],
                                         self.local)
        a, b = centres[self.first], centres[self.second]
        a -= b
        gap = np.sqrt(np.einsum("ki,ki->k", a, a))
        if len(self.box_pairs):
            inside = np.einsum("kji,kj->ki", self.box_frame, a[self.box_pairs])
            outside = np.maximum(np.abs(inside) - self.half, 0.0)
            gap[self.box_pairs] = np.sqrt(np.einsum("ki,ki->k", outside, outside))
        return gap - self.reach


def bounding_radius(shape: coal.CollisionGeometry) -> float:
    """Return the radius [m] of a sphere about ``shape.aabb_center`` that contains the shape.

    A convex polyhedron's farthest vertex (plus its swept-sphere radius), else coal's
    ``aabb_radius`` (the sphere through the corners of its local AABB; call
    ``computeLocalAABB`` first).
    """
    if isinstance(shape, coal.ConvexBase) and shape.num_points:
        points = np.asarray(shape.points()) - np.asarray(shape.aabb_center)
        return min(float(np.sqrt((points * points).sum(axis=1).max()))
                   + shape.getSweptSphereRadius(), float(shape.aabb_radius))
    return float(shape.aabb_radius)


def _swept_radius(shape: coal.CollisionGeometry) -> float:
    """Return coal's swept-sphere radius of a shape [m] (0 for those without one)."""
    swept = getattr(shape, "getSweptSphereRadius", None)
    return float(swept()) if swept is not None else 0.0


def box_bounds(placements: np.ndarray, boxes: np.ndarray, axes: np.ndarray, pairs: np.ndarray,
               out: np.ndarray) -> np.ndarray:
    """Write lower bounds on the pairs' distances [m] into ``out`` (n_pairs,) and return it.

    The objects' spheres and oriented boxes of :class:`BroadPhase` (its ``boxes``, ``axes``
    and ``pairs``), placed by the joints' world placements (j, 4, 4): per pair the largest
    of the spheres' distance, each sphere's distance to the other's box, and the gaps between
    the boxes along each box's axes, less :data:`BOUND_SLACK`. Each is at most the distance of
    two objects inside them that are apart, and at most 0 for two that penetrate.

    Written as loops for Numba (:func:`compiled_box_bounds`); without Numba,
    :meth:`BroadPhase.lower_bounds` takes the spheres alone, vectorised.
    """
    n_objects = boxes.shape[0]
    centre = np.empty((n_objects, 3))
    frame = np.empty((n_objects, 3, 3))
    for g in range(n_objects):
        j = int(boxes[g, 0])
        for r in range(3):
            if j < 0:
                centre[g, r] = boxes[g, 1 + r]
                for k in range(3):
                    frame[g, r, k] = axes[g, r, k]
                continue
            M = placements[j]
            centre[g, r] = M[r, 3] + M[r, 0] * boxes[g, 1] + M[r, 1] * boxes[g, 2] \
                + M[r, 2] * boxes[g, 3]
            for k in range(3):
                frame[g, r, k] = M[r, 0] * axes[g, 0, k] + M[r, 1] * axes[g, 1, k] \
                    + M[r, 2] * axes[g, 2, k]
    for p in range(pairs.shape[0]):
        a, b = pairs[p, 0], pairs[p, 1]
        t0 = centre[b, 0] - centre[a, 0]
        t1 = centre[b, 1] - centre[a, 1]
        t2 = centre[b, 2] - centre[a, 2]
        best = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2) - boxes[a, 7] - boxes[b, 7]
        for side in range(2):
            x, y = (a, b) if side == 0 else (b, a)  # x's sphere and box against y's box
            outside = 0.0
            for i in range(3):
                gap = abs(frame[y, 0, i] * t0 + frame[y, 1, i] * t1 + frame[y, 2, i] * t2) \
                    - boxes[y, 4 + i]
                if gap > 0.0:
                    outside += gap * gap
                for k in range(3):
                    gap -= abs(frame[y, 0, i] * frame[x, 0, k] + frame[y, 1, i] * frame[x, 1, k]
                               + frame[y, 2, i] * frame[x, 2, k]) * boxes[x, 4 + k]
                best = max(best, gap)
            best = max(best, np.sqrt(outside) - boxes[x, 7])
        out[p] = best - BOUND_SLACK
    return out


@functools.cache
def compiled_box_bounds() -> Callable[..., np.ndarray] | None:
    """:func:`box_bounds` compiled by Numba (cached on disk), or None without Numba."""
    numba = numba_module()
    return None if numba is None else numba.njit(cache=True, nogil=True)(box_bounds)
