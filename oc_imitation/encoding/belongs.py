r"""The belongs decision (Sec. 2.2): is a demonstration one of this task's.

Two thresholds, the shape's from held-out demonstrations, the offset's from its law
------------------------------------------------------------------------------------
The score is two statistics of different scales: log p(X) = log p(shape | offset) +
log p(offset), where the offset (the Student-t term, where the demonstration is made) is one
draw per demonstration and the shape N correlated draws. Per sample, the offset weighs 1/N: a
task whose other arm holds one posture in every demonstration would accept demonstrations
holding it anywhere (the paper's hammer-static and hammer-random tasks differ only there).
So each statistic gets its own test, at half the rejection rate :math:`\alpha` = 0.5 % each
(:data:`PREDICTION_LEVEL` = 1 - :math:`\alpha`): a new demonstration of the task is rejected
by either in at most :math:`\alpha`.

*The shape.* :func:`leave_one_out_scores` scores each training demonstration with a model
learnt on the others (components, HMM with the chosen number of states, and the densities
above: every part re-estimated), so a new demonstration of the task is compared with how
well unseen demonstrations of the task are explained, not with the over-fitted training
scores. Its per-sample shape score (the per-sample log-likelihood without the offset term)
must be at least the lower bound of a prediction interval for a new held-out value:

.. math::
    \mathrm{threshold} = \bar\ell - t_{K-1}(1 - \alpha / 2)\; \max(s_\ell,\ \sqrt{D_x / (2N)})\;
                         \sqrt{1 + 1/K},

with :math:`\ell_k = \max(\mathrm{LOO}_k,\ \operatorname{median} - 3.5 \cdot 1.4826\,
\operatorname{MAD})` and :math:`\bar\ell, s_\ell` their mean and standard deviation: if the
held-out values of the task's demonstrations are Gaussian with unknown mean and spread, a
new one falls below it in :math:`\alpha / 2` of the cases (the same posterior predictive as
the offset term above). One outlying demonstration (a modified z-score below -3.5,
:data:`OUTLIER_Z`) is clipped at that bound first, so that it cannot drag the threshold down
to let other gestures in; values that are only spread out widen the threshold as they
should. The floor is the smallest spread a log-likelihood of N samples in :math:`D_x`
dimensions can have per sample, that of independent samples (half a chi-square's variance,
over N; :math:`D_x` counts the variables scored: every signal and its two derivatives).
With two demonstrations (1 degree of freedom) the bound is wide: two scores say
little about a third.

*The offset.* Its law is known: the model's own posterior predictive. With
:math:`r_i = (\bar x_i - m_i) / q_i` the log-density is :math:`c - \tfrac{\nu+1}{2} \sum_i
\log(1 + r_i^2/\nu)`, :math:`\nu = K - 1`, and for a new demonstration of the task
:math:`r_i = \rho_i t_i` with :math:`t_i \sim t_\nu`, where :math:`\rho_i \le 1` is the
spread of the training means over its floored value (:func:`offset_spread_ratio`: the floor
widens the density the demonstration is scored with, not the spread the means were seen to
have). :func:`offset_distribution` integrates this law numerically (each signal's term is
binned from its exact CDF, the D terms convolved), deterministic and exact up to the grid.
The shape's kind of bound on five held-out offsets was a loose test (:math:`t_4(0.9975)` =
5.6 of their standard deviations below their mean; in the paper's tasks it let other tasks
in). The law's own :math:`\alpha / 2` quantile is
the threshold, as far into its tail as the held-out demonstrations demand: the law treats
the signals as independent, and correlated signals (one motion seen in several frames) add
their terms coherently, spreading the sum wider. Each held-out offset has its probability
:math:`p_k` under its own held-out model's law (:attr:`HeldOutScores.offset_p`, uniform if
the law is right) and :math:`z_k = \Phi^{-1}(p_k)`. The m values below the law's median
(:math:`z_k < 0`) say how far its lower tail reaches: under the law their squares sum to a
:math:`\chi^2_m`, and the spread they prove beyond it, at the same level, is the lower
confidence bound :math:`\phi = \max(1,\ \sum_{z_k < 0} z_k^2 / \chi^2_m(1 - \alpha / 2))`
(folds treated as independent; :math:`\phi = 1` when m = 0). Then

.. math::
    \mathrm{offset\ threshold} = F^{-1}\bigl(\Phi(\sqrt{\phi}\; \Phi^{-1}(\alpha / 2))\bigr),

F the law's CDF (:func:`offset_threshold`). With five demonstrations it moves the threshold
only when they contradict the law; with many the bound approaches the spread they show, but
slowly: 6 signals driven by 2 common factors, 30 demonstrations, reject 2.8 % of new ones
(the shape's kind of bound on the same held-out values: 4.4 %; nominal 0.25 %).

Among the models the user learnt: the most likely one only
-----------------------------------------------------------
Both tests above hold a recording to its own model alone, so they control how often a
recording of the task is rejected, not how often another gesture's is accepted: that depends
on how far apart the gestures are, and where two gestures' scores overlap no threshold on one
model's score separates them. Given the other models (:func:`belongs_among`), model j says
a recording belongs only if its own tests accept it **and** its log-likelihood is the highest
of all: the maximum-likelihood decision between the gestures the user learnt, with equal
priors. Among those gestures each recording then belongs to at most one model, so the
false-accept rate (recordings of one learnt gesture that another model accepts, over every
recording x other model pair) is at most the argmax's confusion rate over C - 1, and on
data drawn from the models themselves it is the Bayes error of the likelihood-ratio test.
A recording of a gesture no model was learnt for has no such guard: the most likely model
takes it unless its own tests reject it, which they do at the rate its held-out scores set
(measured, not promised).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from scipy.special import gammaln
from scipy.stats import chi2, norm
from scipy.stats import t as student_t

from .offset import Complement, between_spread, fit_complement
from .recognition import (
    MIN_DEMOS_PER_MODE,
    Recognizer,
    fit_recognizer,
    log_likelihood,
    log_likelihoods,
    mode_groups,
    recognition_phases,
    recordings,
)

#: One-sided level of the prediction bound on a new demonstration's score (the lower end
#: of a two-sided 99 % prediction interval).
PREDICTION_LEVEL = 0.995
#: Held-out scores more than this many robust standard deviations below their median are
#: outliers (the modified z-score rule of Iglewicz & Hoaglin) and are clipped there.
OUTLIER_Z = 3.5
#: MAD -> standard deviation of a Gaussian.
_MAD_TO_SIGMA = 1.4826


def offset_spread_ratio(demos: list[np.ndarray], resolutions: np.ndarray) -> np.ndarray:
    """Compute rho_i, the spread of the demonstrations' means over its floored value.

    The floored spread is that of :func:`fit_complement`; rho_i is 1 where the floor did
    not bind, or with one demonstration.

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
    resolutions : array, shape (n_signals,)

    Returns
    -------
    array, shape (n_signals,)
        In [0, 1].
    """
    means = np.stack([np.asarray(D, dtype=float).mean(axis=0) for D in demos])
    if len(means) < 2:  # no spread measured: the floor is all there is
        return np.ones(means.shape[1])
    return np.minimum(between_spread(means, np.asarray(resolutions, dtype=float)), 1.0)


#: Bins of each signal's term in :func:`offset_distribution`.
_OFFSET_BINS = 2048


class OffsetDistribution(NamedTuple):
    """Law of a new demonstration's :func:`offset_log_density`, on a grid.

    What :func:`offset_distribution` returns.

    Attributes
    ----------
    log_density : array, shape (n_edges,)
        Increasing grid of log p(offset) values, nats, up to its maximum.
    cdf : array, shape (n_edges,)
        P(log p(offset) <= log_density), increasing from 0 to 1 (the mass beyond the grid,
        ``tail`` a signal, sits in its lowest bin), summed from the low tail so that small
        probabilities keep their precision.
    """

    log_density: np.ndarray
    cdf: np.ndarray


def offset_distribution(complement: Complement, spread_ratio: np.ndarray,
                        tail: float = 1e-9) -> OffsetDistribution:
    r"""Integrate the law of a new demonstration's :func:`offset_log_density`.

    The law under the posterior predictive of the training demonstrations' means (module
    doc, "The offset").

    With :math:`r_i = (\bar x_i - m_i) / q_i`, the log-density is
    :math:`c - \tfrac{\nu + 1}{2} \sum_i u_i`, :math:`u_i = \log(1 + r_i^2 / \nu)`, and for
    a new demonstration :math:`r_i = \rho_i t_i`, :math:`t_i \sim t_\nu` independent,
    :math:`\rho_i` = ``spread_ratio``: :math:`P(u_i \le c) = 2 F_\nu(\sqrt{\nu (e^c - 1)}
    / \rho_i) - 1` exactly. Each term's law is binned and the D terms convolved (FFT), a
    deterministic numerical integration.

    Parameters
    ----------
    complement : Complement
    spread_ratio : array, shape (n_signals,)
        :func:`offset_spread_ratio`; 0 for a signal that is the same in every
        demonstration (its term is then always 0; if every one is, all count as 1).
    tail : float
        Mass per signal left beyond the grid.
    """
    nu = float(complement.offset_dof)
    q = np.asarray(complement.offset_scale, dtype=float)
    rho = np.asarray(spread_ratio, dtype=float)
    const = float(np.sum(gammaln((nu + 1) / 2) - gammaln(nu / 2)
                         - 0.5 * np.log(nu * np.pi) - np.log(q)))
    if not np.any(rho > 0):  # no spread measured (every mean the same): only the floor
        rho = np.ones_like(rho)
    rho = rho[rho > 0]  # a signal the same in every demonstration adds 0
    top = float(np.log1p((rho.max() * student_t.isf(tail / (2 * rho.size), nu)) ** 2 / nu))
    h = top / (_OFFSET_BINS - 1)
    edges = (np.arange(_OFFSET_BINS + 1) - 0.5) * h  # bin j holds u in [(j - 1/2) h, (j + 1/2) h)
    edges[0] = 0.0
    n = rho.size * _OFFSET_BINS
    nfft = 1 << int(np.ceil(np.log2(n)))
    spectrum = np.ones(nfft // 2 + 1, dtype=complex)
    # Signals of the same ratio (every unfloored one: 1) share one term's law.
    for r, count in zip(*np.unique(rho, return_counts=True), strict=True):
        cdf = 2.0 * student_t.cdf(np.sqrt(nu * np.expm1(edges)) / r, nu) - 1.0
        pmf = np.diff(cdf)
        pmf[-1] += 1.0 - cdf[-1]
        spectrum *= np.fft.rfft(pmf, nfft) ** count
    pmf = np.clip(np.fft.irfft(spectrum, nfft)[:n], 0.0, None)
    beyond = np.cumsum(pmf[::-1])[::-1]  # P(sum of u in bin j or above)
    # P(sum of u >= the upper edge (j + 1/2) h of bin j) = mass of the bins above j.
    u = np.r_[0.0, (np.arange(n) + 0.5) * h]
    sf = np.r_[beyond[0], beyond[1:], 0.0] / beyond[0]
    return OffsetDistribution((const - (nu + 1) / 2 * u)[::-1], sf[::-1])


def offset_cdf(distribution: OffsetDistribution, value: float) -> float:
    """Return P(log p(offset) <= value) for a new demonstration of the task.

    Linear between the grid's values.
    """
    return float(np.interp(value, distribution.log_density, distribution.cdf,
                           left=0.0, right=1.0))


def offset_quantile(distribution: OffsetDistribution, probability: float) -> float:
    """Return the value a new demonstration's log p(offset) falls below with ``probability``."""
    x, F = distribution.log_density, distribution.cdf
    # F rises from 0 at the grid's lowest value; its last point at 0 starts the inverse.
    first = max(int(np.searchsorted(F, 0.0, side="right")) - 1, 0)
    return float(np.interp(probability, F[first:], x[first:]))


class HeldOutScores(NamedTuple):
    """:func:`leave_one_out_scores`: each training demonstration under a model of the others.

    Attributes
    ----------
    score : array, shape (K,)
        Per-sample log p(X), nats per sample.
    shape : array, shape (K,)
        Per-sample log p(shape | offset): ``score`` without the offset term, nats per sample.
    offset : array, shape (K,)
        log p(offset), nats (not divided by N).
    offset_p : array, shape (K,)
        P(log p(offset) <= ``offset``) under the held-out model's own predictive
        (:func:`offset_cdf`): uniform on (0, 1) if the predictive is right.
    """

    score: np.ndarray
    shape: np.ndarray
    offset: np.ndarray
    offset_p: np.ndarray


def leave_one_out_scores(demos: list[np.ndarray], kept: np.ndarray, ranges: np.ndarray,
                         resolutions: np.ndarray, n_states: int,
                         n_modes: int = 1) -> HeldOutScores:
    """:func:`log_likelihood` of each demonstration under a model of the others.

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
        Every signal of each training demonstration, signal units.
    kept : array of bool, shape (n_signals,)
    ranges, resolutions : array, shape (n_signals,)
    n_states : int
        States of the model chosen on all demonstrations (capped by the data left).
    n_modes : int
        Modes of the recognition HMM (:func:`~.recognition.fit_recognizer`), each held-out
        model's own groups found among the demonstrations it learns from.

    Returns
    -------
    HeldOutScores
    """
    kept = np.asarray(kept, dtype=bool)
    scores, offsets, offset_p = [], [], []
    for k in range(len(demos)):
        rest = [d for j, d in enumerate(demos) if j != k]
        recognizer = fit_recognizer(rest, ranges, resolutions, n_states, n_modes=n_modes)
        complement = fit_complement(rest, kept, resolutions)
        ll = log_likelihood(recognizer, complement, demos[k])
        scores.append(ll.total / demos[k].shape[0])
        offsets.append(ll.offset)
        law = offset_distribution(complement, offset_spread_ratio(rest, resolutions))
        offset_p.append(offset_cdf(law, ll.offset))
    score, offset = np.array(scores), np.array(offsets)
    return HeldOutScores(score, score - offset / np.array([len(d) for d in demos]), offset,
                         np.array(offset_p))


#: Most modes :func:`held_out_modes` tries.
MAX_MODES = 2


class HeldOutModes(NamedTuple):
    """:func:`held_out_modes`: the recognition HMM, its modes chosen, and its held-out scores.

    Attributes
    ----------
    recognizer : Recognizer
        :func:`~.recognition.fit_recognizer` on every demonstration, ``n_modes`` modes.
    n_modes : int
        Its modes.
    held : HeldOutScores
        :func:`leave_one_out_scores` with that many modes: what the thresholds read.
    complement : Complement
        :func:`~.offset.fit_complement` on every demonstration.
    """

    recognizer: Recognizer
    n_modes: int
    held: HeldOutScores
    complement: Complement


def _gain(before: np.ndarray, after: np.ndarray) -> float:
    """Sum the log-likelihood gains, nats; 0 where both are -inf (too short for either)."""
    both = np.isneginf(before) & np.isneginf(after)
    return float(np.sum(np.where(both, 0.0, after - before)))


def held_out_modes(demos: list[np.ndarray], kept: np.ndarray, ranges: np.ndarray,
                   resolutions: np.ndarray, n_states: int) -> HeldOutModes:
    r"""Choose how many modes the recognition HMM has: the held-out likelihood decides.

    One mode, then one more while the demonstrations' held-out log-likelihood
    (:func:`leave_one_out_scores`, every part re-learnt without the demonstration held
    out, its modes too) grows, up to :data:`MAX_MODES`:
    :math:`\sum_k \log p^{(M+1)}_{-k}(X_k) > \sum_k \log p^{(M)}_{-k}(X_k)`. The modes
    share the model's phases, so a split spends the same Gaussians on two ways of making
    the gesture instead of one finer one, and a held-out likelihood needs no parameter
    count: a split only wins where the demonstrations are made in distinct ways. The
    held-out scores are computed only for a split that fits the demonstrations it is
    learnt from better than one mode does: a maximum-likelihood fit explains held-out data
    no better, in expectation, than its own (its optimism is >= 0). Counts whose groups
    would be smaller than :data:`~.recognition.MIN_DEMOS_PER_MODE` are not tried.

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
    kept : array of bool, shape (n_signals,)
    ranges, resolutions : array, shape (n_signals,)
    n_states : int
        As :func:`leave_one_out_scores`.
    """
    lengths = np.array([len(d) for d in demos], dtype=float)
    complement = fit_complement(demos, kept, resolutions)
    prepared = recordings(demos)

    def fitted_total(recognizer: Recognizer) -> np.ndarray:
        return np.array([ll.total for ll in log_likelihoods(recognizer, complement, prepared)])

    recognizer = fit_recognizer(demos, ranges, resolutions, n_states)
    fit = fitted_total(recognizer)
    n_modes, held = 1, leave_one_out_scores(demos, kept, ranges, resolutions, n_states)
    phases = recognition_phases([len(d) for d in demos], n_states)
    for m in range(2, MAX_MODES + 1):
        if mode_groups(demos, ranges, m, phases).max() < m - 1:  # fit_recognizer would not split
            break
        if len(demos) - 1 < m * MIN_DEMOS_PER_MODE:  # nor would any held-out model
            break
        more = fit_recognizer(demos, ranges, resolutions, n_states, n_modes=m)
        more_fit = fitted_total(more)
        if not _gain(fit, more_fit) > 0:
            break
        more_held = leave_one_out_scores(demos, kept, ranges, resolutions, n_states, n_modes=m)
        if not _gain(held.score * lengths, more_held.score * lengths) > 0:
            break
        recognizer, fit, n_modes, held = more, more_fit, m, more_held
    return HeldOutModes(recognizer, n_modes, held, complement)


def belongs_threshold(loo_scores: np.ndarray, n_dims: int, n_samples: float,
                      level: float = PREDICTION_LEVEL) -> float:
    """Lower prediction bound of a held-out score (formula in the module docstring).

    Parameters
    ----------
    loo_scores : array, shape (K,)
        :func:`leave_one_out_scores`.
    n_dims : int
        D_x, the variables the score is a density of (every signal and its two derivatives).
    n_samples : float
        N, the demonstrations' mean number of samples (1 for the offset's log-density, a
        single draw of ``n_dims`` signals).
    level : float
        One-sided level of the bound: a new held-out score falls below it with
        probability 1 - level.
    """
    finite = np.asarray(loo_scores, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return -np.inf
    median = float(np.median(finite))
    spread = _MAD_TO_SIGMA * float(np.median(np.abs(finite - median)))
    x = np.maximum(finite, median - OUTLIER_Z * spread)
    K = x.size
    floor = float(np.sqrt(n_dims / (2.0 * max(n_samples, 1.0))))
    sd = max(float(x.std(ddof=1)) if K > 1 else 0.0, floor)
    quantile = float(student_t.ppf(level, max(K - 1, 1)))
    return float(x.mean() - quantile * sd * np.sqrt(1.0 + 1.0 / K))


#: Held-out probabilities are kept this far from 0 and 1 (the grid's own precision).
_P_CLIP = 1e-9
#: Lowest tail probability the offset threshold is read at (the grid's precision).
_ALPHA_MIN = 1e-12


def offset_threshold(complement: Complement, spread_ratio: np.ndarray, held_p: np.ndarray,
                     level: float = PREDICTION_LEVEL) -> float:
    """Lowest log p(offset) of a demonstration that belongs (formula in the module doc).

    The 1 - ``level`` quantile of :func:`offset_distribution`, moved further into its tail
    by as much extra spread as the held-out demonstrations prove.

    Parameters
    ----------
    complement : Complement
        The model's, learnt on every demonstration.
    spread_ratio : array, shape (n_signals,)
        :func:`offset_spread_ratio` of the same demonstrations.
    held_p : array, shape (K,)
        :attr:`HeldOutScores.offset_p`.
    level : float
        A new demonstration of the task falls below the threshold with probability
        1 - level when the predictive is right.

    Returns
    -------
    float
        Nats.
    """
    p = np.asarray(held_p, dtype=float)
    z = norm.ppf(np.clip(p[np.isfinite(p)], _P_CLIP, 1.0 - _P_CLIP))
    # Only values below the law's median say how far its lower tail reaches; given how many
    # there are, their squares are chi-square with as many degrees of freedom.
    low = z[z < 0]
    inflation = (max(1.0, float(np.sum(low ** 2) / chi2.ppf(level, low.size)))
                 if low.size else 1.0)
    alpha = max(float(norm.cdf(np.sqrt(inflation) * norm.ppf(1.0 - level))), _ALPHA_MIN)
    law = offset_distribution(complement, spread_ratio, tail=min(1e-9, 1e-3 * alpha))
    return offset_quantile(law, alpha)


def belongs_among(scores: Sequence[float], accepted: Sequence[bool]) -> np.ndarray:
    """Decide which models a recording belongs to, from their scores and own decisions.

    At most one: the most likely, and only if its own tests accept it (module doc).

    Parameters
    ----------
    scores : sequence of float, length n_models
        Each model's log-likelihood of the recording (per sample; -inf where impossible).
    accepted : sequence of bool, length n_models
        Each model's own decision (shape and offset thresholds).

    Returns
    -------
    array of bool, shape (n_models,)
        True at the first highest score if that model accepts, False everywhere else.
    """
    s = np.asarray(scores, dtype=float)
    out = np.zeros(s.shape, dtype=bool)
    if s.size and np.isfinite(s).any():
        best = int(np.argmax(np.where(np.isnan(s), -np.inf, s)))
        out[best] = bool(np.asarray(accepted, dtype=bool)[best])
    return out
