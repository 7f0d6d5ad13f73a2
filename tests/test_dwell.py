"""Dwell laws and the forward recursion of the recognition HMM (oc_imitation.hmm.dwell).

The forward algorithm is checked against brute force over every path on tiny cases and
against hmmlearn's own forward recursion; the dwell law against the negative binomial it is
meant to be, and its moment matching against samples of known laws.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hmmlearn import _hmmc
from scipy.special import logsumexp
from scipy.stats import nbinom

from oc_imitation.hmm.dwell import (
    DwellChain,
    chain_transitions,
    fit_dwell,
    forward_log_likelihood,
    forward_log_likelihoods,
    viterbi_durations,
)


def _brute_force(B: np.ndarray, chain: DwellChain) -> float:
    """log sum over every stage path (start in stage 0, same or next stage, exit at the end)."""
    T, exit_p, phase = chain_transitions(chain)
    N, S = B.shape[0], len(phase)
    terms = []
    for steps in itertools.product((0, 1), repeat=N - 1):
        s = np.r_[0, np.cumsum(steps)]
        if s[-1] >= S:
            continue
        log_p = B[0, phase[0]] + np.log(exit_p[s[-1]]) if exit_p[s[-1]] > 0 else -np.inf
        with np.errstate(divide="ignore"):  # a forbidden move: log 0
            for t in range(1, N):
                log_p += np.log(T[s[t - 1], s[t]]) + B[t, phase[s[t]]]
        terms.append(log_p)
    return float(logsumexp(terms))


@pytest.mark.parametrize("seed", range(4))
def test_forward_equals_every_path_summed(seed):
    rng = np.random.default_rng(seed)
    chain = DwellChain(np.array([2, 1, 2]), np.r_[rng.uniform(0.1, 0.8, 2), 0.0 if seed % 2 else 0.5])
    B = rng.normal(0.0, 3.0, (9, 3))
    assert forward_log_likelihood(B, chain) == pytest.approx(_brute_force(B, chain), rel=1e-10)


@pytest.mark.parametrize("seed", range(4))
def test_forward_equals_hmmlearns_on_long_far_off_recordings(seed):
    """Emissions hundreds of nats apart (the renormalised blocks redo themselves) and
    recordings of 1000 samples: the same number as hmmlearn's log-space forward recursion."""
    rng = np.random.default_rng(seed)
    chain = DwellChain(rng.integers(1, 5, 6), rng.uniform(0.0, 0.95, 6))
    T, exit_p, phase = chain_transitions(chain)
    for N, spread in ((40, 1.0), (1000, 200.0)):
        B = rng.normal(0.0, spread, (N, 6))
        start = np.zeros(len(phase))
        start[0] = 1.0
        with np.errstate(divide="ignore"):
            _, fwd = _hmmc.forward_log(start, T, B[:, phase])
            ref = logsumexp(fwd[-1] + np.log(exit_p))
        assert forward_log_likelihood(B, chain) == pytest.approx(ref, rel=1e-9, abs=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_forward_of_many_recordings_is_each_ones_brute_force(seed):
    """Recordings of different lengths in one pass (the shorter rows padded): each one's
    number is the sum over its own paths; too short a recording, or one no phase can emit
    (-inf everywhere at a sample), is -inf."""
    rng = np.random.default_rng(seed)
    chain = DwellChain(np.array([2, 1, 2]), np.r_[rng.uniform(0.1, 0.8, 2), 0.5])
    impossible = rng.normal(0.0, 3.0, (7, 3))
    impossible[3] = -np.inf
    batch = [rng.normal(0.0, 3.0, (n, 3)) for n in (9, 6, 4)] + [impossible]
    got = forward_log_likelihoods(batch, chain)
    assert got[:2] == pytest.approx([_brute_force(B, chain) for B in batch[:2]], rel=1e-10)
    assert got[2] == -np.inf and got[3] == -np.inf  # 4 samples < 5 stages; no emission
    assert forward_log_likelihoods([], chain).shape == (0,)


def test_with_emissions_ignored_the_forward_gives_the_length_law():
    """log p(N) of the recording's length: the convolution of the phases' negative-binomial
    dwell laws (shifted to start at their stage count), and it sums to 1 over lengths."""
    chain = DwellChain(np.array([3, 1, 2]), np.array([0.6, 0.3, 0.8]))
    lengths = np.arange(1, 200)
    p = np.array([np.exp(forward_log_likelihood(np.zeros((n, 3)), chain)) for n in lengths])
    law = np.zeros(len(lengths) + 1)
    law[0] = 1.0
    for m, a in zip(chain.stages, chain.stay, strict=True):
        pmf = np.zeros_like(law)
        k = np.arange(len(law) - m)
        pmf[m:] = nbinom.pmf(k, m, 1.0 - a)  # failures before the m-th exit
        law = np.convolve(law, pmf)[:len(law)]
    np.testing.assert_allclose(p, law[lengths], atol=1e-12)
    assert p.sum() == pytest.approx(1.0, abs=1e-9)
    assert forward_log_likelihood(np.zeros((5, 3)), chain) == -np.inf  # fewer samples than stages


@pytest.mark.parametrize("stages, stay", [(3, 0.7), (2, 0.9), (4, 0.5), (1, 0.95)])
def test_fit_dwell_keeps_the_mean_and_never_narrows_the_spread(stages, stay):
    """Durations drawn from a known chain (m stages, each left with 1 - a): the fitted law's
    mean is the sample mean; its variance is at least the sample's (up to rounding the
    stage count), and a phase never lasts longer at least than half its shortest dwell."""
    rng = np.random.default_rng(0)
    d = stages + rng.negative_binomial(stages, 1.0 - stay, (400, 3))
    chain = fit_dwell(d, max_stages=64)
    np.testing.assert_allclose(chain.stages / (1.0 - chain.stay), d.mean(axis=0), rtol=1e-12)
    fitted_var = chain.stages * chain.stay / (1.0 - chain.stay) ** 2
    assert np.all(fitted_var >= 0.8 * d.var(axis=0, ddof=1))
    assert np.all(chain.stages <= np.maximum(1, d.min(axis=0) // 2))


def test_fit_dwell_exact_durations_still_leave_a_spread():
    chain = fit_dwell(np.array([[10, 4], [10, 4]]))
    var = chain.stages * chain.stay / (1.0 - chain.stay) ** 2
    assert np.all(var >= np.array([10, 4]) / 4 - 1e-9)
    assert np.all((chain.stages >= 1) & (chain.stay >= 0) & (chain.stay < 1))


def test_viterbi_durations_counts_each_phase():
    paths = [np.array([0, 0, 1, 2, 2, 2]), np.array([0, 1, 1, 1, 2])]
    np.testing.assert_array_equal(viterbi_durations(paths, 3), [[2, 1, 3], [1, 3, 1]])

