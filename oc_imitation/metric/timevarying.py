r"""Time-varying weights W(t): the task constraints phase by phase (the paper's Sec. 5).

"Because the relative importance of each task constraint is computed over the whole
demonstration, it blurs out changes [...] These changes could, easily, be determined, by
looking at the variability of each state of the HMM separately." This module does that.

The left-right HMM of Sec. 2.1 (:func:`~oc_imitation.preprocessing.variability.hmm_variability`)
aligns the demonstrations in time, so each of its states is one phase of the task, and the
spread :math:`\sigma_{k,i}` of signal i across the demonstrations within state k is the
variability of that phase. The same transfer function f of Fig. 6 turns it into a per-phase weight,

    w_{k,i} = f(\sigma_{k,i}),

and at each sample of a demonstration, with its left-right state posteriors
:math:`\gamma_k(t)`,

    w_i(t) = \sum_k \gamma_k(t) w_{k,i}

(:func:`sample_weights`), posterior-weighted, so soft at the phase boundaries. The model
(:class:`~oc_imitation.model.TaskModel`) then retrieves W(t) exactly as it retrieves the
trajectories (Sec. 2.2): each state of the fully-connected HMM gets the posterior-weighted
mean of these weights, and PCHIP interpolates them along the reference Viterbi path's
key-points, so W(t) is smooth and on the time axis of the retrieved trajectories. The
constant weights of Eq. 5 are untouched: d_i keeps the HMM's own state covariances (Eq. 2),
while :math:`\sigma_{k,i}` here is the spread across the demonstrations within the state
(:func:`~oc_imitation.preprocessing.variability.state_spread`).

A state visited by fewer than :data:`MIN_STATE_DEMOS` demonstrations or
:data:`MIN_STATE_SAMPLES` samples has no measurable spread across the demonstrations; it
falls back to the constant weight w_i = f(d_i) (``measured`` is False there, and the model
reports it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..demonstrations.dataset import Signal
from ..preprocessing.transfer import DEFAULT_CUTOFF_FRACTION, DROP_THRESHOLD, transfer

if TYPE_CHECKING:  # the core layer and task configs import this module without hmmlearn
    from ..preprocessing.variability import Variability

#: What the controller weighs by: the constant w_i of Eq. 5 (the paper) or W(t).
WEIGHT_MODES = ("constant", "time-varying")

#: A phase needs this many demonstrations visiting it ...
MIN_STATE_DEMOS = 2
#: ... and this many samples in all to measure its spread.
MIN_STATE_SAMPLES = 5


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


def sample_weights(variability: Variability, signals: tuple[Signal, ...],
                   demos: list[np.ndarray],
                   cutoff_fraction: float = DEFAULT_CUTOFF_FRACTION) -> list[np.ndarray]:
    """w_i(t) = sum_k gamma_k(t) w_{k,i} at every sample of each demonstration.

    Parameters
    ----------
    variability : Variability
        The left-right HMM of Sec. 2.1 and its per-state spreads.
    signals : tuple of Signal
        Ranges and resolutions for f.
    demos : list of array, shape (n_k, n_signals)
        The demonstrations, all signals, signal units.

    Returns
    -------
    list of array, shape (n_k, n_signals)
        In [0, 1].
    """
    from ..preprocessing.hmmlearn_compat import quiet_em

    state_w, _ = state_weights(variability, signals, cutoff_fraction)
    with quiet_em():
        gamma = variability.hmm.predict_proba(variability.scaling.apply(np.concatenate(demos)),
                                              [len(X) for X in demos])
    bounds = np.cumsum([0, *(len(X) for X in demos)])
    return [gamma[a:b] @ state_w for a, b in zip(bounds[:-1], bounds[1:])]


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


#: How long a change of description takes (Gaussian sigma, fraction of the task): one phase
#: of the left-right HMM at its 20 states. Measured on pick-place (8 seeds x 8 placements,
#: before issue 12's simulator):
#: half a phase (0.025) left 50/64 time-varying reproductions feasible, one phase 55/64, with
#: the same grasp and release errors.
SWITCH_FRACTION = 0.05


def description_shares(weight: np.ndarray, switch_fraction: float = SWITCH_FRACTION) -> np.ndarray:
    r"""Which description of a hand is reproduced at each instant (Sec. 3 with W(t)).

    Sec. 3 reproduces, for each hand, the description (absolute, or relative to an object)
    "with maximal weights". With W(t) the same rule is applied at each instant (and, Eq. 6
    being diagonal, to each hand coordinate), so the description changes as the task goes on
    (relative to the cube while reaching it, to the place while going there). A hard switch
    would make the desired path jump by the distance between the two descriptions' targets;
    the choice is therefore smoothed in time by a Gaussian of ``switch_fraction`` of the task
    (scipy.ndimage), and the desired path is the share-weighted mean of the descriptions.
    Away from a switch one description has share 1: the paper's choice exactly.

    Parameters
    ----------
    weight : array, shape (n_samples, n_descriptions)
        Each description's weight over time; ties go to the first.
    switch_fraction : float
        Sigma of the smoothing, as a fraction of the task (0: hard switches).

    Returns
    -------
    array, shape (n_samples, n_descriptions)
        Shares in [0, 1], each row summing to 1.
    """
    from scipy.ndimage import gaussian_filter1d

    weight = np.asarray(weight, dtype=float)
    n = weight.shape[0]
    choice = np.zeros_like(weight)
    choice[np.arange(n), np.argmax(weight, axis=1)] = 1.0
    sigma = switch_fraction * max(n - 1, 1)
    if sigma > 0:
        choice = gaussian_filter1d(choice, sigma, axis=0, mode="nearest")
    return choice / choice.sum(axis=1, keepdims=True)
