"""The base class of the signal kinds, and what every kind shares.

Each kind is a subclass of :class:`SignalKind` (in a module of its own, registered in
:data:`~oc_imitation.demonstrations.kinds.KINDS`) that

* parses its names (the pattern is in the class's docstring) into a :class:`SignalName`;
* measures itself in a recording (:meth:`SignalKind.measure`: the simulated demonstrator);
* says which controller row it sets (:meth:`SignalKind.joint_name`,
  :meth:`SignalKind.task_row`: a joint of theta, or a row of the stacked task vector x whose
  Jacobian rows the kinematics layer computes), which rows the robot must stack for it
  (:meth:`SignalKind.equip`) and builds that row's desired value with the objects moved
  (:meth:`SignalKind.target`, Sec. 3);
* says whether Sec. 3's choice between a hand's descriptions applies to it
  (:attr:`SignalKind.hand_path`) and its unit (:attr:`SignalKind.unit`);
* says how it is drawn: the heading of its group (:attr:`SignalKind.title`) and its label
  in Fig. 12 (:meth:`SignalKind.label`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, ClassVar, NamedTuple, Protocol, TypeVar

if TYPE_CHECKING:
    from ..dataset import Signal

import numpy as np

#: The Cartesian axes a position signal's name ends with.
AXES = ("x", "y", "z")
#: Rows of an end effector's position in the stacked task vector x and its Jacobian J.
FRAME_ROWS = len(AXES)
#: Separates an end effector's name from what its relative signal is relative to.
REL_TAG = "_rel_"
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


#: A frame's pose at k samples, for the scene to draw as triads (:meth:`SignalKind.axes`):
#: its origin (k, 3) [m] and its rotation (k, 3, 3) (columns: the frame's x, y, z axes), robot
#: base frame.
Axes = tuple[np.ndarray, np.ndarray]


class Body(Protocol):
    """The robot as the kinds see it (a ``Robot`` is one).

    Its joints' names and limits, and the frames whose positions it stacks in x.
    """

    joint_names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    end_effectors: tuple[str, ...]

    def joint_index(self, name: str) -> int:
        """Index in q of the joint ``name``."""

    def frame_rows(self, frame: str) -> slice:
        """Rows of x and J that the position of end effector ``frame`` fills."""


#: A robot type, kept by :meth:`SignalKind.equip`.
B = TypeVar("B", bound=Body)


def side(owner: str) -> str:
    """``R``, ``L`` or ``""``: the arm of a HOAP-2-style name (a leading ``r_`` / ``l_``)."""
    first = owner.split("_", 1)[0]
    return first.upper() if first in ("r", "l") and "_" in owner else ""


def split_axis(name: str) -> tuple[str, str] | None:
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
    #: The unit of its signals' values (and of their ranges and resolutions).
    unit: ClassVar[str] = ""

    @abstractmethod
    def parse(self, name: str) -> SignalName | None:
        """Split ``name`` into its parts; None if it does not follow this kind's pattern."""

    @abstractmethod
    def measure(self, name: str, parts: SignalName, recording: Recording) -> np.ndarray:
        """Measure the signal in ``recording``: its column, array, shape (T,)."""

    def joint_name(self, name: str) -> str | None:
        """Name the joint whose angle theta_i the signal is (a row of Eq. 6's joint term)."""
        return None

    def task_row(self, parts: SignalName, robot: Body, frames: Mapping[str, str]) -> int | None:
        """Find the row of the stacked task vector x the signal sets.

        Parameters
        ----------
        parts : SignalName
            What the signal's name says.
        robot : Body
            The robot, as :meth:`equip` made it: it says which rows of x and of its Jacobian
            J (Eq. 7) each of its quantities fills (``Body.frame_rows``).
        frames : mapping of str to str
            Model end effector -> the robot's frame that plays it.

        Returns
        -------
        int or None
            The row; None: the signal sets no row of x.
        """
        return None

    def equip(self, robot: B, frames: Mapping[str, str], signals: Sequence[Signal]) -> B:
        """Return ``robot`` stacking the rows of x that this kind's ``signals`` set.

        The robot stacks every end effector's position; a kind whose rows are something else
        (an orientation) returns a robot that also stacks those (its own kinematic rows,
        computed by the robot's generic methods). The default: ``robot`` itself.
        """
        return robot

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

    def axes(self, robot: Body, frames: Mapping[str, str], signals: Sequence[Signal],
             postures: np.ndarray, desired_x: np.ndarray) -> dict[str, Axes]:
        """Place the frame axes a reproduction's scene draws for this kind's ``signals``.

        Parameters
        ----------
        robot : Body
            The controlled robot (:meth:`equip` made it).
        frames : mapping of str to str
            Model end effector -> the robot's frame that plays it.
        signals : sequence of Signal
            The model's.
        postures : array, shape (k, n)
            The reproduced postures at the drawn samples.
        desired_x : array, shape (k, m)
            The desired task vector x_d at the same samples.

        Returns
        -------
        dict of str to Axes
            Position and rotation by name (``reproduced_<frame>``, ``demonstrated_<frame>``);
            the default: none
            (a position is drawn as its frame's path, which the scene draws for every
            frame the robot stacks).
        """
        return {}

    def label(self, name: str, parts: SignalName) -> str:
        """Label the signal as Fig. 12 does: by side and abbreviation (``r_saa`` -> ``R SAA``)."""
        arm = side(name)
        return f"{arm} {name.split('_', 1)[1].upper()}" if arm else name

    def __repr__(self) -> str:
        """Name the kind."""
        return f"{type(self).__name__}()"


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
