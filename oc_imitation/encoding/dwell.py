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

:func:`forward_log_likelihood` is the forward algorithm of Sec. 2.2 (Rabiner's scaled
recursion) on the expanded chain: every path starts in the first stage of the first phase,
moves to the same or the next stage, and the recording ends when the last phase's last
stage is left (the exit probability is part of the likelihood), so the score is the
probability density of the whole recording as a complete gesture, lengths included.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: Most stages a phase's dwell chain has (the forward pass costs stages x phases a sample).
MAX_STAGES = 4
#: Samples the forward recursion multiplies through between two renormalisations; a block
#: with an emission below :data:`_FLOOR` of its sample's largest is done in logs instead, so
#: nothing underflows.
BLOCK = 8
_FLOOR = 1e-30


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
    """Forward algorithm: log p(x_1 .. x_N) of a recording under the dwell chain, nats.

    The scaled recursion: each sample's emissions are divided by their largest value and
    the forward variables renormalised every :data:`BLOCK` samples, the logs of both added
    back; a block that could underflow is done in logs.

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
    transmat, exit_p, phase = chain_transitions(chain)
    B = np.asarray(log_emission, dtype=float)
    N, S = B.shape[0], len(phase)
    top = B.max(axis=1)
    if N < S or not np.all(np.isfinite(top)):
        return -np.inf
    rel = (B - top[:, None])[:, phase]
    E = np.exp(rel)
    # A block is multiplied through in probabilities when no emission in it is below
    # _FLOOR of its sample's largest: nothing that matters can underflow in BLOCK samples.
    safe = rel.min(axis=1) >= np.log(_FLOOR)
    safe[-1] = False  # the last block in logs: its exit may be far below its largest stage
    with np.errstate(divide="ignore"):
        log_stay, log_next = np.log(chain.stay[phase]), np.log(1.0 - chain.stay[phase][:-1])
    log_norm = B[0, 0] - top[0]
    alpha = np.zeros(S)
    alpha[0] = 1.0
    log_alpha = None  # the forward variables in logs, while blocks are done in logs
    for t0 in range(1, N, BLOCK):
        t1 = min(t0 + BLOCK, N)
        if safe[t0:t1].all():
            if log_alpha is not None:
                top_t = log_alpha.max()
                alpha, log_norm, log_alpha = np.exp(log_alpha - top_t), log_norm + top_t, None
            for t in range(t0, t1):
                alpha = alpha @ transmat * E[t]
            c = alpha.sum()
            log_norm += np.log(c)
            alpha = alpha / c
            continue
        if log_alpha is None:
            with np.errstate(divide="ignore"):
                log_alpha = np.log(alpha)
        for t in range(t0, t1):  # in logs: the same recursion, stay or move on
            moved = np.r_[-np.inf, log_alpha[:-1] + log_next]
            log_alpha = np.logaddexp(log_alpha + log_stay, moved) + rel[t]
        if not np.isfinite(log_alpha.max()):  # no stage can emit these samples
            return -np.inf
    if log_alpha is None:  # one sample: nothing was multiplied through
        with np.errstate(divide="ignore"):
            log_alpha = np.log(alpha)
    with np.errstate(divide="ignore"):
        end = float(log_alpha[-1] + np.log(exit_p[-1]))
    return float(top.sum() + log_norm + end)
