"""Retrieval (Sec. 2.2, Fig. 9): a generalised trajectory from the fully-connected HMM.

For each training demonstration: its Viterbi state sequence -> the state means along it ->
one key-point per visit of a state, at the mid-time (t1 + t2) / 2 of the visit, in normalised
time s in [0, 1] -> a piecewise cubic Hermite interpolant (scipy's PCHIP, which does not
overshoot between key-points). The first and last visited states also give key-points at
s = 0 and s = 1, so the curve spans the whole task instead of starting half a state late.

Which Viterbi path: one, as in the paper (Sec. 2.2 regenerates the trajectory from "the
best sequence of states"). The reference is the training demonstration the HMM explains
best, the highest per-sample forward log-likelihood (:func:`reference_demonstration`): the
most typical demonstration, chosen by what was learnt rather than by length alone.
Averaging several demonstrations' curves instead would be wrong for cyclic gestures: with
non-uniform time warping the cycles are out of phase at equal normalised time, so the average
of two stirring circles shrinks towards their centre and the reproduction barely stirs. With
one path, a state visited several times still gives one key-point per visit, so every cycle
keeps its amplitude.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from hmmlearn.hmm import GaussianHMM
from scipy.interpolate import PchipInterpolator

from ..hmm.engine import quiet_em
from ..preprocessing.scaling import Scaling
from ..preprocessing.timenorm import normalised_time
from .recognition import per_sample_log_likelihood
from .space import GestureSpace

#: :class:`~oc_imitation.model.TaskModel`'s retrievals: the demonstrations' mean in aligned
#: time (:mod:`.aligned`) or this module's key-points and PCHIP (the paper's Fig. 9).
RETRIEVALS = ("aligned", "keypoints")


class KeyPoints(NamedTuple):
    """Key-points of one Viterbi path.

    Attributes
    ----------
    s : array, shape (n_keys,)
        Strictly increasing normalised times in [0, 1].
    state : array of int, shape (n_keys,)
        State whose mean is the key-point's value.
    """

    s: np.ndarray
    state: np.ndarray


def keypoints(path: np.ndarray) -> KeyPoints:
    """Key-points at the mid-time of each state visit of a Viterbi ``path`` (Fig. 9).

    Parameters
    ----------
    path : array of int, shape (n_samples,)
    """
    n = len(path)
    starts = np.flatnonzero(np.r_[True, path[1:] != path[:-1]])
    ends = np.r_[starts[1:] - 1, n - 1]
    scale = max(n - 1, 1)
    s = np.r_[0.0, (starts + ends) / 2.0 / scale, 1.0]
    state = np.r_[path[0], path[starts], path[-1]]
    s, first = np.unique(s, return_index=True)  # a one-sample visit at an end repeats it
    return KeyPoints(s=s, state=state[first].astype(int))


def viterbi_keypoints(hmm: GaussianHMM, scaling: Scaling | GestureSpace,
                      demos: list[np.ndarray]) -> list[KeyPoints]:
    """Key-points of every demonstration's Viterbi path (demos: arrays (n_k, n_features))."""
    with quiet_em():
        return [keypoints(hmm.decode(scaling.apply(X), algorithm="viterbi")[1]) for X in demos]


def reference_demonstration(hmm: GaussianHMM, scaling: Scaling | GestureSpace,
                            demos: list[np.ndarray]) -> int:
    """Index of the demonstration with the highest per-sample log-likelihood (forward algorithm).

    Parameters
    ----------
    demos : list of array, shape (n_k, n_features)
        The training demonstrations' kept signals, signal units.
    """
    scores = [per_sample_log_likelihood(hmm, scaling, X) for X in demos]
    return int(np.argmax(np.nan_to_num(scores, nan=-np.inf)))


def generalised_trajectory(means: np.ndarray, keys: KeyPoints, n_samples: int) -> np.ndarray:
    """PCHIP through the key-points of one Viterbi path (Fig. 9).

    Parameters
    ----------
    means : array, shape (n_states, n_features)
        State means, in the unit the trajectory is wanted in.
    keys : KeyPoints
        Key-points of the reference demonstration's path (:func:`reference_demonstration`).
    n_samples : int
        Length of the time-normalised trajectory.

    Returns
    -------
    array, shape (n_samples, n_features)
    """
    values = means[keys.state]
    if len(keys.s) < 2:
        return np.repeat(values[:1], n_samples, axis=0)
    # PCHIP commutes with a per-column scale; interpolating in units of each column's size
    # keeps its slope arithmetic finite for signals near 1e-300 or 1e300.
    size = np.abs(values).max(axis=0)
    size = np.where(size > 0, size, 1.0)
    return PchipInterpolator(keys.s, values / size, axis=0)(normalised_time(n_samples)) * size
