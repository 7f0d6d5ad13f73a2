"""Variability d_i of each signal (Sec. 2.1, Eq. 2, Fig. 4), and the naive Euclidean d_i.

A left-right HMM with diagonal covariance is fitted to all demonstrations (hmmlearn, at most
2 EM iterations, initialised by cutting every demonstration into equal time segments). Each
demonstration's Viterbi path gives, at every sample t, the variance sigma_i^2(t) of the
visited state for signal i; Eq. 2 averages it over all samples of all demonstrations:

    d_i = sqrt( (1/T) sum_t sigma_i^2(t) ),   T = total number of samples.

Because the HMM aligns the demonstrations in time, d_i measures spatial spread only; the
naive measure of Sec. 2.1 compares samples at equal normalised time and so also counts
differences in timing.

Every demonstration is aligned over *all* the states: its path starts in the first state and
ends in the last (:class:`LeftRightHMM`, an end-state constraint in EM and in Viterbi). Without
it a path may stop in an early state and leave the rest of its samples to a few wide states,
and d_i then measures that, not the spread at equal phase.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..demonstrations.dataset import DemonstrationSet
from ..hmm.engine import quiet_em
from ..hmm.left_right import MAX_STATES, LeftRightHMM, left_right_hmm, left_right_states
from .scaling import Scaling, fit_scaling
from .timenorm import resampled_stack


class Variability(NamedTuple):
    """Result of :func:`hmm_variability`.

    Attributes
    ----------
    d : array, shape (n_signals,)
        d_i of Eq. 2, in each signal's unit; never below the signal's resolution.
    n_states : int
        States of the left-right HMM actually used.
    paths : list of array, shape (n_samples_k,)
        Viterbi state sequence of each demonstration: from state 0 to state n_states - 1.
    hmm : LeftRightHMM
        The left-right model, on standardised signals.
    scaling : Scaling
        The standardisation the HMM works in (the per-phase spreads of W(t) use it too,
        :mod:`oc_imitation.metric.timevarying`).
    """

    d: np.ndarray
    n_states: int
    paths: list[np.ndarray]
    hmm: LeftRightHMM
    scaling: Scaling


def hmm_variability(demo_set: DemonstrationSet, max_states: int = MAX_STATES,
                    n_iter: int = 2) -> Variability:
    """d_i of Eq. 2 from a left-right diagonal HMM (Sec. 2.1).

    Parameters
    ----------
    demo_set : DemonstrationSet
    max_states : int
        Upper bound on the states (the paper: 20); capped by :func:`left_right_states`.
    n_iter : int
        EM iterations (the paper: at most 2).

    Returns
    -------
    Variability
    """
    X, lengths = demo_set.stacked(), demo_set.lengths
    resolution = np.array([s.resolution for s in demo_set.signals])
    scaling = fit_scaling(X, floor=resolution)
    Z = scaling.apply(X)
    n_states = left_right_states(lengths, max_states)
    hmm = left_right_hmm(Z, lengths, n_states, n_iter)
    # Below the resolution a spread is not measurable, so floor there. Floor and average in
    # standardised units and rescale last: squares in signal units under- or overflow for
    # signals far from unit scale (|x| ~ 1e-160 or 1e160).
    var = np.maximum(np.diagonal(hmm.covars_, axis1=1, axis2=2), (resolution / scaling.scale) ** 2)
    offsets = np.cumsum([0, *lengths])
    with quiet_em():
        paths = [hmm.decode(Z[a:b], algorithm="viterbi")[1]
                 for a, b in zip(offsets[:-1], offsets[1:])]
    visited = np.concatenate(paths)
    return Variability(d=np.sqrt(var[visited].mean(axis=0)) * scaling.scale, n_states=n_states,
                       paths=paths, hmm=hmm, scaling=scaling)


def naive_variability(demo_set: DemonstrationSet, n_samples: int | None = None) -> np.ndarray:
    """Naive Euclidean d_i of Sec. 2.1: spread around the mean curve at equal normalised time.

    d_i = sqrt( (1/T) sum_t (x_i(t) - xbar_i(t))^2 ), averaged over all demonstrations, after
    resampling each to ``n_samples`` (default: the mean length).

    Returns
    -------
    array, shape (n_signals,)
        In each signal's unit.
    """
    stack = resampled_stack([d.values for d in demo_set.demos], n_samples)
    return np.sqrt(((stack - stack.mean(axis=0)) ** 2).mean(axis=(0, 1)))
