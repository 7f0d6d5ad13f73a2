"""Weights of the task metric (Eq. 5) and the absolute/relative choice of Sec. 3.

w_i = f(d_i) for every signal (Eq. 5, f of Fig. 6). A dropped signal (f < 0.1, Sec. 2.1)
keeps its w_i in reports but gets weight 0 in the controller.

Sec. 3: "the weights for the position of the hand relative to the objects were used to
determine which of the absolute or relative task description one should choose, by picking
the representation with maximal weights". A relative signal is named like its absolute
counterpart with ``_rel`` after the hand's name: ``r_hand_rel_x`` (group ``relative``) pairs
with ``r_hand_x`` (group ``hand``): the same end effector and axis
(:class:`~oc_imitation.demonstrations.dataset.Signal`'s parsed fields). For each such hand, the representation with the larger
mean weight is reproduced (ties go to the absolute one); the other gets weight 0 in the
controller.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..demonstrations.dataset import HANDS, Signal
from ..preprocessing.transfer import DEFAULT_CUTOFF_FRACTION, DROP_THRESHOLD, transfer


class Weights(NamedTuple):
    """Result of :func:`signal_weights`.

    Attributes
    ----------
    weight : array, shape (n_signals,)
        w_i = f(d_i), in [0, 1].
    kept : array of bool, shape (n_signals,)
        f(d_i) >= 0.1: encoded by the fully-connected HMM.
    """

    weight: np.ndarray
    kept: np.ndarray


class Representation(NamedTuple):
    """The absolute and relative descriptions of one hand and which one to reproduce."""

    hand: str
    absolute: tuple[str, ...]
    relative: tuple[str, ...]
    chosen: str  # "absolute" or "relative"


def signal_weights(d: np.ndarray, signals: tuple[Signal, ...],
                   cutoff_fraction: float = DEFAULT_CUTOFF_FRACTION) -> Weights:
    """w_i = f(d_i) (Eq. 5) and the signals kept after preprocessing.

    Parameters
    ----------
    d : array, shape (n_signals,)
        Variability d_i of Eq. 2.
    signals : tuple of Signal
        Their sensors' ranges and resolutions.
    """
    w = transfer(d, np.array([s.resolution for s in signals]),
                 np.array([s.range for s in signals]), cutoff_fraction)
    return Weights(weight=w, kept=w >= DROP_THRESHOLD)


def representations(signals: tuple[Signal, ...], weight: np.ndarray) -> list[Representation]:
    """Pair absolute and relative hand signals and pick the one with larger weights (Sec. 3)."""
    names = [s.name for s in signals]
    absolute_of = {(s.end_effector, s.axis): s.name for s in signals
                   if s.group == "hand" and s.end_effector is not None}
    pairs: dict[str, tuple[list[str], list[str]]] = {}
    for s in signals:
        if s.group != "relative" or s.end_effector is None or s.relative_to in (None, HANDS):
            continue
        absolute = absolute_of.get((s.end_effector, s.axis))
        if absolute is not None:
            abs_list, rel_list = pairs.setdefault(s.end_effector, ([], []))
            abs_list.append(absolute)
            rel_list.append(s.name)
    out = []
    for hand, (abs_list, rel_list) in sorted(pairs.items()):
        w_abs = np.mean([weight[names.index(n)] for n in abs_list])
        w_rel = np.mean([weight[names.index(n)] for n in rel_list])
        out.append(Representation(hand, tuple(abs_list), tuple(rel_list),
                                  "relative" if w_rel > w_abs else "absolute"))
    return out


def reproduced_signal_weights(signals: tuple[Signal, ...], weights: Weights,
                              reps: list[Representation]) -> np.ndarray:
    """Per-signal weights of what is reproduced, array, shape (n_signals,), in [0, 1].

    Not to be confused with :func:`oc_imitation.metric.cost.controller_weights`, which turns
    these into the controller's W_ii = w_i / rho_i^2. Here: w_i where the signal is kept and
    belongs to the chosen representation of its hand, else 0.
    """
    names = [s.name for s in signals]
    w = np.where(weights.kept, weights.weight, 0.0)
    for rep in reps:
        for n in (rep.relative if rep.chosen == "absolute" else rep.absolute):
            w[names.index(n)] = 0.0
    return w
