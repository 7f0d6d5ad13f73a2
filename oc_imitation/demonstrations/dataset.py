"""In-memory demonstration sets: K demonstrations of named, grouped signals.

Arrays are ``(n_samples, n_signals)`` throughout; demonstrations may differ in length.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

#: Signal groups of the paper: joint angles theta, absolute hand path x, hand relative to an
#: object or to the other hand, object positions, anything else.
GROUPS = ("joint", "hand", "relative", "object", "other")
#: The Cartesian axes a position signal's name ends with.
AXES = ("x", "y", "z")
#: Separates an end effector's name from what its relative signal is relative to.
REL_TAG = "_rel_"
#: ``relative_to`` of a signal relative to the task's single object (``<ee>_rel_<axis>``).
TASK_OBJECT = "object"
#: ``relative_to`` of the hand-to-hand signals (``hands_rel_<axis>``: second end effector
#: minus first).
HANDS = "hands"


class SignalName(NamedTuple):
    """What a signal's name says, by its group (see :func:`parse_signal_name`).

    Attributes
    ----------
    end_effector : str or None
        The frame whose position the signal is (``hand`` and ``relative`` groups).
    axis : str or None
        One of :data:`AXES` (position signals).
    relative_to : str or None
        None (absolute), :data:`TASK_OBJECT` (the task's single object), an object's name,
        or :data:`HANDS` (the other hand).
    object_name : str or None
        The object whose position an ``object`` signal is.
    """

    end_effector: str | None = None
    axis: str | None = None
    relative_to: str | None = None
    object_name: str | None = None


def parse_signal_name(name: str, group: str) -> SignalName:
    """Split a signal's name by the project's naming convention, once.

    ``hand``: ``<ee>_<axis>``; ``relative``: ``<ee>_rel_<axis>`` (to the task's object),
    ``<ee>_rel_<object>_<axis>`` (to a named object) or ``hands_rel_<axis>`` (right minus
    left hand); ``object``: ``<object>_<axis>``. Joint signals are named as the robot's
    joints. A name that does not follow its group's convention, and every ``other`` signal,
    has no parts: it is learnt and weighted, but no controller row imitates it.
    """
    head, sep, axis = name.rpartition("_")
    if not sep or axis not in AXES or not head or group not in ("hand", "relative", "object"):
        return SignalName()
    if group == "hand":
        return SignalName(end_effector=head, axis=axis)
    if group == "object":
        return SignalName(axis=axis, object_name=head)
    if head == HANDS + REL_TAG[:-1]:
        return SignalName(axis=axis, relative_to=HANDS)
    ee, sep, target = (head + "_").partition(REL_TAG)
    if not sep or not ee:
        return SignalName()
    return SignalName(end_effector=ee, axis=axis, relative_to=target[:-1] or TASK_OBJECT)


@dataclass(frozen=True)
class Signal:
    """One recorded signal and its sensor.

    Attributes
    ----------
    name : str
        Column name, e.g. ``"r_sfe"`` or ``"r_hand_rel_x"``.
    group : str
        One of :data:`GROUPS`.
    range : float
        Span the sensor can report, in the column's unit (> 0). Used by the transfer
        function f of Fig. 6.
    resolution : float
        Smallest meaningful change, in the column's unit (> 0).
    end_effector, axis, relative_to, object_name : str or None
        What the name says (:func:`parse_signal_name`), parsed when the signal is made.
    """

    name: str
    group: str = "other"
    range: float = 1.0
    resolution: float = 1e-3
    end_effector: str | None = field(init=False, compare=False)
    axis: str | None = field(init=False, compare=False)
    relative_to: str | None = field(init=False, compare=False)
    object_name: str | None = field(init=False, compare=False)

    def __post_init__(self) -> None:
        for key, value in parse_signal_name(self.name, self.group)._asdict().items():
            object.__setattr__(self, key, value)  # frozen: set once, here

    def spec(self) -> dict[str, object]:
        """The sensor description (name, group, range, resolution), what makes the signal."""
        return {"name": self.name, "group": self.group, "range": self.range,
                "resolution": self.resolution}


@dataclass
class Demonstration:
    """One demonstration.

    Attributes
    ----------
    t : array, shape (n_samples,)
        Sample times in seconds, strictly increasing.
    values : array, shape (n_samples, n_signals)
        Signal values, columns in the order of the set's ``signals``.
    source : str or None
        File it was read from, for messages.
    """

    t: np.ndarray
    values: np.ndarray
    source: str | None = None

    @property
    def n_samples(self) -> int:
        return int(self.values.shape[0])


@dataclass
class DemonstrationSet:
    """K >= 2 demonstrations sharing the same signals.

    Attributes
    ----------
    signals : tuple of Signal
        One per column of every demonstration's ``values``.
    demos : list of Demonstration
    rate_hz : float
        Nominal sampling rate (used where a file has no ``t`` column).
    source : str or None
        Where the set was read from, for messages.
    task_object : str
        Name of the task's object, what the ``<ee>_rel_<axis>`` signals are relative to
        (``task_object`` in ``signals.toml``).
    """

    signals: tuple[Signal, ...]
    demos: list[Demonstration]
    rate_hz: float = 15.0
    source: str | None = field(default=None)
    task_object: str = TASK_OBJECT

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.signals]

    @property
    def n_signals(self) -> int:
        return len(self.signals)

    @property
    def lengths(self) -> list[int]:
        return [d.n_samples for d in self.demos]

    def index(self, name: str) -> int:
        """Column index of signal ``name``."""
        return self.names.index(name)

    def stacked(self) -> np.ndarray:
        """All demonstrations concatenated, array, shape (sum(lengths), n_signals)."""
        return np.concatenate([d.values for d in self.demos], axis=0)

    def subset(self, names: list[str]) -> DemonstrationSet:
        """The same demonstrations restricted to the signals ``names`` (in that order)."""
        idx = [self.index(n) for n in names]
        return DemonstrationSet(
            signals=tuple(self.signals[i] for i in idx),
            demos=[Demonstration(d.t, d.values[:, idx], d.source) for d in self.demos],
            rate_hz=self.rate_hz,
            source=self.source,
            task_object=self.task_object,
        )
