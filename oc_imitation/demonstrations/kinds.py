"""Signal kinds: what a recorded signal is, read from its group and its name.

A signal's group (``[signals]`` of a task config, ``group`` in ``signals.toml``) and its name
say what it measures: a joint angle theta_i, a hand's absolute path x (Sec. 2), a hand's path
relative to an object or to the other hand (Sec. 3), an object's position, or anything else.
Each kind is a subclass of :class:`SignalKind` that

* parses its names (the pattern is in the class's docstring) into a :class:`SignalName`;
* measures itself in a recording (:meth:`SignalKind.measure`: the simulated demonstrator);
* says which controller row it sets (:meth:`SignalKind.joint_name`,
  :meth:`SignalKind.task_row`: a joint of theta, or a row of the stacked end-effector
  positions x whose Jacobian rows the kinematics layer computes) and builds that row's
  desired value with the objects moved (:meth:`SignalKind.target`, Sec. 3);
* says how it is drawn: the heading of its group (:attr:`SignalKind.title`) and its label
  in Fig. 12 (:meth:`SignalKind.label`).

:data:`KINDS` is the registry; :func:`kind_of` finds the kind of a group and a name, the first
registered kind of the group whose pattern the name follows. A name that follows none is of
kind :class:`Unnamed`: learnt and weighted, but no controller row imitates it. Adding a kind
is one subclass and its line in :data:`KINDS`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import ClassVar, NamedTuple, Protocol

import numpy as np

#: The Cartesian axes a position signal's name ends with.
AXES = ("x", "y", "z")
#: Rows of an end effector's position in the stacked task vector x and its Jacobian J.
FRAME_ROWS = len(AXES)
#: Separates an end effector's name from what its relative signal is relative to.
REL_TAG = "_rel_"
#: Follows an end effector's name in its orientation signals (``<ee>_rot_<axis>``) and in
#: the key of its orientation rows in ``Robot.task_rows``.
ROT_TAG = "_rot"
#: ``relative_to`` of a signal relative to the task's single object (``<ee>_rel_<axis>``).
TASK_OBJECT = "object"
#: ``relative_to`` of the hand-to-hand signals (``hands_rel_<axis>``: second end effector
#: minus first).
HANDS = "hands"


class SignalName(NamedTuple):
    """What a signal's name says (:meth:`SignalKind.parse`).

    Attributes
    ----------
    end_effector : str or None
        The frame whose position the signal is (hand and relative kinds).
    axis : str or None
        One of :data:`AXES` (position signals).
    relative_to : str or None
        None (absolute), :data:`TASK_OBJECT` (the task's single object), an object's name,
        or :data:`HANDS` (the other hand).
    object_name : str or None
        The object whose position an object signal is.
    component : str or None
        One of :data:`AXES`: the component of the rotation vector an orientation signal is
        (not an ``axis``: the signal is no coordinate of a position).
    """

    end_effector: str | None = None
    axis: str | None = None
    relative_to: str | None = None
    object_name: str | None = None
    component: str | None = None


class Recording(NamedTuple):
    """What a recording session measures, for :meth:`SignalKind.measure`.

    Attributes
    ----------
    joints : mapping of str to array, shape (T,)
        Joint angle by joint name [rad].
    frames : mapping of str to array, shape (T, 3)
        Position of each end effector, in the robot's end-effector order [m].
    objects : mapping of str to array, shape (T, 3)
        Position of each object [m].
    task_object : str
        The object :data:`TASK_OBJECT` stands for.
    rotations : mapping of str to array, shape (T, 3)
        Rotation vector of each end effector in the robot's base frame [rad] (empty where
        no orientation is recorded).
    """

    joints: Mapping[str, np.ndarray]
    frames: Mapping[str, np.ndarray]
    objects: Mapping[str, np.ndarray]
    task_object: str
    rotations: Mapping[str, np.ndarray] = {}


class Body(Protocol):
    """The robot as the kinds see it: its joints' names and limits (a ``Robot`` is one)."""

    joint_names: list[str]
    lower: np.ndarray
    upper: np.ndarray

    def joint_index(self, name: str) -> int:
        """Index in q of the joint ``name``."""


def _side(owner: str) -> str:
    """``R``, ``L`` or ``""``: the arm of a HOAP-2-style name (a leading ``r_`` / ``l_``)."""
    first = owner.split("_", 1)[0]
    return first.upper() if first in ("r", "l") and "_" in owner else ""


def _split_axis(name: str) -> tuple[str, str] | None:
    """``(head, axis)`` of ``<head>_<axis>``, or None if ``name`` does not end with an axis."""
    head, sep, axis = name.rpartition("_")
    return (head, axis) if sep and head and axis in AXES else None


class SignalKind(ABC):
    """One kind of signal (the base class; the registered kinds are in :data:`KINDS`).

    A subclass sets :attr:`group` and :attr:`title` and implements :meth:`parse` and
    :meth:`measure`; a kind the controller imitates overrides :meth:`joint_name` (a joint
    angle) or :meth:`task_row` and :meth:`target` (a row of the end-effector positions).
    Kinds hold no state: one instance per kind, shared by every signal of that kind.
    """

    #: The group the kind's signals are listed under.
    group: str
    #: The heading its group is drawn under (Figs. 12, 13).
    title: str
    #: Whether it is a hand position measured by the tracker (its range and resolution are
    #: the tracker's, Sec. 4).
    hand_path: ClassVar[bool] = False
    #: The names the kind takes, for messages (``<axis>`` is x, y or z); None: any name.
    pattern: ClassVar[str | None] = None

    @abstractmethod
    def parse(self, name: str) -> SignalName | None:
        """Split ``name`` into its parts; None if it does not follow this kind's pattern."""

    @abstractmethod
    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Measure the signal in ``recording``: its column, array, shape (T,)."""

    def joint_name(self, name: str) -> str | None:
        """Name the joint whose angle theta_i the signal is (a row of Eq. 6's joint term)."""
        return None

    def task_row(self, parts: SignalName, rows: Mapping[str, slice]) -> int | None:
        """Find the row of the stacked end-effector positions x the signal sets.

        ``rows`` gives each model end effector's rows of x and of its Jacobian J (Eq. 7,
        ``Robot.task_rows``); None: the signal sets no row of x.
        """
        return None

    def target(self, parts: SignalName, path: np.ndarray, place: np.ndarray | None,
               motion: np.ndarray) -> np.ndarray:
        """Build the desired value of :meth:`task_row` from the retrieved ``path`` (Sec. 3).

        Parameters
        ----------
        path : array, shape (N,)
            The signal's retrieved trajectory.
        place : array, shape (3,) or None
            Where the object the signal is relative to is now [m].
        motion : array, shape (N,)
            That object's retrieved displacement from its start [m].
        """
        return path

    def default_range(self, name: str, body: Body) -> float | None:
        """Give the range the sensor defaults to on ``body`` when a config gives none."""
        return None

    def label(self, name: str, parts: SignalName) -> str:
        """Label the signal as Fig. 12 does: by side and abbreviation (``r_saa`` -> ``R SAA``)."""
        side = _side(name)
        return f"{side} {name.split('_', 1)[1].upper()}" if side else name

    def __repr__(self) -> str:
        """Name the kind."""
        return f"{type(self).__name__}()"


class JointAngle(SignalKind):
    """A joint angle theta_i [rad], group ``joint``: named as the robot's joint (any name)."""

    group = "joint"
    title = "joint angles"

    def parse(self, name: str) -> SignalName | None:
        """Every name: the joint's own."""
        return SignalName()

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Read joint ``name``'s encoder."""
        return recording.joints[name]

    def joint_name(self, name: str) -> str | None:
        """Name the joint ``name`` itself."""
        return name

    def default_range(self, name: str, body: Body) -> float | None:
        """Give the span of the joint's limits [rad]."""
        j = body.joint_index(name)
        return float(body.upper[j] - body.lower[j])


class FramePosition(SignalKind):
    """An end effector's absolute position on one axis [m], the path x of Eq. 1.

    Group ``hand``; named ``<ee>_<axis>`` (e.g. ``r_hand_x``).
    """

    group = "hand"
    title = "hand path (absolute)"
    pattern = "<ee>_<axis>"
    hand_path = True

    def parse(self, name: str) -> SignalName | None:
        """``<ee>_<axis>``."""
        split = _split_axis(name)
        return None if split is None else SignalName(end_effector=split[0], axis=split[1])

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Read the tracked hand's coordinate."""
        return recording.frames[str(parts.end_effector)][:, AXES.index(str(parts.axis))]

    def task_row(self, parts: SignalName, rows: Mapping[str, slice]) -> int | None:
        """Find the end effector's row for the axis."""
        if parts.end_effector not in rows:
            return None
        return rows[str(parts.end_effector)].start + AXES.index(str(parts.axis))

    def label(self, name: str, parts: SignalName) -> str:
        """``R x``; a hand not named ``r_``/``l_`` by its name (``pen x``)."""
        side = _side(str(parts.end_effector))
        return f"{side or parts.end_effector} {parts.axis}{self._tag(parts)}"

    def _tag(self, parts: SignalName) -> str:
        return ""


class HandToHand(SignalKind):
    """The second end effector's position minus the first's on one axis [m].

    Group ``relative``; named ``hands_rel_<axis>``. Implied by the two hands' own paths, it
    sets no controller row.
    """

    group = "relative"
    title = "hand path (relative)"
    pattern = "hands_rel_<axis>"
    hand_path = True

    def parse(self, name: str) -> SignalName | None:
        """``hands_rel_<axis>``."""
        split = _split_axis(name)
        if split is None or split[0] != HANDS + REL_TAG[:-1]:
            return None
        return SignalName(axis=split[1], relative_to=HANDS)

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Second tracked hand minus first."""
        a, b = list(recording.frames)[:2]
        axis = AXES.index(str(parts.axis))
        return recording.frames[b][:, axis] - recording.frames[a][:, axis]

    def label(self, name: str, parts: SignalName) -> str:
        """``L-R xr``."""
        return f"L-R {parts.axis}r"


class RelativePosition(FramePosition):
    """An end effector's position relative to an object on one axis [m] (Sec. 3).

    Group ``relative``; named ``<ee>_rel_<axis>`` (relative to the task's object) or
    ``<ee>_rel_<object>_<axis>`` (relative to a named object). With the object at p, its
    desired hand position is p + o_d(t) + x_rel_d(t).
    """

    group = "relative"
    title = "hand path (relative)"
    pattern = "<ee>_rel_<axis> or <ee>_rel_<object>_<axis>"

    def parse(self, name: str) -> SignalName | None:
        """``<ee>_rel_<axis>`` or ``<ee>_rel_<object>_<axis>``."""
        split = _split_axis(name)
        if split is None:
            return None
        ee, sep, target = (split[0] + "_").partition(REL_TAG)
        if not sep or not ee:
            return None
        return SignalName(end_effector=ee, axis=split[1], relative_to=target[:-1] or TASK_OBJECT)

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Read the tracked hand's coordinate minus its object's."""
        obj = recording.task_object if parts.relative_to == TASK_OBJECT else parts.relative_to
        axis = AXES.index(str(parts.axis))
        return (recording.frames[str(parts.end_effector)][:, axis]
                - recording.objects[str(obj)][:, axis])

    def target(self, parts: SignalName, path: np.ndarray, place: np.ndarray | None,
               motion: np.ndarray) -> np.ndarray:
        """Add the object's place p and motion o_d(t) to x_rel_d(t), on the signal's axis."""
        return path + np.asarray(place)[AXES.index(str(parts.axis))] + motion

    def _tag(self, parts: SignalName) -> str:
        """``r``, and the object's name if it is not the task's (``R xr cube``)."""
        return "r" if parts.relative_to == TASK_OBJECT else f"r {parts.relative_to}"


class Orientation(SignalKind):
    """An end effector's orientation: one component of its rotation vector [rad].

    Group ``orientation``; named ``<ee>_rot_<axis>`` (e.g. ``panda_hand_tcp_rot_x``). The
    rotation vector r = log3(R) (Pinocchio's ``log3``) of the frame's rotation R in the
    robot's base frame, |r| <= pi. It sets one of the three orientation rows the robot
    stacks after the end effectors' positions (``Robot.task_rows`` keys them
    ``<ee>`` + :data:`ROT_TAG`); it is not a description of the hand's position, so Sec. 3's
    choice between absolute and relative descriptions leaves it alone.
    """

    group = "orientation"
    title = "tool orientation"

    def parse(self, name: str) -> SignalName | None:
        """``<ee>_rot_<axis>``."""
        split = _split_axis(name)
        if split is None or not split[0].endswith(ROT_TAG) or split[0] == ROT_TAG:
            return None
        return SignalName(end_effector=split[0][:-len(ROT_TAG)], component=split[1])

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Read the frame's rotation vector component."""
        return recording.rotations[str(parts.end_effector)][:, AXES.index(str(parts.component))]

    def task_row(self, parts: SignalName, rows: Mapping[str, slice]) -> int | None:
        """Find the end effector's orientation row for the component.

        None: the robot stacks no orientation rows for it.
        """
        key = f"{parts.end_effector}{ROT_TAG}"
        return rows[key].start + AXES.index(str(parts.component)) if key in rows else None

    def default_range(self, name: str, body: Body) -> float | None:
        """Give the span of a rotation vector's component, 2 pi [rad]."""
        return 2 * np.pi

    def label(self, name: str, parts: SignalName) -> str:
        """``R rot x``; a hand not named ``r_``/``l_`` by its name (``tool rot x``)."""
        return f"{_side(str(parts.end_effector)) or parts.end_effector} rot {parts.component}"


class ObjectPosition(SignalKind):
    """An object's position on one axis [m], group ``object``: ``<object>_<axis>``."""

    group = "object"
    title = "objects"
    pattern = "<object>_<axis>"

    def parse(self, name: str) -> SignalName | None:
        """``<object>_<axis>``."""
        split = _split_axis(name)
        return None if split is None else SignalName(axis=split[1], object_name=split[0])

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Read the tracked object's coordinate."""
        return recording.objects[str(parts.object_name)][:, AXES.index(str(parts.axis))]

    def label(self, name: str, parts: SignalName) -> str:
        """``cube x``."""
        return f"{parts.object_name} {parts.axis}"


class Other(SignalKind):
    """Anything else, group ``other`` (any name): learnt and weighted, never imitated."""

    group = "other"
    title = "other"

    def parse(self, name: str) -> SignalName | None:
        """Every name, with no parts."""
        return SignalName()

    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Nothing a recording measures: a ``ValueError``."""
        raise ValueError(f"{name!r} is not a signal a recording measures")


class Unnamed(Other):
    """A signal whose name follows no pattern of its group's kinds.

    A ``hand`` signal named ``pen``, say: learnt and weighted like :class:`Other`, drawn under
    its group's heading.
    """

    def __init__(self, group: str, title: str) -> None:
        self.group = group
        self.title = title

    def __repr__(self) -> str:
        """Name the kind and its group."""
        return f"Unnamed({self.group!r})"


#: The registry, in drawing order; within a group, the first kind whose pattern a name
#: follows is its kind (``hands_rel_x`` is hand to hand before it is relative to an object).
KINDS: tuple[SignalKind, ...] = (JointAngle(), FramePosition(), HandToHand(),
                                 RelativePosition(), ObjectPosition(), Orientation(), Other())
#: The groups, in drawing order, with their headings.
GROUP_TITLES: dict[str, str] = {k.group: k.title for k in KINDS}
#: The groups a signal may be listed under.
GROUPS: tuple[str, ...] = tuple(GROUP_TITLES)


def group_pattern(group: str) -> str | None:
    """Return the names ``group``'s kinds take (their :attr:`SignalKind.pattern` s), or None: any."""
    patterns = [k.pattern for k in KINDS if k.group == group]
    if not patterns or None in patterns:
        return None
    return " or ".join(p for p in patterns if p is not None)


def kind_of(name: str, group: str) -> tuple[SignalKind, SignalName]:
    """Find the kind of signal ``name`` listed under ``group``, and what its name says.

    The first kind of :data:`KINDS` in ``group`` whose pattern ``name`` follows; else
    :class:`Unnamed` (no parts).
    """
    for kind in KINDS:
        if kind.group == group:
            parts = kind.parse(name)
            if parts is not None:
                return kind, parts
    return Unnamed(group, GROUP_TITLES.get(group, group)), SignalName()
