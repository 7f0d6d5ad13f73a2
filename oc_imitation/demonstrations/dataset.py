"""In-memory demonstration sets: K demonstrations of named, grouped signals.

Arrays are ``(n_samples, n_signals)`` throughout; demonstrations may differ in length.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .kinds import AXES, GROUPS, HANDS, REL_TAG, TASK_OBJECT, SignalKind, SignalName, kind_of

__all__ = ["AXES", "GROUPS", "HANDS", "REL_TAG", "TASK_OBJECT", "Demonstration",
           "DemonstrationSet", "Signal", "SignalName"]


@dataclass(frozen=True)
class Signal:
    """One recorded signal and its sensor.

    Attributes
    ----------
    name : str
        Column name, e.g. ``"r_sfe"`` or ``"r_hand_rel_x"``.
    group : str
        One of :data:`~.kinds.GROUPS`.
    range : float
        Span the sensor can report, in the column's unit (> 0). Used by the transfer
        function f of Fig. 6.
    resolution : float
        Smallest meaningful change, in the column's unit (> 0).
    kind : SignalKind
        What the signal is (:func:`~.kinds.kind_of` its name and group), found when the
        signal is made.
    parts : SignalName
        What the name says (:class:`~.kinds.SignalName`), as its kind parsed it; the parts
        every layer reads are also attributes (:attr:`end_effector`, :attr:`axis`,
        :attr:`relative_to`, :attr:`object_name`).
    """

    name: str
    group: str = "other"
    range: float = 1.0
    resolution: float = 1e-3
    kind: SignalKind = field(init=False, compare=False, repr=False)
    parts: SignalName = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        """Parse the name into its kind and parts (:func:`~.kinds.kind_of`)."""
        kind, parts = kind_of(self.name, self.group)
        object.__setattr__(self, "kind", kind)  # frozen: set once, here
        object.__setattr__(self, "parts", parts)

    def __repr__(self) -> str:
        """Spell the sensor and what its name says (a run's id digests it)."""
        said = ", ".join(f"{key}={value!r}" for key, value in self.parts._asdict().items())
        return (f"Signal(name={self.name!r}, group={self.group!r}, range={self.range!r}, "
                f"resolution={self.resolution!r}, {said})")

    @property
    def end_effector(self) -> str | None:
        """The frame whose position or orientation the signal is (:class:`~.kinds.SignalName`)."""
        return self.parts.end_effector

    @property
    def axis(self) -> str | None:
        """The Cartesian axis of a position signal (:class:`~.kinds.SignalName`)."""
        return self.parts.axis

    @property
    def relative_to(self) -> str | None:
        """What a relative signal is relative to (:class:`~.kinds.SignalName`)."""
        return self.parts.relative_to

    @property
    def object_name(self) -> str | None:
        """The object an object signal is (:class:`~.kinds.SignalName`)."""
        return self.parts.object_name

    def spec(self) -> dict[str, object]:
        """Return the sensor description (name, group, range, resolution), what makes the signal."""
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
        """Samples of the demonstration."""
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
        """Signal names, in column order."""
        return [s.name for s in self.signals]

    @property
    def n_signals(self) -> int:
        """Number of signals."""
        return len(self.signals)

    @property
    def lengths(self) -> list[int]:
        """Samples of each demonstration."""
        return [d.n_samples for d in self.demos]

    def index(self, name: str) -> int:
        """Column index of signal ``name``."""
        return self.names.index(name)

    def stacked(self) -> np.ndarray:
        """All demonstrations concatenated, array, shape (sum(lengths), n_signals)."""
        return np.concatenate([d.values for d in self.demos], axis=0)

    def subset(self, names: list[str]) -> DemonstrationSet:
        """Return the same demonstrations restricted to the signals ``names`` (in that order)."""
        idx = [self.index(n) for n in names]
        return DemonstrationSet(
            signals=tuple(self.signals[i] for i in idx),
            demos=[Demonstration(d.t, d.values[:, idx], d.source) for d in self.demos],
            rate_hz=self.rate_hz,
            source=self.source,
            task_object=self.task_object,
        )
