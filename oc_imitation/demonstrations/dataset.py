"""In-memory demonstration sets: K demonstrations of named, grouped signals.

Arrays are ``(n_samples, n_signals)`` throughout; demonstrations may differ in length.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Signal groups of the paper: joint angles theta, absolute hand path x, hand relative to an
#: object or to the other hand, object positions, anything else.
GROUPS = ("joint", "hand", "relative", "object", "other")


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
    """

    name: str
    group: str = "other"
    range: float = 1.0
    resolution: float = 1e-3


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
    """

    signals: tuple[Signal, ...]
    demos: list[Demonstration]
    rate_hz: float = 15.0
    source: str | None = field(default=None)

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
        )
