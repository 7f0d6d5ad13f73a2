r"""How long a gesture stays in each phase: learnt dwell times and the forward algorithm.

A left-right HMM with one self-transition a state has geometric dwell times, whose most
likely value is one sample: a recording may rush through a phase the demonstrations all
held for a while, and the score does not notice. Here each phase k of the recognition HMM
is a chain of :math:`m_k` stages that share its Gaussian, each stage left with probability
:math:`1 - a_k` (the expanded-state form of an explicit-duration HMM). The dwell time in
phase k, a sum of :math:`m_k` geometric variables on {1, 2, ...}, is negative binomial:

.. math::
    \mathrm E[d_k] = \frac{m_k}{1 - a_k}, \qquad
    \operatorname{Var}[d_k] = \frac{m_k\, a_k}{(1 - a_k)^2},

and :func:`fit_dwell` matches both moments to the dwell times the training demonstrations
show (:math:`m_k = \mu_k^2 / (\mu_k + \sigma_k^2)`, rounded, at most :data:`MAX_STAGES`
and half the phase's shortest dwell seen; then :math:`a_k = 1 - m_k / \mu_k`, which keeps the mean exact). With one stage it is the
left-right HMM of Sec. 2.1; with :math:`\sigma_k^2 \to 0` the phase lasts exactly
:math:`\mu_k` samples.

:func:`forward_log_likelihoods` is the forward algorithm of Sec. 2.2 (Rabiner's scaled
recursion) on the expanded chain: every path starts in the first stage of the first phase,
moves to the same or the next stage, and the recording ends when the last phase's last
stage is left (the exit probability is part of the likelihood), so the score is the
probability density of the whole recording as a complete gesture, lengths included.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

#: Most stages a phase's dwell chain has (the forward pass costs stages x phases a sample).
MAX_STAGES = 4


class DwellChain(NamedTuple):
    r"""Each phase's dwell-time law (module doc).

    Phase k is ``stages[k]`` stages, each left with probability ``1 - stay[k]``.

    Attributes
    ----------
    stages : array of int, shape (n_phases,)
        :math:`m_k \ge 1`.
    stay : array, shape (n_phases,)
        :math:`a_k \in [0, 1)`.
    """

    stages: np.ndarray
    stay: np.ndarray


def fit_dwell(durations: np.ndarray, max_stages: int = MAX_STAGES) -> DwellChain:
    r"""Moment-matched negative-binomial dwell times, one law a phase (module doc).

    The variance of each phase's dwell time is shrunk towards the pooled squared
    coefficient of variation of all phases times its squared mean (one pseudo-observation
    of it), and is at least :math:`\mu_k / 4`, so that two demonstrations that happen to
    agree do not make a phase's duration exact. A phase's chain has at most half as many
    stages as its shortest dwell time seen (its least possible duration).

    Parameters
    ----------
    durations : array, shape (n_demos, n_phases)
        Samples each training demonstration spends in each phase (Viterbi path), >= 1.

    Returns
    -------
    DwellChain
    """
    d = np.atleast_2d(np.asarray(durations, dtype=float))
    mu = np.maximum(d.mean(axis=0), 1.0)
    n = d.shape[0]
    ss = ((d - d.mean(axis=0)) ** 2).sum(axis=0) if n > 1 else np.zeros_like(mu)
    cv2 = float(np.mean(ss / max(n - 1, 1) / mu ** 2)) if n > 1 else 1.0
    var = np.maximum((ss + cv2 * mu ** 2) / n, mu / 4.0)
    stages = np.clip(np.round(mu ** 2 / (mu + var)), 1, max_stages).astype(int)
    # A phase lasts at least its stage count: at most half its shortest dwell seen, so that
    # a recording twice as fast as every demonstration can still pass.
    stages = np.minimum(stages, np.floor(d.min(axis=0) / 2.0).astype(int)).clip(1)
    return DwellChain(stages, 1.0 - stages / mu)


def viterbi_durations(paths: list[np.ndarray], n_phases: int) -> np.ndarray:
    """Count the samples each path spends in each phase.

    Parameters
    ----------
    paths : list of array of int, shape (n_k,)
        Phase of each sample (a left-right path: non-decreasing).

    Returns
    -------
    array, shape (n_paths, n_phases)
    """
    return np.stack([np.bincount(p, minlength=n_phases)[:n_phases] for p in paths])


def chain_transitions(chain: DwellChain) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Expand the chain: transition matrix, exit probability and phase of each stage.

    Returns
    -------
    transmat : array, shape (S, S)
        S = sum of ``stages``; stage s goes to s (``stay``) or s + 1.
    exit : array, shape (S,)
        Probability of leaving the last stage at the end of the recording (0 elsewhere).
    phase : array of int, shape (S,)
        The phase whose Gaussian each stage emits.
    """
    phase = np.repeat(np.arange(len(chain.stages)), chain.stages)
    a = chain.stay[phase]
    S = len(phase)
    transmat = np.diag(a) + np.diag(1.0 - a[:-1], 1)
    exit_p = np.zeros(S)
    exit_p[-1] = 1.0 - a[-1]
    return transmat, exit_p, phase


def forward_log_likelihood(log_emission: np.ndarray, chain: DwellChain) -> float:
    """Forward algorithm: log p(x_1 .. x_N) of one recording under the dwell chain, nats.

    :func:`forward_log_likelihoods` of one recording.

    Parameters
    ----------
    log_emission : array, shape (n_samples, n_phases)
        log p(x_t | phase k).
    chain : DwellChain

    Returns
    -------
    float
        -inf when no path of the chain fits (fewer samples than stages).
    """
    return float(forward_log_likelihoods([log_emission], chain)[0])


def forward_log_likelihoods(log_emissions: Sequence[np.ndarray], chain: DwellChain) -> np.ndarray:
    r"""Forward algorithm: log p(x_1 .. x_N) of each recording under the dwell chain, nats.

    The left-right chain's recursion in logs,
    :math:`\alpha_t(s) = \log(e^{\alpha_{t-1}(s) + \log a_s} + e^{\alpha_{t-1}(s-1) +
    \log(1 - a_{s-1})}) + b_t(s)`, is a first-order linear recurrence in t for each stage s
    once the stage before it is known, so it is solved a stage at a time over every sample
    at once: with :math:`G_t = \sum_{v \le t} (\log a_s + b_v(s))`,
    :math:`\alpha_t(s) = G_t + \log \sum_{\tau \le t} e^{w_\tau}`,
    :math:`w_\tau = \alpha_{\tau-1}(s-1) + \log(1 - a_{s-1}) + b_\tau(s) - G_\tau`
    (``numpy.logaddexp.accumulate``). The emissions are taken relative to each sample's
    largest, whose logs are added back.

    Every recording runs in the same pass, each a row of an array as long as the longest:
    :math:`\alpha_t` depends on the samples up to t only, so a shorter recording's result is
    read at its own last sample, whatever pads its row after it.

    Parameters
    ----------
    log_emissions : sequence of array, shape (n_samples_r, n_phases)
        log p(x_t | phase k) of each recording.
    chain : DwellChain

    Returns
    -------
    array, shape (n_recordings,)
        -inf where no path of the chain fits (fewer samples than stages).
    """
    phase = np.repeat(np.arange(len(chain.stages)), chain.stages)
    n = np.array([len(B) for B in log_emissions], dtype=int)
    out = np.full(len(n), -np.inf)
    top = [np.max(B, axis=1) if len(B) else np.empty(0) for B in log_emissions]
    ok = np.flatnonzero([len(B) >= len(phase) and bool(np.all(np.isfinite(t)))
                         for B, t in zip(log_emissions, top, strict=True)])
    if ok.size == 0:
        return out
    R, N = ok.size, int(n[ok].max())
    rel = np.zeros((R, N, len(chain.stages)))  # rows past a recording's end stay 0 (finite)
    for i, r in enumerate(ok.tolist()):
        rel[i, :n[r]] = np.asarray(log_emissions[r], dtype=np.float64) - top[r][:, None]
    stay = chain.stay[phase]
    with np.errstate(divide="ignore"):
        log_stay, log_next = np.log(stay), np.log(1.0 - stay)
    alpha = np.full((R, N), -np.inf)  # alpha_t of the stage before the first: nothing enters
    w = np.empty((R, N))
    for s, k in enumerate(phase):
        w[:, 0] = rel[:, 0, k] if s == 0 else -np.inf
        w[:, 1:] = alpha[:, :-1] + (log_next[s - 1] if s else -np.inf) + rel[:, 1:, k]
        if stay[s] == 0.0:  # a stage left at once: alpha_t(s) is what enters at t
            alpha = w.copy()
            continue
        G = np.cumsum(log_stay[s] + rel[:, :, k], axis=1)
        G -= G[:, :1]  # sums from t = 1: the first sample enters, it does not stay
        w[:, 1:] -= G[:, 1:]
        alpha = G + np.logaddexp.accumulate(w, axis=1)
    last = alpha[np.arange(R), n[ok] - 1]
    out[ok] = np.array([t.sum() for t in (top[r] for r in ok)]) + last + log_next[-1]
    return out
