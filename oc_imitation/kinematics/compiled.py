r"""The kinematic chain of a Pinocchio model as arrays, and Numba kernels over it.

The controller of Sec. 2.4 needs, at every step, the end effectors' positions x = f(theta)
(Eq. 1) and their Jacobian J (Eq. 7). :class:`~.robot.Robot` gets them from Pinocchio; this
module gets the same quantities from a kernel compiled by Numba (the optional ``fast`` extra)
over the chain read once from the same ``pinocchio.Model``: one call of a compiled function
per posture, or per batch of postures, instead of one call of each binding per posture and
end effector. Pinocchio stays the reference: a model whose chain the kernel cannot express,
and every install without Numba, runs through Pinocchio.

The chain is a table of entries, each a rigid placement in its parent entry followed by a
one-degree-of-freedom motion: entry 0 is the world, then the joints that move an end effector
(parents before children, as Pinocchio orders them), then one fixed entry per end-effector
frame. A revolute joint of unit axis a at angle q moves by the rotation
:math:`\exp([a]_\times q)` (Rodrigues' formula), a prismatic one by the translation
:math:`a q`. The frame Jacobian in world-aligned axes (Pinocchio's ``LOCAL_WORLD_ALIGNED``)
of a frame at :math:`p_f` has, for a revolute joint of world axis :math:`\omega` through
:math:`p_j`, the column :math:`(p_j \times \omega - p_f \times \omega, \omega)`, and for a
prismatic joint :math:`(\omega, 0)`.

Every product is Pinocchio's, in Pinocchio's order (a revolute joint on a coordinate axis
turns its placement as Pinocchio's revolute transform does, the third column a cross
product), and every 3 x 3 product is summed as Eigen sums it in Pinocchio's x86-64 wheels
(:func:`_dot3`): there, on joints on coordinate axes, x and J are Pinocchio's to the last bit,
so that a run does not depend on which path computed its kinematics. An unaligned axis turns
by Rodrigues' formula, which agrees with Pinocchio's to rounding.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from ..fast import numba_module

#: Kinds of entry of the chain (column :data:`KIND` of :attr:`Chain.entries`).
FIXED, REVOLUTE, PRISMATIC = 0, 1, 2

#: Pinocchio joint models the kernel expresses: kind and unit axis (None: the model's own
#: ``axis``, which must be a unit vector, as the URDF parser makes it). Every other joint model
#: (spherical, planar, free-flyer, translation, universal, helical, ellipsoid, mimic,
#: composite, unbounded revolute) is refused: :func:`chain_of` returns None and the robot runs
#: through Pinocchio.
SUPPORTED_JOINTS: dict[str, tuple[int, tuple[float, float, float] | None]] = {
    "JointModelRX": (REVOLUTE, (1.0, 0.0, 0.0)),
    "JointModelRY": (REVOLUTE, (0.0, 1.0, 0.0)),
    "JointModelRZ": (REVOLUTE, (0.0, 0.0, 1.0)),
    "JointModelRevoluteUnaligned": (REVOLUTE, None),
    "JointModelPX": (PRISMATIC, (1.0, 0.0, 0.0)),
    "JointModelPY": (PRISMATIC, (0.0, 1.0, 0.0)),
    "JointModelPZ": (PRISMATIC, (0.0, 0.0, 1.0)),
    "JointModelPrismaticUnaligned": (PRISMATIC, None),
}

#: Columns of a row of :attr:`Chain.entries`: the rotation (row-major, 0-8) and translation
#: (9-11) of its placement in its parent, its unit axis in its own frame (12-14), then its
#: parent entry, kind, index in q and coordinate axis (0, 1, 2, or -1 for an unaligned one;
#: integers held as floats: the kernels read one array).
PARENT, KIND, COLUMN, AXIS_INDEX = 15, 16, 17, 18


class Chain(NamedTuple):
    """The joints that move a robot's end effectors, as the arrays the kernels read.

    Attributes
    ----------
    entries : array, shape (N, 19)
        Per entry its placement in its parent entry, rotation (row-major, 9) and translation
        [m] (3), its unit axis in its own frame (3; zero for a fixed entry), its parent entry
        (-1 for the world), its kind (:data:`FIXED`, :data:`REVOLUTE`, :data:`PRISMATIC`), its
        index in q (-1 for a fixed entry) and the index of its coordinate axis (-1 for an
        unaligned axis or a fixed entry).
    blocks : array of int64, shape (K, 2)
        Per block of three rows of x and J: the frame entry, and 1 for the rotation rows
        (x the frame's position, J the angular rows of its Jacobian), 0 for the position rows.
    n : int
        Number of joints of the model (columns of J).
    """

    entries: np.ndarray
    blocks: np.ndarray
    n: int


def _joint_entry(joint: Any) -> tuple[int, np.ndarray] | None:
    """Return the kind and unit axis of a Pinocchio joint model, or None.

    None where the kernel cannot express the joint: a type not in :data:`SUPPORTED_JOINTS`, or
    an unaligned axis that is not a unit vector (which Pinocchio keeps as it is given).
    """
    kind_axis = SUPPORTED_JOINTS.get(joint.shortname())
    if kind_axis is None or joint.nq != 1 or joint.nv != 1:
        return None
    kind, axis = kind_axis
    a = np.array(axis if axis is not None else joint.extract().axis, dtype=float)
    return (kind, a) if abs(float(a @ a) - 1.0) <= 1e-12 else None


def _entry(M: pin.SE3, axis: np.ndarray, parent: int, kind: int, column: int) -> np.ndarray:
    """Return one row of :attr:`Chain.entries`."""
    on = np.flatnonzero(axis == 1.0)
    aligned = int(on[0]) if len(on) == 1 and np.count_nonzero(axis) == 1 else -1
    return np.concatenate([M.rotation.ravel(), M.translation, axis, [parent, kind, column, aligned]])


def chain_of(model: pin.Model, frame_ids: Sequence[int], angular: Sequence[int]) -> Chain | None:
    """Read the chain of ``frame_ids`` from ``model``, or None if a joint of it is not supported.

    Parameters
    ----------
    model : pinocchio.Model
        The robot (possibly reduced: locked joints are part of the placements).
    frame_ids : sequence of int
        End-effector frames, in the order of their position rows.
    angular : sequence of int
        Indices into ``frame_ids`` whose angular Jacobian rows (and rotation) follow the
        position rows, in this order.

    Returns
    -------
    Chain or None
        None when a joint that moves one of the frames is not in :data:`SUPPORTED_JOINTS`.
    """
    joints = sorted({int(j) for f in frame_ids
                     for j in model.supports[model.frames[f].parentJoint] if j > 0})
    entry = {0: 0}
    rows = [_entry(pin.SE3.Identity(), np.zeros(3), -1, FIXED, -1)]
    for j in joints:
        kind_axis = _joint_entry(model.joints[j])
        if kind_axis is None:
            return None
        kind, axis = kind_axis
        entry[j] = len(rows)
        rows.append(_entry(model.jointPlacements[j], axis, entry[int(model.parents[j])], kind,
                           int(model.idx_qs[j])))
    frames = []
    for f in frame_ids:
        frame = model.frames[f]
        frames.append(len(rows))
        rows.append(_entry(frame.placement, np.zeros(3), entry[int(frame.parentJoint)], FIXED, -1))
    blocks = [(e, 0) for e in frames] + [(frames[k], 1) for k in angular]
    return Chain(np.array(rows), np.array(blocks, dtype=np.int64).reshape(-1, 2), int(model.nv))


def _placement_times_motion(entries: np.ndarray, i: int, angle: float, local: np.ndarray) -> None:
    """Write entry ``i``'s placement in its parent times its motion at ``angle`` into ``local``.

    ``local`` receives the rotation (row-major, 0-8), then the translation [m] (9-11).

    On a coordinate axis k a revolute joint keeps column k of the placement's rotation, mixes
    the next one as cos * m_(k+1) + sin * m_(k+2), and takes the last as the cross product of
    the first two: Pinocchio's product with its revolute transform, rounding included. An
    unaligned axis a turns by exp([a] angle) = a a^T + cos (I - a a^T) + sin [a].
    """
    kind, k = int(entries[i, KIND]), int(entries[i, AXIS_INDEX])
    ax, ay, az = entries[i, 12], entries[i, 13], entries[i, 14]
    if kind == REVOLUTE and k >= 0:
        co, si = np.cos(angle), np.sin(angle)
        k1, k2 = (k + 1) % 3, (k + 2) % 3
        for r in range(3):
            local[3 * r + k] = entries[i, 3 * r + k]
            local[3 * r + k1] = co * entries[i, 3 * r + k1] + si * entries[i, 3 * r + k2]
        for r in range(3):  # column k2 = column k x column k1
            r1, r2 = (r + 1) % 3, (r + 2) % 3
            local[3 * r + k2] = (local[3 * r1 + k] * local[3 * r2 + k1]
                                 - local[3 * r2 + k] * local[3 * r1 + k1])
    elif kind == REVOLUTE:
        co, si = np.cos(angle), np.sin(angle)
        a = (ax, ay, az)
        skew = ((0.0, -az, ay), (az, 0.0, -ax), (-ay, ax, 0.0))
        turn = np.empty(9)
        for j in range(3):
            for c in range(3):
                aa = a[j] * a[c]
                turn[3 * j + c] = aa + co * ((1.0 if j == c else 0.0) - aa) + si * skew[j][c]
        for r in range(3):
            for c in range(3):
                local[3 * r + c] = _dot3(entries[i, 3 * r], entries[i, 3 * r + 1], entries[i, 3 * r + 2],
                                         turn[c], turn[3 + c], turn[6 + c], r)
    else:
        for c in range(9):
            local[c] = entries[i, c]
    shift = angle if kind == PRISMATIC else 0.0
    for r in range(3):
        local[9 + r] = entries[i, 9 + r] + _dot3(entries[i, 3 * r], entries[i, 3 * r + 1],
                                                 entries[i, 3 * r + 2], ax * shift, ay * shift,
                                                 az * shift, r)


def _dot3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float, row: int) -> float:
    """Row ``row`` of a 3 x 3 product, summed as Eigen sums it in Pinocchio's build.

    Rows 0 and 1 (one SSE2 packet) sum left to right, row 2 (the scalar remainder) as
    a0 b0 + (a1 b1 + a2 b2): the rounding of the products of Pinocchio's x86-64 wheels
    (``tests/test_compiled_kinematics.py`` checks it bit for bit where it holds).
    """
    if row < 2:
        return (a0 * b0 + a1 * b1) + a2 * b2
    return a0 * b0 + (a1 * b1 + a2 * b2)


def _world_placements(q: np.ndarray, entries: np.ndarray, world: np.ndarray) -> None:
    """Write every entry's placement in the world into ``world``, shape (N, 15).

    Per entry its rotation (row-major) and translation [m] in the world and, for a joint, its
    axis in the world; entry 0 (the world) is left as it is. Parents come before children.
    The products are Pinocchio's, in its order and with its sums (:func:`_dot3`): the
    parent's placement in the world times :func:`_placement_times_motion`, so that on a chain
    of joints on coordinate axes x and J are Pinocchio's to the last bit.
    """
    local = np.empty(12)
    for i in range(1, entries.shape[0]):
        parent, kind = int(entries[i, PARENT]), int(entries[i, KIND])
        _placement_times_motion(entries, i, q[int(entries[i, COLUMN])] if kind != FIXED else 0.0,
                                local)
        for r in range(3):
            a0, a1, a2 = world[parent, 3 * r], world[parent, 3 * r + 1], world[parent, 3 * r + 2]
            for c in range(3):
                world[i, 3 * r + c] = _dot3(a0, a1, a2, local[c], local[3 + c], local[6 + c], r)
            world[i, 9 + r] = world[parent, 9 + r] + _dot3(a0, a1, a2, local[9], local[10],
                                                           local[11], r)
        for r in range(3):
            world[i, 12 + r] = _dot3(world[i, 3 * r], world[i, 3 * r + 1], world[i, 3 * r + 2],
                                     entries[i, 12], entries[i, 13], entries[i, 14], r)


def _frame_jacobian(entries: np.ndarray, world: np.ndarray, e: int, angular: bool,
                    J: np.ndarray, row: int) -> None:
    """Write three rows of the Jacobian of frame entry ``e`` into ``J[row:row + 3]``.

    The position rows (or, ``angular``, the angular rows) in world-aligned axes; the columns
    of joints that do not move the frame are zero. A revolute joint's position column is
    Pinocchio's p_joint x omega - p_frame x omega (its spatial column at the world's origin,
    shifted to the frame).
    """
    for r in range(row, row + 3):
        for col in range(J.shape[1]):
            J[r, col] = 0.0
    fx, fy, fz = world[e, 9], world[e, 10], world[e, 11]
    i = int(entries[e, PARENT])
    while i > 0:
        kind, col = int(entries[i, KIND]), int(entries[i, COLUMN])
        wx, wy, wz = world[i, 12], world[i, 13], world[i, 14]
        if kind == REVOLUTE and angular:
            J[row, col], J[row + 1, col], J[row + 2, col] = wx, wy, wz
        elif kind == REVOLUTE:
            px, py, pz = world[i, 9], world[i, 10], world[i, 11]
            J[row, col] = (py * wz - pz * wy) - (fy * wz - fz * wy)
            J[row + 1, col] = (pz * wx - px * wz) - (fz * wx - fx * wz)
            J[row + 2, col] = (px * wy - py * wx) - (fx * wy - fy * wx)
        elif kind == PRISMATIC and not angular:
            J[row, col], J[row + 1, col], J[row + 2, col] = wx, wy, wz
        i = int(entries[i, PARENT])


def _stack(q: np.ndarray, entries: np.ndarray, blocks: np.ndarray, world: np.ndarray,
           x: np.ndarray, J: np.ndarray, rotations: np.ndarray) -> None:
    """Write the blocks' rows of x (3K,) and J (3K, n), and their rotations (K, 3, 3)."""
    _world_placements(q, entries, world)
    for b in range(blocks.shape[0]):
        e = blocks[b, 0]
        for r in range(3):
            x[3 * b + r] = world[e, 9 + r]
            for c in range(3):
                rotations[b, r, c] = world[e, 3 * r + c]
        _frame_jacobian(entries, world, e, blocks[b, 1] == 1, J, 3 * b)


def _new_world(n_entries: int) -> np.ndarray:
    """World placements of the chain's entries, entry 0 (the world) the identity."""
    world = np.zeros((n_entries, 15))
    world[0, 0] = world[0, 4] = world[0, 8] = 1.0
    return world


def _stack_one(q: np.ndarray, entries: np.ndarray, blocks: np.ndarray, x: np.ndarray,
               J: np.ndarray, rotations: np.ndarray) -> None:
    """:func:`_stack` of one posture q (n,)."""
    _stack(q, entries, blocks, _new_world(entries.shape[0]), x, J, rotations)


def _stack_batch(q: np.ndarray, entries: np.ndarray, blocks: np.ndarray, x: np.ndarray,
                 J: np.ndarray, rotations: np.ndarray) -> None:
    """:func:`_stack` of every row of q (B, n) into x (B, 3K), J (B, 3K, n), rotations (B, K, 3, 3)."""
    world = _new_world(entries.shape[0])
    for b in range(q.shape[0]):
        _stack(q[b], entries, blocks, world, x[b], J[b], rotations[b])


class Kernels(NamedTuple):
    """The compiled kernels: one posture, and a batch of postures."""

    one: Callable[..., None]
    batch: Callable[..., None]


@functools.cache
def kernels() -> Kernels | None:
    """Compile the kernels (Numba, cached on disk), or None when Numba is missing or disabled.

    Compiled on the first call that uses them (a few seconds once, then loaded from Numba's
    on-disk cache); ``OC_IMITATION_NUMBA=0`` disables them (:mod:`oc_imitation.fast`).
    """
    numba = numba_module()
    if numba is None:
        return None
    from numba.extending import register_jitable
    for inner in (_dot3, _placement_times_motion, _world_placements, _frame_jacobian, _stack, _new_world):
        register_jitable(inner)
    jit = numba.njit(cache=True, nogil=True)
    return Kernels(jit(_stack_one), jit(_stack_batch))


class CompiledKinematics:
    """Forward kinematics and frame Jacobians of a :class:`Chain` through the compiled kernels.

    Build it with :meth:`of`. Like Pinocchio's ``Data``, it holds a scratch array that every
    call overwrites: give each thread its own.

    Parameters
    ----------
    chain : Chain
        From :func:`chain_of`.
    compiled : Kernels
        From :func:`kernels`.
    """

    def __init__(self, chain: Chain, compiled: Kernels):
        self.chain = chain
        self._one, self._batch = compiled
        self._rows = 3 * chain.blocks.shape[0]
        self._rotations = np.empty((chain.blocks.shape[0], 3, 3))

    @classmethod
    def of(cls, model: pin.Model, frame_ids: Sequence[int],
           angular: Sequence[int]) -> CompiledKinematics | None:
        """Return the kernels over the chain of ``frame_ids`` (:func:`chain_of`), or None.

        None when Numba is missing or disabled, or a joint of the chain is not supported.
        """
        compiled = kernels()
        chain = None if compiled is None else chain_of(model, frame_ids, angular)
        return None if chain is None or compiled is None else cls(chain, compiled)

    def stack(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the blocks' rows of x, J and their rotations at one posture.

        Parameters
        ----------
        q : array, shape (n,)
            Posture [rad or m], float64 and contiguous.

        Returns
        -------
        x : array, shape (3K,)
            Frame positions [m] (also in the rotation blocks' rows).
        J : array, shape (3K, n)
            Position rows of the frame Jacobians, then the angular rows of the rotation
            blocks, in world-aligned axes.
        rotations : array, shape (K, 3, 3)
            Each block's frame rotation in the world; a scratch array of this object,
            overwritten by the next call.
        """
        x, J = np.empty(self._rows), np.empty((self._rows, self.chain.n))
        self._one(q, self.chain.entries, self.chain.blocks, x, J, self._rotations)
        return x, J, self._rotations

    def stack_batch(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return :meth:`stack` of every row of q, array, shape (B, n), float64 and C-ordered.

        Returns x (B, 3K), J (B, 3K, n) and rotations (B, K, 3, 3), all fresh.
        """
        B = q.shape[0]
        x, J = np.empty((B, self._rows)), np.empty((B, self._rows, self.chain.n))
        rotations = np.empty((B, self.chain.blocks.shape[0], 3, 3))
        self._batch(q, self.chain.entries, self.chain.blocks, x, J, rotations)
        return x, J, rotations

