"""Retrieval (Sec. 2.2, Fig. 9): a generalised trajectory from the fully-connected HMM.

For each training demonstration: its Viterbi state sequence -> the state means along it ->
one key-point per visit of a state, at the mid-time (t1 + t2) / 2 of the visit, in normalised
time s in [0, 1] -> a piecewise cubic Hermite interpolant (scipy's PCHIP, which does not
overshoot between key-points). The first and last visited states also give key-points at
s = 0 and s = 1, so the curve spans the whole task instead of starting half a state late.

Which Viterbi path: every training demonstration's. Their interpolants are averaged at equal
normalised time, so no single demonstration's timing is privileged and a state visited
several times (cyclic tasks) still gives one key-point per visit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from hmmlearn.hmm import GaussianHMM
from scipy.interpolate import PchipInterpolator

from ..preprocessing.floor import quiet_em
from ..preprocessing.scaling import Scaling
from ..preprocessing.timenorm import normalised_time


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


def viterbi_keypoints(hmm: GaussianHMM, scaling: Scaling, demos: list[np.ndarray]) -> list[KeyPoints]:
    """Key-points of every demonstration's Viterbi path (demos: arrays (n_k, n_features))."""
    with quiet_em():
        return [keypoints(hmm.decode(scaling.apply(X), algorithm="viterbi")[1]) for X in demos]


def generalised_trajectory(means: np.ndarray, keys: list[KeyPoints], n_samples: int) -> np.ndarray:
    """PCHIP through the key-points of every path, averaged over paths (Fig. 9).

    Parameters
    ----------
    means : array, shape (n_states, n_features)
        State means, in the unit the trajectory is wanted in.
    keys : list of KeyPoints
    n_samples : int
        Length of the time-normalised trajectory.

    Returns
    -------
    array, shape (n_samples, n_features)
    """
    s_out = normalised_time(n_samples)
    curves = []
    for kp in keys:
        values = means[kp.state]
        if len(kp.s) < 2:
            curves.append(np.repeat(values[:1], n_samples, axis=0))
            continue
        curves.append(PchipInterpolator(kp.s, values, axis=0)(s_out))
    return np.mean(curves, axis=0)
