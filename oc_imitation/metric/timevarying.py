r"""Time-varying weights W(t): the task constraints phase by phase (the paper's Sec. 5).

"Because the relative importance of each task constraint is computed over the whole
demonstration, it blurs out changes [...] These changes could, easily, be determined, by
looking at the variability of each state of the HMM separately." This module does that.

The left-right HMM of Sec. 2.1 (:func:`~oc_imitation.preprocessing.variability.hmm_variability`)
aligns the demonstrations in time, so each of its states is one phase of the task and its
spread :math:`\sigma_{k,i}` of signal i is the variability of that phase across the
demonstrations. The same transfer function f of Fig. 6 turns it into a per-phase weight,

    w_{k,i} = f(\sigma_{k,i}),

and along a demonstration with left-right state posteriors :math:`\gamma_k(t)`

    w_i(t) = \sum_k \gamma_k(t) w_{k,i},

posterior-weighted (soft at the phase boundaries), then smoothed by a Gaussian of half a
mean state duration (scipy.ndimage). The constant weights of Eq. 5 are untouched:
:math:`d_i^2` is the mean of :math:`\sigma_{k,i}^2` over the visited samples.

A state visited by fewer than :data:`MIN_STATE_DEMOS` demonstrations or
:data:`MIN_STATE_SAMPLES` samples has no measurable spread across the demonstrations; it
falls back to the constant weight w_i = f(d_i) (``measured`` is False there, and the model
reports it).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ..demonstrations.dataset import Signal
from ..preprocessing.floor import quiet_em
from ..preprocessing.timenorm import resample
from ..preprocessing.transfer import DEFAULT_CUTOFF_FRACTION, DROP_THRESHOLD, transfer
from ..preprocessing.variability import Variability
from .weights import descriptions

#: A phase needs this many demonstrations visiting it ...
MIN_STATE_DEMOS = 2
#: ... and this many samples in all to measure its spread.
MIN_STATE_SAMPLES = 5
#: Points of the stored W(t) on normalised time [0, 1].
N_POINTS = 101


class WeightsOverTime(NamedTuple):
    """Result of :func:`weights_over_time`.

    Attributes
    ----------
    s : array, shape (n_points,)
        Normalised time in [0, 1].
    weight : array, shape (n_points, n_signals)
        w_i(t) in [0, 1].
    state_weight : array, shape (n_states, n_signals)
        w_{k,i} = f(sigma_{k,i}) of each left-right state (the constant weight where not
        measured).
    measured : array of bool, shape (n_states,)
        The state had enough demonstrations and samples to measure its spread.
    """

    s: np.ndarray
    weight: np.ndarray
    state_weight: np.ndarray
    measured: np.ndarray


def state_weights(variability: Variability, signals: tuple[Signal, ...],
                  cutoff_fraction: float = DEFAULT_CUTOFF_FRACTION) -> tuple[np.ndarray, np.ndarray]:
    """Per-state weights w_{k,i} = f(sigma_{k,i}) and which states were measurable.

    Returns
    -------
    state_weight : array, shape (n_states, n_signals)
    measured : array of bool, shape (n_states,)
    """
    resolution = np.array([s.resolution for s in signals])
    range_ = np.array([s.range for s in signals])
    w = transfer(variability.state_d, resolution, range_, cutoff_fraction)
    measured = ((variability.state_demos >= MIN_STATE_DEMOS)
                & (variability.state_samples >= MIN_STATE_SAMPLES))
    constant = transfer(variability.d, resolution, range_, cutoff_fraction)
    return np.where(measured[:, None], w, constant[None, :]), measured


def weights_over_time(variability: Variability, signals: tuple[Signal, ...],
                      reference: np.ndarray, n_points: int = N_POINTS,
                      cutoff_fraction: float = DEFAULT_CUTOFF_FRACTION) -> WeightsOverTime:
    """W(t) along one demonstration's time (formula in the module docstring).

    Parameters
    ----------
    variability : Variability
        The left-right HMM of Sec. 2.1 and its per-state spreads.
    signals : tuple of Signal
        Ranges and resolutions for f.
    reference : array, shape (n_samples, n_signals)
        The demonstration whose time the weights follow: the one retrieval regenerates
        the task from (:func:`~oc_imitation.encoding.retrieval.reference_demonstration`),
        so that W(t) and the retrieved trajectories share one time axis.
    n_points : int
        Samples of the result on normalised time.

    Returns
    -------
    WeightsOverTime
    """
    state_w, measured = state_weights(variability, signals, cutoff_fraction)
    with quiet_em():
        gamma = variability.hmm.predict_proba(variability.scaling.apply(reference))
    w = resample(gamma @ state_w, n_points)
    # half a mean state duration, so W(t) changes over about one phase, not in one sample
    sigma = 0.5 * n_points / max(variability.n_states, 1)
    w = np.clip(gaussian_filter1d(w, sigma, axis=0, mode="nearest"), 0.0, 1.0)
    return WeightsOverTime(np.linspace(0.0, 1.0, n_points), w, state_w, measured)



def kept_over_time(state_weight: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """Signals that matter in at least one measured phase: max_k w_{k,i} >= 0.1.

    With W(t), a signal strict in one phase and free in the others is encoded and reproduced
    even where its constant weight of Eq. 5 would drop it.

    Returns
    -------
    array of bool, shape (n_signals,)
    """
    rows = state_weight[measured] if measured.any() else state_weight
    return rows.max(axis=0) >= DROP_THRESHOLD


def description_shares(signals: tuple[Signal, ...], weight: np.ndarray,
                       usable: np.ndarray) -> np.ndarray:
    r"""How much each hand description counts at each instant (Sec. 3 with W(t)).

    For every hand coordinate (``r_hand`` x, say) the descriptions are its absolute signal
    and its relative ones, one per object (:func:`~.weights.descriptions`). Eq. 6 with one
    row per description, :math:`\sum_D w_D(t) (x - x_D(t))^2`, is minimised by their
    weighted mean, so the desired coordinate is :math:`\sum_D \alpha_D(t) x_D(t)` with
    :math:`\alpha_D = w_D / \sum w_D` over the descriptions not dropped at t
    (:math:`w_D(t) \ge 0.1`); where one description dominates, this is the paper's choice of
    the maximal weight, and as the weights change over the task the description changes
    with them, continuously. Where every description is dropped, the shares follow the raw
    weights (the coordinate then has weight 0 in the controller anyway).

    Parameters
    ----------
    weight : array, shape (n_samples, n_signals)
        W(t).
    usable : array of bool, shape (n_signals,)
        Signals that can be reproduced (encoded by the HMM).

    Returns
    -------
    array, shape (n_samples, n_signals)
        alpha_i(t) in [0, 1] in the description signals' columns (summing to 1 over each
        hand coordinate's descriptions), 0 elsewhere.
    """
    index = {s.name: i for i, s in enumerate(signals)}
    out = np.zeros_like(weight, dtype=float)
    for by_object in descriptions(signals).values():
        axes = {a for names in by_object.values() for a in names}
        for axis in sorted(axes):
            cols = [index[names[axis]] for names in by_object.values()
                    if axis in names and usable[index[names[axis]]]]
            if not cols:
                continue
            w = weight[:, cols]
            strong = np.where(w >= DROP_THRESHOLD, w, 0.0)
            w = np.where(strong.sum(axis=1, keepdims=True) > 0, strong, w + 1e-12)
            out[:, cols] = w / w.sum(axis=1, keepdims=True)
    return out
