"""Preprocessing (Sec. 2.1): left-right HMM variability d_i (Eq. 2) and transfer f (Fig. 6)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oc_imitation.demonstrations import Demonstration, DemonstrationSet, Signal
from oc_imitation.metric.weights import signal_weights
from oc_imitation.preprocessing.transfer import DROP_THRESHOLD, transfer
from oc_imitation.preprocessing.variability import hmm_variability, naive_variability
from tests.support.synthetic_demos import NAMES, synthetic_set


def _weights(ds):
    return signal_weights(hmm_variability(ds).d, ds.signals)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_invariant_highest_random_dropped(seed):
    w = _weights(synthetic_set(seed=seed))
    idx = {n: i for i, n in enumerate(NAMES)}
    inv = w.weight[[idx["inv_a"], idx["inv_b"]]]
    obj = w.weight[[idx["obj_a"], idx["obj_b"]]]
    rnd = w.weight[[idx["rnd_a"], idx["rnd_b"]]]
    assert inv.min() > obj.max() and inv.min() > 0.8
    assert rnd.max() < DROP_THRESHOLD and not w.kept[[idx["rnd_a"], idx["rnd_b"]]].any()
    assert w.kept[[idx["inv_a"], idx["inv_b"]]].all()


def test_hmm_variability_less_sensitive_to_time_warping_than_naive():
    warped, straight = synthetic_set(seed=3), synthetic_set(seed=3, warp_amount=0.0)
    inv = [0, 1]
    hmm_ratio = hmm_variability(warped).d[inv] / hmm_variability(straight).d[inv]
    naive_ratio = naive_variability(warped)[inv] / naive_variability(straight)[inv]
    # Warping barely moves the HMM measure but inflates the naive one many times over.
    assert np.all(hmm_ratio < 2.0)
    assert np.all(naive_ratio > 5.0)
    assert np.all(naive_ratio > 3 * hmm_ratio)


def test_naive_variability_closed_form():
    base = np.column_stack([np.linspace(0, 1, 50), np.zeros(50)])
    demos = [Demonstration(np.arange(50.0), base + [a, 0]) for a in (-0.3, 0.3)]
    ds = DemonstrationSet((Signal("a"), Signal("b")), demos)
    np.testing.assert_allclose(naive_variability(ds), [0.3, 0.0], atol=1e-12)


def test_left_right_structure_and_monotone_paths():
    v = hmm_variability(synthetic_set(seed=4))
    A = v.hmm.transmat_
    assert np.all(np.triu(A, 2) == 0) and np.all(np.tril(A, -1) == 0)
    assert v.hmm.startprob_[0] == 1.0
    assert v.n_states == 20
    for p in v.paths:
        assert p[0] == 0 and np.all(np.diff(p) >= 0)


def test_end_state_constraint_holds_at_the_end_of_every_concatenated_demo():
    """EM and scoring compute the emissions of all demonstrations at once: the left-right
    HMM's end-of-sequence constraint must then sit at each demonstration's last sample, as
    when they are computed one demonstration at a time; and the last state emits every one."""
    v = hmm_variability(synthetic_set(seed=4))
    X = np.random.default_rng(0).normal(size=(90, v.hmm.n_features))
    lengths = [40, 1, 49]
    together = v.hmm.emission_log_likelihood(X, lengths)
    one_by_one = np.concatenate([v.hmm.emission_log_likelihood(P)
                                 for P in np.split(X, np.cumsum(lengths)[:-1])])
    np.testing.assert_array_equal(together, one_by_one)
    ends = np.cumsum(lengths) - 1
    assert np.all(together[ends, :-1] == -np.inf) and np.all(np.isfinite(together[ends, -1]))
    assert np.isfinite(np.delete(together, ends, axis=0)).all()


def test_constant_signal_weight_one_and_short_demos():
    rng = np.random.default_rng(0)
    demos = [Demonstration(np.arange(10) / 15, np.column_stack([np.full(10, 3.0),
             np.sin(np.linspace(0, 3, 10)) + rng.normal(0, 0.01, 10)])) for _ in range(4)]
    ds = DemonstrationSet((Signal("c", range=1.0, resolution=0.01),
                           Signal("s", range=2.0, resolution=0.01)), demos)
    v = hmm_variability(ds)
    assert v.n_states == 5  # 10 samples, 2 per state
    assert np.all(np.isfinite(v.d))
    assert v.d[0] == pytest.approx(0.01)  # floored at the resolution
    assert _weights(ds).weight[0] == 1.0


def test_scale_invariance_of_weights():
    ds = synthetic_set(seed=5)
    big = DemonstrationSet(tuple(Signal(s.name, s.group, s.range * 1000, s.resolution * 1000)
                                 for s in ds.signals),
                           [Demonstration(d.t, d.values * 1000) for d in ds.demos])
    np.testing.assert_allclose(hmm_variability(big).d, 1000 * hmm_variability(ds).d, rtol=1e-6)
    np.testing.assert_allclose(_weights(big).weight, _weights(ds).weight, atol=1e-6)


def test_transfer_closed_form_points():
    r, rng_, frac = 0.01, 1.0, 0.15
    u = frac * rng_
    f = transfer(np.array([0.0, r, (r + u) / 2, u, 2 * u]), np.full(5, r), np.full(5, rng_), frac)
    np.testing.assert_allclose(f, [1.0, 1.0, 0.5, 0.0, 0.0], atol=1e-12)
    # Coarse sensor (u <= r): a step at the resolution.
    np.testing.assert_array_equal(transfer(np.array([0.1, 0.3]), np.full(2, 0.2),
                                           np.full(2, 1.0), 0.1), [1.0, 0.0])


@settings(max_examples=200, deadline=None)
@given(st.floats(1e-6, 1.0), st.floats(1.0, 1e3), st.floats(0.01, 1.0),
       st.lists(st.floats(0.0, 1e3), min_size=2, max_size=20))
def test_transfer_in_unit_interval_and_non_increasing(res, rng_, frac, ds):
    d = np.sort(np.array(ds))
    f = transfer(d, np.full(d.size, res), np.full(d.size, rng_), frac)
    assert np.all((f >= 0) & (f <= 1))
    assert np.all(np.diff(f) <= 1e-12)
    assert np.all(f[d <= res] == 1.0) and np.all(f[(d >= frac * rng_) & (d > res)] == 0.0)
