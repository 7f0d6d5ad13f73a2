r"""Time-varying weights W(t): the task constraints phase by phase (the paper's Sec. 5).

"Because the relative importance of each task constraint is computed over the whole
demonstration, it blurs out changes [...] These changes could, easily, be determined, by
looking at the variability of each state of the HMM separately." This module does that.

The left-right HMM of Sec. 2.1 (:func:`~oc_imitation.preprocessing.variability.hmm_variability`)
aligns the demonstrations in time, so each of its states is one phase of the task, and the
spread :math:`\sigma_{k,i}` of signal i across the demonstrations within state k is the
variability of that phase. The same transfer function f of Fig. 6 turns it into a per-phase weight,

    w_{k,i} = f(\sigma_{k,i}),

and W(t) is retrieved exactly as the trajectories are (Sec. 2.2, Fig. 9), but on these phases:
one key-point per phase visit of the reference demonstration's left-right path (the
demonstration the fully-connected HMM explains best), at the mid-time of the visit, valued
w_{k,i}, and PCHIP in between (:func:`phase_keypoints`). So W(t) keeps the 20 phases of the
left-right HMM; interpolating it through the few states BIC gives the fully-connected HMM (7
on pick-place) would average a phase where a pad matters with the approach where it does
not. The constant weights of Eq. 5 are untouched: d_i keeps the HMM's own state covariances
(Eq. 2), while :math:`\sigma_{k,i}` here is the spread across the demonstrations within the state,
less the sensor's noise (:func:`~oc_imitation.preprocessing.variability.state_spread`).

With time-varying weights the trajectories are retrieved on the same phases
(:func:`phase_means`): a model that weighs the hand relative to a pad at 1 during the phase
where it rests there must also retrieve where it rests, and the mean of one fully-connected
state that also covers the approach stops short of the pad (10 mm on pick-place). The
constant-weight model keeps the paper's retrieval from the fully-connected HMM.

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
    from ..encoding.retrieval import KeyPoints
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


def phase_means(variability: Variability, demos: list[np.ndarray]) -> np.ndarray:
    """Each phase's value: the mean over the demonstrations of each one's mean in the phase.

    Every demonstration counts once, however long it stays in the phase (as in
    :func:`~oc_imitation.preprocessing.variability.state_spread`).

    Parameters
    ----------
    variability : Variability
        The left-right HMM of Sec. 2.1; its Viterbi ``paths`` visit every phase.
    demos : list of array, shape (n_k, n_signals)
        The demonstrations, all signals, signal units.

    Returns
    -------
    array, shape (n_phases, n_signals)
    """
    out = np.zeros((variability.n_states, demos[0].shape[1]))
    for k in range(variability.n_states):
        parts = [X[path == k].mean(axis=0) for X, path in zip(demos, variability.paths)
                 if np.any(path == k)]
        out[k] = np.mean(parts, axis=0) if parts else np.concatenate(demos).mean(axis=0)
    return out


def phase_keypoints(variability: Variability, reference: int) -> KeyPoints:
    """Key-points of the reference demonstration's left-right path (Fig. 9 on the phases)."""
    from ..encoding.retrieval import keypoints

    return keypoints(variability.paths[reference])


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
