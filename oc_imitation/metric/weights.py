"""Weights of the task metric (Eq. 5) and the absolute/relative choice of Sec. 3.

w_i = f(d_i) for every signal (Eq. 5, f of Fig. 6). A dropped signal (f < 0.1, Sec. 2.1)
keeps its w_i in reports but gets weight 0 in the controller.

Sec. 3 compares the weights of the hand's position relative to the objects with those of its
absolute position "to determine which of the absolute or relative task description one
should choose, by picking the representation with maximal weights". A relative signal is named like its absolute
counterpart with ``_rel`` after the hand's name: ``r_hand_rel_x`` (group ``relative``) pairs
with ``r_hand_x`` (group ``hand``): the same end effector and axis
(:class:`~oc_imitation.demonstrations.dataset.Signal`'s parsed fields). With several objects
the names say which (``r_hand_rel_cube_x``); the hand's relative description is then that of
the object with the largest weights. For each such hand, the representation with the larger
mean weight is reproduced (ties go to the absolute one); the other gets weight 0 in the
controller.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..demonstrations.dataset import TASK_OBJECT, Signal
from ..preprocessing.transfer import DEFAULT_CUTOFF_FRACTION, DROP_THRESHOLD, transfer

#: Key of the absolute description in :func:`descriptions` (no object is named this way).
ABSOLUTE = "<absolute>"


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
    """The absolute and relative descriptions of one hand and which one to reproduce.

    ``object`` is the ``relative_to`` of ``relative``: an object's name when the signals name
    it (``r_hand_rel_cube_x``), :data:`~oc_imitation.demonstrations.dataset.TASK_OBJECT` for
    the task's single object (``r_hand_rel_x``).
    With several objects, ``relative`` is the description of the object with the largest
    mean weight.
    """

    hand: str
    absolute: tuple[str, ...]
    relative: tuple[str, ...]
    chosen: str  # "absolute" or "relative"
    object: str = TASK_OBJECT


def descriptions(signals: tuple[Signal, ...]) -> dict[str, dict[str, dict[str, str]]]:
    """Every hand's descriptions, axis by axis: {hand: {object: {axis: signal name}}}.

    The absolute description is keyed :data:`ABSOLUTE`, the relative ones by their
    ``relative_to``. Only relative signals whose absolute partner (the same end effector and
    axis) was recorded count.
    """
    absolute_of = {(s.end_effector, s.axis): s.name for s in signals
                   if s.end_effector is not None and s.relative_to is None}
    out: dict[str, dict[str, dict[str, str]]] = {}
    for s in signals:
        if s.end_effector is None or s.relative_to is None:
            continue
        absolute = absolute_of.get((s.end_effector, s.axis))
        if absolute is None or s.axis is None:
            continue
        hand = out.setdefault(s.end_effector, {})
        hand.setdefault(ABSOLUTE, {})[s.axis] = absolute
        hand.setdefault(str(s.relative_to), {})[s.axis] = s.name
    return out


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
    """Pair absolute and relative hand signals and pick the one with larger weights (Sec. 3).

    With several objects, each hand's relative description is that of the object with the
    largest mean weight; it is chosen if it beats the absolute one (ties: absolute).
    """
    index = {s.name: i for i, s in enumerate(signals)}
    out = []
    for hand, by_object in sorted(descriptions(signals).items()):
        def mean(names: dict[str, str]) -> float:
            return float(np.mean([weight[index[n]] for n in names.values()]))

        objects = [o for o in by_object if o != ABSOLUTE]
        best = max(objects, key=lambda o: mean(by_object[o]))  # first of equals: config order
        rel = by_object[best]
        abs_names = tuple(by_object[ABSOLUTE][a] for a in rel)
        w_abs = float(np.mean([weight[index[n]] for n in abs_names]))
        out.append(Representation(hand, abs_names, tuple(rel.values()),
                                  "relative" if mean(rel) > w_abs else "absolute", best))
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
    by_hand = descriptions(signals)
    for rep in reps:
        reproduced = rep.object if rep.chosen == "relative" else ABSOLUTE
        for obj, axes in by_hand.get(rep.hand, {}).items():
            if obj != reproduced:  # every description of this hand but the chosen one
                for n in axes.values():
                    w[names.index(n)] = 0.0
    return w
