"""Robots from URDF, through Pinocchio: joint limits, hand positions and their Jacobian.

The controller of Sec. 2.4 needs, at each step, the stacked 3-D positions x of the
end effectors and the position Jacobian J of Eq. 7 (shape ``(3E, n)``: m x n, see the
"4 x 3" slip noted in :mod:`oc_imitation.control.lagrange`). A robot built with
``orientations`` stacks after them, for each of those frames, its rotation vector
r = log3(R) in the base frame and the rows dr/dq = Jr^-1(r) R^T J_omega (Pinocchio's
``Jlog3``, the inverse right Jacobian of SO(3), times the angular rows J_omega of the frame
Jacobian in world-aligned axes): the orientation rows the ``orientation`` signals set. A
frame given a reference rotation R_ref stacks r = log3(R_ref^T R) instead, its orientation
seen from R_ref (0 there), with the rows Jr^-1(r) R^T J_omega: a held orientation is then
far from the half turn at which a rotation vector flips.

Where Numba (the ``fast`` extra) is installed and every joint that moves an end effector is
revolute or prismatic, :meth:`Robot.forward`, :meth:`Robot.forward_and_jacobian` and its batch take x and J from the
compiled kernel of :mod:`.compiled` over the same model (Pinocchio's products in Pinocchio's
order: the same x and J, to the last bit on joints on coordinate axes with Pinocchio's x86-64
wheels), and the rotation vectors and their rows from its rotations and angular Jacobian rows
through the same Pinocchio functions. ``Robot(..., compiled=False)`` (or
``OC_IMITATION_NUMBA=0``) runs every call through Pinocchio, the reference.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..demonstrations.kinds import FRAME_ROWS
from ..exceptions import RobotError
from .compiled import Chain, CompiledKinematics

_compute_joint_jacobians = pin.computeJointJacobians
_update_frame_placement = pin.updateFramePlacement
_get_frame_jacobian = pin.getFrameJacobian
_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_log3, _jlog3 = pin.log3, pin.Jlog3


def _rotation_rows(ref_T: np.ndarray, R: np.ndarray,
                   J_omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation vector of a frame seen from its reference, and its rows of J.

    Parameters
    ----------
    ref_T : array, shape (3, 3)
        R_ref^T (the identity for the base frame).
    R : array, shape (3, 3)
        The frame's rotation in the base frame.
    J_omega : array, shape (3, n)
        Angular rows of the frame's Jacobian in world-aligned axes.

    Returns
    -------
    r : array, shape (3,)
        log3(R_ref^T R) [rad].
    rows : array, shape (3, n)
        dr/dq = Jlog3(R_ref^T R) R^T J_omega.
    """
    seen = ref_T @ R
    return _log3(seen), _jlog3(seen) @ R.T @ J_omega


def _rotation_rows_batch(ref_T: np.ndarray, R: np.ndarray,
                         J_omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return :func:`_rotation_rows` of a stack of rotations.

    Pinocchio's log3 and Jlog3 of one rotation at a time, the products for the whole stack:
    R, shape (B, 3, 3), and J_omega, shape (B, 3, n), give r (B, 3) [rad] and rows (B, 3, n).
    """
    seen = ref_T @ R
    r = np.array([_log3(s) for s in seen]).reshape(-1, 3)
    jlog = np.array([_jlog3(s) for s in seen]).reshape(-1, 3, 3)
    return r, jlog @ R.transpose(0, 2, 1) @ J_omega


@contextlib.contextmanager
def _native_stderr() -> Iterator[list[str]]:
    """Capture what C++ code writes to stderr.

    Capture what C++ code writes to file descriptor 2 (urdfdom prints its parse errors
    there, which would break the one-line error of the command line).

    Yields a list that holds the captured text once the ``with`` block has ended.
    """
    captured: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            captured.append(tmp.read().decode("utf-8", "replace"))


#: Range [rad] a continuous (unbounded revolute) joint is held in when its URDF ``<limit>``
#: gives no ``lower < upper`` of its own: one half turn either way of zero, every
#: orientation of the joint once.
CONTINUOUS_RANGE = (-np.pi, np.pi)


def bound_continuous_joints(root: ET.Element) -> dict[str, tuple[float, float]]:
    """Make a URDF's continuous joints revolute with limits.

    Make every continuous joint of a URDF tree a revolute one with position limits, in
    place, and return their limits [rad] by joint name.

    Pinocchio models a continuous joint by (cos, sin) of its angle (two configuration
    variables for one velocity), which the controller's bounds and joint ranges (one angle a
    joint) cannot hold. The joint keeps its axis, origin and velocity limit; its range is
    the URDF's own ``<limit lower upper>`` where it gives one (the URDF format ignores it for
    a continuous joint, but vendors write it: the Kinova arms give +-2 pi), else
    :data:`CONTINUOUS_RANGE`. A motion that needs more than that range is stopped at its end,
    as at any joint limit.
    """
    bounded: dict[str, tuple[float, float]] = {}
    for joint in root.iter("joint"):
        if joint.get("type") != "continuous":
            continue
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit", effort="0", velocity="0")
        try:
            lo, hi = float(limit.get("lower", "nan")), float(limit.get("upper", "nan"))
        except ValueError:
            lo = hi = float("nan")
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            lo, hi = CONTINUOUS_RANGE
        limit.set("lower", repr(lo))
        limit.set("upper", repr(hi))
        joint.set("type", "revolute")
        bounded[joint.get("name", "")] = (lo, hi)
    return bounded


def continuous_joint_limits(path: str | os.PathLike) -> dict[str, tuple[float, float]]:
    """Return the limits given to a URDF's continuous joints.

    Return the limits [rad] :func:`read_urdf` gives the continuous joints of a URDF, by name
    (empty for a file that does not parse: :func:`read_urdf` says why).
    """
    try:
        return bound_continuous_joints(ET.fromstring(Path(path).read_text()))
    except (OSError, ET.ParseError):
        return {}


def urdf_tree(path: str | os.PathLike) -> ET.Element:
    """Parse a URDF's XML tree with expat.

    No external entity is fetched, and an entity expansion beyond expat's amplification
    limit (a "billion laughs") is refused.

    Raises
    ------
    RobotError
        The file cannot be read or is not well-formed XML (the parser's reason).
    """
    try:
        return ET.fromstring(Path(path).read_bytes())  # expat reads the declared encoding
    except ET.ParseError as exc:
        why = re.sub(r": line \d+, column \d+$", "", str(exc))
        raise RobotError(path, f"URDF does not parse (not well-formed XML: {why}); check the "
                         "XML (entities are not expanded, external ones never read)",
                         line=exc.position[0]) from None
    except OSError as exc:
        raise RobotError(path, f"cannot read the URDF ({exc.strerror})") from None


def read_urdf(path: str | os.PathLike) -> pin.Model:
    """Parse a URDF with Pinocchio.

    Parse a URDF with Pinocchio (a fixed base at its root link); continuous joints are
    made revolute within their limits (:func:`bound_continuous_joints`;
    :func:`continuous_joint_limits` says which).

    Raises
    ------
    RobotError
        The file is missing or does not parse (urdfdom's own messages are kept off stderr).
    """
    path = Path(path)
    if not path.is_file():
        raise RobotError(path, "URDF file not found")
    root = urdf_tree(path)  # before urdfdom, whose XML parser has no entity limits
    try:
        with _native_stderr() as native:
            model = pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # Pinocchio raises bare ValueError/RuntimeError
        text = " ".join(f"{native[0]} {exc}".split())
        xml = re.search(r"Error=(\w+)", text)
        line = re.search(r"Line number=(\d+)", text)
        why = xml.group(1) if xml else (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise RobotError(path, f"URDF does not parse ({why}); check the XML and that every "
                         "link and joint is complete", line=int(line.group(1)) if line
                         else None) from None
    if native[0].strip():  # warnings of a URDF that did parse: pass them on
        print(native[0].rstrip(), file=sys.stderr)
    if any(model.joints[j].nq == 2 and model.joints[j].nv == 1 for j in range(1, model.njoints)):
        # urdfdom parsed it: parse it again with those bounded
        bound_continuous_joints(root)
        with _native_stderr():
            model = pin.buildModelFromXML(ET.tostring(root, encoding="unicode"))
    return _unique_frame_names(model)


def _unique_frame_names(model: pin.Model) -> pin.Model:
    """Rename joint frames that share a link's name.

    ``model`` with each joint frame that shares its name with a link's frame renamed
    ``"<name> (joint)"``: URDF allows a joint and a link of the same name (SO-100's
    ``gripper``), and Pinocchio's ``buildReducedModel`` refuses such a model. The name then
    means the link, as in :func:`frame_id`.
    """
    body = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
    for k, frame in enumerate(model.frames):
        if frame.type == pin.FrameType.JOINT and frame.name in body:
            frame.name = f"{frame.name} (joint)"
            model.frames[k] = frame
    return model


def middle_of_range(lower: np.ndarray, upper: np.ndarray, otherwise: np.ndarray) -> np.ndarray:
    """Return the middle of each joint's range.

    ``(lower + upper) / 2``, and ``otherwise`` where a limit is not finite (URDFs write
    "no limit" as +-1.8e308).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        mid = 0.5 * (lower + upper)
        finite = np.isfinite(upper - lower) & np.isfinite(mid)
    return np.where(finite, mid, otherwise)


def frame_id(model: pin.Model, name: str) -> int:
    """Return the index of the frame called ``name``.

    Return the index of the frame called ``name``: its link's (BODY) frame where a URDF gives a
    link and a joint the same name (Pinocchio's ``getFrameId`` refuses such a name without a
    frame type), else the one frame of that name.
    """
    ids = [k for k, f in enumerate(model.frames) if f.name == name]
    if not ids:
        raise KeyError(name)
    body = [k for k in ids if model.frames[k].type == pin.FrameType.BODY]
    return (body or ids)[0]


def chain_joints(model: pin.Model, frame: str) -> list[str]:
    """Return the joints of ``model`` that move ``frame``, from the root to its parent joint."""
    parent = model.frames[frame_id(model, frame)].parentJoint
    return [model.names[j] for j in model.supports[parent] if j > 0]


def reduced_model(model: pin.Model, keep: Sequence[str], q: np.ndarray) -> pin.Model:
    """Lock every joint not in ``keep``.

    ``model`` with every joint not in ``keep`` locked at ``q`` (Pinocchio's
    ``buildReducedModel``); ``model`` itself when nothing is to be locked.

    Parameters
    ----------
    keep : sequence of str
        Joints left free.
    q : array, shape (model.nq,)
        Configuration the locked joints are fixed at.
    """
    names = [model.names[j] for j in range(1, model.njoints)]
    unknown = sorted(set(keep) - set(names))
    if unknown:
        raise ValueError(f"joints {unknown} are not joints of the model")
    lock = [model.getJointId(name) for name in names if name not in keep]
    if not lock:
        return model
    links = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
    if any(model.names[j] in links for j in lock):
        # a locked joint becomes a fixed frame of its name, which Pinocchio then finds twice
        # when a link has that name too (SO-100's gripper): lock it under another name
        model = pin.Model(model)
        for j in lock:
            model.names[j] = f"{model.names[j]} (joint)"
    return pin.buildReducedModel(model, lock, np.asarray(q, dtype=float))


class Robot:
    """A fixed-base robot and a set of end-effector frames.

    Build it with :meth:`from_urdf`. Only the joints of the URDF are variables; the
    base is fixed at the URDF's root.

    Attributes
    ----------
    model : pinocchio.Model
    end_effectors : tuple of str
        Frame names whose positions are stacked, in this order.
    joint_names : list of str
        One per configuration variable (``n`` of them).
    lower, upper : array, shape (n,)
        Joint position limits [rad or m].
    velocity_limit : array, shape (n,)
        Joint velocity limits [rad/s or m/s].
    orientations : tuple of str
        End effectors whose rotation vectors [rad] are stacked after every position, in this
        order (:meth:`orientation_rows`).
    references : dict of str to array, shape (3, 3)
        Orientation frames whose rotation vector is taken from a reference rotation R_ref
        (log3(R_ref^T R)); the others' from the base frame.
    compiled : bool
        Whether x and J come from the compiled kernel (:mod:`.compiled`): asked for (the
        ``compiled`` argument, default True), Numba importable and the chain supported.
        False: every call goes through Pinocchio.
    """

    def __init__(self, model: pin.Model, end_effectors: Sequence[str], source: str | None = None,
                 orientations: Sequence[str] = (),
                 references: Mapping[str, np.ndarray] | None = None, compiled: bool = True):
        if model.nq != model.nv:
            odd = [model.names[j] for j in range(1, model.njoints)
                   if model.joints[j].nq != model.joints[j].nv]
            raise RobotError(source, "only revolute, continuous and prismatic joints can be "
                             f"controlled, not {', '.join(odd)} (more than one degree of "
                             "freedom); make them fixed, or split them into 1-DOF joints")
        self.model = model
        self.data = model.createData()
        self.source = source
        self.end_effectors = tuple(end_effectors)
        if not self.end_effectors:
            raise RobotError(source, "at least one end effector is needed")
        self._frame_ids = []
        for name in self.end_effectors:
            if not model.existFrame(name):
                frames = sorted({f.name for f in model.frames if f.name != "universe"})
                raise RobotError(source, f"no frame named {name!r}; frames are: {', '.join(frames)}")
            self._frame_ids.append(frame_id(model, name))
        # the rows of x and J that each end effector fills, for the hot path
        self._frame_rows = [(slice(FRAME_ROWS * k, FRAME_ROWS * (k + 1)), f)
                            for k, f in enumerate(self._frame_ids)]
        self.orientations = tuple(orientations)
        odd = [f for f in self.orientations if f not in self.end_effectors]
        if odd:
            raise RobotError(source, f"orientation frames {odd} are not end effectors")
        self.references = {f: np.array(R, dtype=float).reshape(3, 3)
                           for f, R in (references or {}).items()}
        E = len(self._frame_ids)
        self._orientation_rows = [
            (slice(FRAME_ROWS * (E + k), FRAME_ROWS * (E + k + 1)),
             self._frame_ids[self.end_effectors.index(f)], self.references.get(f, np.eye(3)).T)
            for k, f in enumerate(self.orientations)]
        self._m_n = (FRAME_ROWS * (E + len(self.orientations)), model.nv)
        self._want_compiled = compiled
        self._kinematics = self._compiled_kinematics()
        self.joint_names = [model.names[j] for j in range(1, model.njoints)]
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        self.velocity_limit = np.array(model.velocityLimit, dtype=float)
        # Pinocchio reads a <limit> without lower/upper as [0, 0]; the joint-limit bounds, the
        # joint ranges of the weights and the cost map all need a real span: refuse up front
        bad = [name for name, lo, hi in zip(self.joint_names, self.lower, self.upper)
               if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi)]
        if bad:
            raise RobotError(source, f"joint(s) {', '.join(bad)} have no position limits "
                             "(lower < upper); give each <limit lower=... upper=...>")

    def _compiled_kinematics(self) -> CompiledKinematics | None:
        """Return the compiled kernel of the end effectors' chain, if asked for and available."""
        if not self._want_compiled:
            return None
        angular = [self.end_effectors.index(f) for f in self.orientations]
        return CompiledKinematics.of(self.model, self._frame_ids, angular)

    def __getstate__(self) -> dict:
        """Pickle all but the compiled kernel, which is built again where the robot is read."""
        return {**self.__dict__, "_kinematics": None}

    def __setstate__(self, state: dict) -> None:
        """Read a pickled robot, with the compiled kernel of this process if it has one."""
        self.__dict__.update(state)
        self._kinematics = self._compiled_kinematics()

    @property
    def compiled(self) -> bool:
        """Whether x and J come from the compiled kernel (:mod:`.compiled`), not Pinocchio."""
        return self._kinematics is not None

    @property
    def position_chain(self) -> Chain | None:
        """The compiled kernel's chain when x and J are its position rows alone, else None.

        None without the compiled kernel (:attr:`compiled`) or with :attr:`orientations`
        (whose rows are finished outside the kernel): a compiled caller that computes x and J
        itself (:mod:`oc_imitation.control.fused`) needs both.
        """
        if self._kinematics is None or self.orientations:
            return None
        return self._kinematics.chain

    @classmethod
    def from_urdf(cls, path: str | os.PathLike, end_effectors: Sequence[str],
                  compiled: bool = True) -> Robot:
        """Load a URDF with Pinocchio.

        Parameters
        ----------
        path : path-like
            URDF file.
        end_effectors : sequence of str
            Names of the frames (links) whose positions are controlled, e.g.
            ``["r_hand", "l_hand"]``.
        compiled : bool
            Use the compiled kernel where it is available (:attr:`compiled`); False runs
            every call through Pinocchio.

        Raises
        ------
        RobotError
            The file is missing, does not parse, or lacks a named frame.
        """
        path = Path(path)
        return cls(read_urdf(path), end_effectors, source=str(path), compiled=compiled)

    @property
    def n(self) -> int:
        """Number of joints (configuration variables)."""
        return int(self.model.nq)

    @property
    def m(self) -> int:
        """Number of task rows.

        An end effector's position has FRAME_ROWS (x, y, z), and so has the rotation vector of
        each of :attr:`orientations`.
        """
        return self._m_n[0]

    def frame_rows(self, frame: str) -> slice:
        """Return the rows of x and J (:meth:`forward_and_jacobian`) that end effector ``frame`` fills."""
        return self._frame_rows[self.end_effectors.index(frame)][0]

    def orientation_rows(self, frame: str) -> slice:
        """Return the rows of x and J that the rotation vector of ``frame`` fills.

        ``frame`` is one of :attr:`orientations`.
        """
        return self._orientation_rows[self.orientations.index(frame)][0]

    def with_orientations(self, frames: Sequence[str],
                          references: Mapping[str, np.ndarray] | None = None) -> Robot:
        """Return the same robot stacking the orientation rows of ``frames`` (end effectors).

        Those in ``references`` (frame -> R_ref, (3, 3)) are seen from their reference rotation.
        """
        if tuple(frames) == self.orientations and not references and not self.references:
            return self
        return Robot(self.model, self.end_effectors, self.source, frames, references,
                     self._want_compiled)

    def rotation_vectors(self, q: np.ndarray) -> np.ndarray:
        """Return the rotation vector log3(R) of every end effector in the base frame.

        Returns an array of shape (E, 3) [rad], through Pinocchio.
        """
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return np.array([_log3(self.data.oMf[f].rotation) for f in self._frame_ids])

    def middle(self) -> np.ndarray:
        """Return the middle of each joint's range (0 where a limit is not finite), array, shape (n,)."""
        return middle_of_range(self.lower, self.upper, np.zeros(self.n))

    def neutral(self) -> np.ndarray:
        """Zero configuration clipped into the joint limits, array, shape (n,)."""
        return np.clip(np.zeros(self.n), self.lower, self.upper)

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Return the stacked end-effector positions x = f(theta) (Eq. 1).

        The positions [m], then the rotation vectors of :attr:`orientations` [rad], array,
        shape (m,).
        """
        if self._kinematics is not None:  # the kernel's Jacobian costs less than a second pass
            return self.forward_and_jacobian(q)[0]
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return np.concatenate([self.data.oMf[f].translation for f in self._frame_ids]
                              + [_log3(ref_T @ self.data.oMf[f].rotation)
                                 for _, f, ref_T in self._orientation_rows])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Stacked position Jacobian J of Eq. 7 in world-aligned axes, array, shape (3E, n)."""
        return self.forward_and_jacobian(q)[1]

    def forward_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(forward(q), jacobian(q))`` from one kinematics pass.

        The control step's hot path: one call of the compiled kernel (:attr:`compiled`), or
        one ``computeJointJacobians`` then per end effector only its own frame placement and
        Jacobian block, written into its rows of fresh arrays; the Pinocchio functions and
        constants are bound once at import.
        """
        q = np.ascontiguousarray(q, dtype=float)
        if self._kinematics is not None and q.shape == self._m_n[1:]:  # else Pinocchio says why
            x, J, R = self._kinematics.stack(q)
            E = len(self._frame_ids)
            for k, (rows, _, ref_T) in enumerate(self._orientation_rows):
                x[rows], J[rows] = _rotation_rows(ref_T, R[E + k], J[rows])
            return x, J
        model, data = self.model, self.data
        _compute_joint_jacobians(model, data, q)
        x, J = np.empty(self._m_n[0]), np.empty(self._m_n)  # fresh: callers may keep them
        for rows, f in self._frame_rows:
            x[rows] = _update_frame_placement(model, data, f).translation
            jac = _get_frame_jacobian(model, data, f, _WORLD_ALIGNED)
            # Pinocchio returns the 6 x 1 Jacobian of a one-joint chain as a vector
            J[rows] = jac[:FRAME_ROWS] if jac.ndim == 2 else jac[:FRAME_ROWS, None]
        for rows, f, ref_T in self._orientation_rows:  # placements updated by the loop above
            jac = _get_frame_jacobian(model, data, f, _WORLD_ALIGNED).reshape(6, -1)
            x[rows], J[rows] = _rotation_rows(ref_T, data.oMf[f].rotation, jac[FRAME_ROWS:])
        return x, J

    def forward_and_jacobian_batch(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`forward_and_jacobian` of many configurations, for lockstep sweeps.

        Parameters
        ----------
        q : array, shape (B, n)
            Configurations [rad]; each row must be contiguous (as in a C-ordered array).

        Returns
        -------
        x : array, shape (B, m)
            Stacked end-effector positions [m], then rotation vectors [rad]
            (:meth:`forward`).
        J : array, shape (B, m, n)
            Their Jacobians (:meth:`jacobian`).
        """
        model, data, frames = self.model, self.data, self._frame_ids
        q = np.ascontiguousarray(q, dtype=float)
        if self._kinematics is not None and q.ndim == 2 and q.shape[1] == self.n:
            x, J, R = self._kinematics.stack_batch(q)
            E = len(frames)
            for k, (rows, _, ref_T) in enumerate(self._orientation_rows):
                x[:, rows], J[:, rows] = _rotation_rows_batch(ref_T, R[:, E + k], J[:, rows])
            return x, J
        if self.orientations:  # the orientation rows: one configuration at a time
            pairs = [self.forward_and_jacobian(q_b) for q_b in q]
            return (np.array([p[0] for p in pairs]).reshape(len(q), self.m),
                    np.array([p[1] for p in pairs]).reshape(len(q), self.m, self.n))
        xs: list[np.ndarray] = []
        Js: list[np.ndarray] = []
        add_x, add_J = xs.append, Js.append
        for q_b in q:  # Pinocchio has no batched call
            _compute_joint_jacobians(model, data, q_b)
            for f in frames:
                add_x(_update_frame_placement(model, data, f).translation)
                add_J(_get_frame_jacobian(model, data, f, _WORLD_ALIGNED))
        B, m, n = q.shape[0], self.m, self.n
        if B == 0:
            return np.empty((0, m)), np.empty((0, m, n))
        # the position rows of the 6-row frame Jacobians, cut once for the whole batch
        J = np.concatenate(Js).reshape(B, len(frames), 6, n)[:, :, :FRAME_ROWS].reshape(B, m, n)
        return np.concatenate(xs).reshape(B, m), J

    def chain_joints(self, frame: str) -> list[str]:
        """Return the joints that move ``frame``, from the root to the frame's parent joint."""
        return chain_joints(self.model, frame)

    def reduced(self, keep: Sequence[str], posture: np.ndarray) -> Robot:
        """Return the same robot with every joint not in ``keep`` locked (Pinocchio's reduced model).

        Fingers, a head or mimic joints that no end effector needs would otherwise be free
        variables of the controller's QP.

        Parameters
        ----------
        keep : sequence of str
            Joints left free.
        posture : array, shape (n,)
            Configuration the locked joints are fixed at [rad or m].
        """
        model = reduced_model(self.model, keep, posture)
        return (self if model is self.model
                else Robot(model, self.end_effectors, self.source, self.orientations,
                           self.references, self._want_compiled))

    def joint_index(self, name: str) -> int:
        """Index in q of the joint ``name``."""
        return self.joint_names.index(name)

    def __repr__(self) -> str:
        """Return the robot's source, joints and end effectors, for messages."""
        return f"Robot({self.source!r}, n={self.n}, end_effectors={list(self.end_effectors)})"
