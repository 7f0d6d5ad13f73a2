"""Recognition (Sec. 2.2): scores that compare across models, a held-out threshold, ``recognize``."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from scipy.stats import chi2, multivariate_normal, norm
from scipy.stats import t as student_t

from oc_imitation.cli import main
from oc_imitation.demonstrations import (
    Demonstration,
    DemonstrationSet,
    Signal,
    load_lasa,
)
from oc_imitation.encoding.belongs import (
    PREDICTION_LEVEL,
    belongs_among,
    belongs_threshold,
    offset_cdf,
    offset_distribution,
    offset_quantile,
    offset_spread_ratio,
    offset_threshold,
)
from oc_imitation.encoding.motion import (
    MOTION_BLOCKS,
    acceleration_window,
    motion_features,
    velocity_window,
)
from oc_imitation.encoding.offset import Complement, fit_complement, offset_log_density
from oc_imitation.encoding.recognition import (
    CONTAMINATION,
    OUTLIER_VARIANCE,
    RECOGNITION_PHASES,
    Recognizer,
    derivative_scales,
    fit_recognizer,
    log_likelihood,
    shrunk_covariances,
)
from oc_imitation.encoding.space import fit_gesture_space
from oc_imitation.hmm.dwell import DwellChain
from oc_imitation.hmm.full import as_gaussian_hmm
from oc_imitation.model import TaskModel


def _gesture(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """One noisy, time-warped, rescaled demonstration of a 2-D gesture ``kind``, shape (n, 2)."""
    u = np.linspace(0, 1, n)
    s = np.clip(u + rng.uniform(-0.15, 0.15) * np.sin(np.pi * u), 0, 1)
    a = 2 * np.pi * s
    curve = {"circle": np.column_stack([np.cos(a), np.sin(a)]),
             "eight": np.column_stack([np.sin(a), np.sin(2 * a) / 2]),
             "line": np.column_stack([2 * s - 1, 0.5 * (2 * s - 1)]),
             "zigzag": np.column_stack([2 * s - 1, 0.6 * np.abs(((4 * s) % 2) - 1)]),
             "back": np.column_stack([1 - 2 * s, 0.5 * (1 - 2 * s)])}[kind]
    return curve * rng.uniform(0.9, 1.1) * 10.0 + rng.normal(0, 0.05, (n, 2))


KINDS = ("circle", "eight", "line", "zigzag")
SIGNALS = (Signal("x", "hand", 40.0, 0.05), Signal("y", "hand", 40.0, 0.05))


def _set(kind: str, n_demos: int, seed: int) -> DemonstrationSet:
    rng = np.random.default_rng(seed)
    demos = []
    for _ in range(n_demos):
        n = int(rng.integers(70, 90))
        demos.append(Demonstration(np.arange(n) / 15.0, _gesture(kind, n, rng)))
    return DemonstrationSet(SIGNALS, demos, 15.0)


@pytest.fixture(scope="module")
def synthetic_models():
    """One model per gesture (6 demos each) and 3 held-out demos per gesture."""
    models, held = {}, {}
    for i, kind in enumerate(KINDS):
        ds = _set(kind, 9, seed=10 + i)
        models[kind] = TaskModel(random_state=0).fit(DemonstrationSet(SIGNALS, ds.demos[:6], 15.0))
        held[kind] = ds.demos[6:]
    return models, held


def test_models_differ_in_components(synthetic_models):
    """Models differ in components."""
    models, _ = synthetic_models
    # The line keeps one principal component, the others two: the case where densities in
    # each model's own latent space made the line win every comparison.
    assert models["line"].space_.projection.shape[1] == 1
    assert all(models[k].space_.projection.shape[1] == 2 for k in ("circle", "eight"))


def test_argmax_of_scores_is_the_true_gesture(synthetic_models):
    """Argmax of scores is the true gesture."""
    models, held = synthetic_models
    for kind, demos in held.items():
        for d in demos:
            scores = {k: m.score(d) for k, m in models.items()}
            assert max(scores, key=scores.get) == kind, (kind, scores)


def test_threshold_accepts_held_out_and_rejects_other_gestures(synthetic_models):
    """Threshold accepts held out and rejects other gestures.

    Own held-out demonstrations accepted, alone and among the four models, but for at most
    one of 12 (a 0.5 % nominal rejection rate does not promise every one); every other
    gesture's rejected, alone and among the four. A gesture no model was learnt for, the
    line drawn backwards, is rejected by the line's own tests alone: it shares every column
    and every position, and only the order of the states tells it apart.
    """
    models, held = synthetic_models
    rivals = list(models.values())
    for among in ((), rivals):
        own = [m.belongs(d, among) for kind, m in models.items() for d in held[kind]]
        assert sum(own) >= len(own) - 1, own
        for kind, m in models.items():
            for other, demos in held.items():
                if other != kind:
                    assert not any(m.belongs(d, among) for d in demos), (kind, other)
    back = _set("back", 3, seed=99)
    assert not any(models["line"].belongs(d) for d in back.demos)


def test_belongs_among_rivals_is_own_test_and_argmax(synthetic_models):
    """Belongs among rivals is own test and argmax.

    With the other models, a demonstration belongs to its own model when that model
    accepts it and scores it highest, and to no other model, even one whose own tests
    accept it.
    """
    models, held = synthetic_models
    rivals = list(models.values())
    for kind, demos in held.items():
        for d in demos:
            scores = {k: m.score(d) for k, m in models.items()}
            best = max(scores, key=scores.get)
            for k, m in models.items():
                assert m.belongs(d, rivals) == (k == best and m.belongs(d)), (kind, k)
    # A model that accepts another gesture alone does not once that gesture's model is there.
    wide = copy.deepcopy(models["circle"])
    wide.threshold_, wide.offset_threshold_ = -np.inf, -np.inf  # accepts anything alone
    d = held["line"][0]
    assert wide.belongs(d) and not wide.belongs(d, [models["line"]])
    swapped = copy.deepcopy(models["line"])
    swapped.signals_ = swapped.signals_[::-1]
    with pytest.raises(ValueError, match="same signals"):
        wide.belongs(d, [swapped])


def test_belongs_among_false_accepts_at_the_bayes_error():
    """Belongs among false accepts at the bayes error.

    Recordings drawn from two known models: N i.i.d. samples of N(0, 1) or N(delta, 1).
    With the exact log-likelihoods, a recording of one model belongs to the other at the
    Bayes error of the likelihood-ratio test, Phi(-delta sqrt(N) / 2), and to its own at
    1 minus that; with every own test rejecting, to none.
    """
    rng = np.random.default_rng(7)
    N, delta, n = 9, 0.5, 20000
    means = np.array([0.0, delta])
    truth = rng.integers(0, 2, n)
    X = rng.normal(size=(n, N)) + means[truth][:, None]
    ll = np.stack([-0.5 * ((X - mu) ** 2).sum(axis=1) for mu in means], axis=1)
    accept = np.stack([belongs_among(s, [True, True]) for s in ll])
    false = accept[np.arange(n), 1 - truth].mean()
    bayes = norm.cdf(-delta * np.sqrt(N) / 2)
    assert abs(false - bayes) < 4 * np.sqrt(bayes * (1 - bayes) / n)
    assert accept[np.arange(n), truth].mean() == pytest.approx(1 - false)
    assert np.all(accept.sum(axis=1) == 1)
    assert not np.any([belongs_among(s, [False, False]).any() for s in ll[:100]])
    # Degenerate: nothing finite, nothing belongs; -inf never wins.
    assert not belongs_among([-np.inf, -np.inf], [True, True]).any()
    np.testing.assert_array_equal(belongs_among([-np.inf, -3.0], [True, True]), [False, True])


def test_log_likelihood_is_the_gaussian_density_in_signal_units():
    """Log likelihood is the gaussian density in signal units.

    One phase of one stage, components left out: the score must be the explicit
    contaminated Gaussian of every signal, its velocity and acceleration (PCA back-projected, the left-out directions at their
    residual variance), the dwell law's probability of N samples, and the Student-t of the
    demonstration's mean: an independent reference for the change of variables, the
    residual term, the dwell term and the offset term. The signal the weights dropped is
    read like the others.
    """
    rng = np.random.default_rng(3)
    res = np.array([0.01, 0.02, 0.05])
    ranges = np.array([2.0, 5.0, 1.0])
    demos = []
    for _ in range(4):
        z = rng.normal(size=(60, 1))
        demos.append(np.column_stack([z[:, 0] * 0.5, 1.2 * z[:, 0] + rng.normal(0, 0.05, 60),
                                      rng.normal(0, 0.3, 60)]) + rng.normal(0, 1, 3))
    kept = np.array([True, True, False])
    M = [motion_features(d) for d in demos]
    space = fit_gesture_space(M, np.tile(ranges, 3), np.tile(res, 3))
    L = space.projection.shape[1]
    assert 1 <= L < 9
    mu, var = np.full((1, L), 0.3), np.eye(L)[None] * 1.7
    hmm = as_gaussian_hmm(np.ones(1), np.ones((1, 1)), mu, var)
    stay = 0.97
    comp = fit_complement(demos, kept, res)
    X = demos[0] + rng.normal(0, 0.1, demos[0].shape)
    # Reference: covariance of the centred motion features in signal units.
    P = space.projection
    V = P / np.linalg.norm(P, axis=0)
    sigma = 1 / np.linalg.norm(P, axis=0)
    R = np.diag(np.tile(ranges, 3))
    mean_u = (V * sigma) @ mu[0]
    F = motion_features(X)  # its derivatives: test_motion_features_*
    N = len(X)
    # Each sample: the contaminated Gaussian's two components (phase_log_density), the
    # left-out directions at their residual variance in both.
    parts = []
    for weight, k in ((1 - CONTAMINATION, 1.0), (CONTAMINATION, OUTLIER_VARIANCE)):
        cov_u = (V @ np.diag(sigma) @ (k * var[0]) @ np.diag(sigma) @ V.T
                 + space.residual_var * (np.eye(9) - V @ V.T))
        parts.append(np.log(weight) + multivariate_normal(R @ mean_u, R @ cov_u @ R).logpdf(
            F - F.mean(axis=0)))
    ref = np.logaddexp(*parts).sum()
    ref += (N - 1) * np.log(stay) + np.log(1 - stay)  # one phase lasting N samples
    ref += student_t(comp.offset_dof, comp.offset_loc, comp.offset_scale).logpdf(X.mean(axis=0)).sum()
    # The centred samples' N - 1 degrees of freedom: the change of variables counted once less.
    ref += np.sum(np.log(sigma)) + 3 * np.sum(np.log(ranges))
    rec = Recognizer(hmm, space, DwellChain(np.array([1]), np.array([stay])))
    assert log_likelihood(rec, comp, X).total == pytest.approx(ref, rel=1e-9, abs=1e-7)


def test_scores_change_with_the_unit_by_the_jacobian_alone():
    """Scores change with the unit by the jacobian alone.

    Recording in other units (x 1000, ranges and resolutions too) must shift every score by
    the same amount for every model, so the argmax cannot change: -log(1000) per sample and
    signal for the 2 signals, and for their velocities and accelerations on the N - 1 free
    samples.
    """
    ds = _set("eight", 6, seed=5)
    m = TaskModel(random_state=0).fit(ds)
    big = DemonstrationSet(tuple(Signal(s.name, s.group, s.range * 1e3, s.resolution * 1e3)
                                 for s in SIGNALS),
                           [Demonstration(d.t, d.values * 1e3) for d in ds.demos], 15.0)
    mb = TaskModel(random_state=0).fit(big)
    X = _set("eight", 1, seed=6).demos[0].values
    shift = -2 * np.log(1e3) * (1 + (MOTION_BLOCKS - 1) * (len(X) - 1) / len(X))
    assert mb.score(X * 1e3) == pytest.approx(m.score(X) + shift, abs=1e-6)
    N = np.array([len(d.values) for d in ds.demos])
    held_out_shift = -2 * np.log(1e3) * (1 + (MOTION_BLOCKS - 1) * (N - 1) / N)
    np.testing.assert_allclose(mb.loo_scores_, m.loo_scores_ + held_out_shift, atol=1e-6)


def test_threshold_is_a_prediction_bound_robust_to_one_outlying_demonstration():
    """Threshold is a prediction bound robust to one outlying demonstration."""
    loo = np.array([-4.0, -6.2, -3.9, -5.1, -4.3, -7.05])
    K = len(loo)
    base = belongs_threshold(loo, 4, 100)
    # No outlier here: the Student-t prediction bound of a new score (scipy's quantile).
    q = student_t.ppf(PREDICTION_LEVEL, K - 1) * np.sqrt(1 + 1 / K)
    assert base == pytest.approx(loo.mean() - q * loo.std(ddof=1))
    outlier = loo.copy()
    outlier[0] = -40.0
    # Unclipped, the outlier would drag the bound down by 55 nats; clipped at 3.5 robust
    # standard deviations it moves by less than a fifth of that ...
    raw = outlier.mean() - q * outlier.std(ddof=1)
    assert abs(belongs_threshold(outlier, 4, 100) - base) < 0.2 * abs(raw - base)
    # ... and the outlying demonstration itself does not belong to the model it was part of.
    assert belongs_threshold(outlier, 4, 100) > -40.0 > raw
    # Identical held-out scores: the floor, the spread of a mean over N independent samples
    # of a 4-D Gaussian log-density, sqrt(4 / 2 / 100).
    assert belongs_threshold(np.full(5, -3.0), 4, 100) == pytest.approx(
        -3.0 - student_t.ppf(PREDICTION_LEVEL, 4) * np.sqrt(1.2) * np.sqrt(0.02))
    assert belongs_threshold(np.array([np.nan, -np.inf]), 4, 100) == -np.inf


def test_threshold_rejects_new_gaussian_scores_at_its_nominal_rate():
    """Threshold rejects new gaussian scores at its nominal rate.

    Held-out scores and a new one drawn from one Gaussian: the bound must reject the new
    score in about 1 - PREDICTION_LEVEL of the cases (0.5 %), whatever mean and spread.
    """
    rng = np.random.default_rng(0)
    n, K = 8000, 6
    draws = rng.normal(-20.0, 3.0, size=(n, K + 1))
    rejected = np.mean([draws[i, K] < belongs_threshold(draws[i, :K], 4, 100) for i in range(n)])
    assert 0.002 < rejected < 0.011, rejected


def test_offset_law_matches_an_independent_monte_carlo_of_the_predictive():
    """Offset law matches an independent monte carlo of the predictive.

    offset_distribution (binned exact CDFs, convolved) against Monte Carlo: demonstrations
    drawn from the posterior predictive of their means (Student-t about the training mean,
    at the unfloored spread), scored by offset_log_density itself.
    """
    rng = np.random.default_rng(7)
    res = np.array([0.01, 0.5, 0.02, 0.05])  # the second signal's spread is below its floor
    train = [np.tile(rng.normal([0.0, 0.0, 3.0, -1.0], [0.2, 0.1, 0.3, 0.4]), (5, 1))
             for _ in range(6)]
    comp = fit_complement(train, np.ones(4, dtype=bool), res)
    rho = offset_spread_ratio(train, res)
    assert rho[1] < 0.5 and np.all(rho[[0, 2, 3]] == 1.0)
    law = offset_distribution(comp, rho)
    means = np.stack([d.mean(axis=0) for d in train])
    t = rng.standard_t(comp.offset_dof, size=(20000, 4))
    new = means.mean(axis=0) + t * means.std(axis=0, ddof=1) * np.sqrt(1 + 1 / 6)
    mc = np.array([offset_log_density(comp, x[None]) for x in new])
    for a in (0.01, 0.1, 0.5, 0.9):
        assert offset_cdf(law, float(np.quantile(mc, a))) == pytest.approx(a, abs=0.01)
        assert np.mean(mc < offset_quantile(law, a)) == pytest.approx(a, abs=0.01)


def test_offset_law_of_one_signal_is_the_closed_form_deep_in_its_tail():
    """Offset law of one signal is the closed form deep in its tail.

    One signal: log p(offset) <= c exactly when |r| >= the Student-t quantile, so the
    law's quantile at a is the density at t_nu's a / 2 upper quantile, down to 1e-12.
    """
    comp = Complement(np.ones(1, bool), np.zeros(0), np.array([2.0]), np.array([0.3]), 3.0)
    law = offset_distribution(comp, np.ones(1), tail=1e-15)
    for a in (0.2, 1e-3, 1e-8, 1e-12):
        r = student_t.isf(a / 2, 3)
        exact = student_t(3, 2.0, 0.3).logpdf(2.0 + 0.3 * r)
        assert offset_quantile(law, a) == pytest.approx(exact, abs=1e-3)


def test_offset_threshold_rejects_new_demonstrations_at_its_nominal_rate():
    """Offset threshold rejects new demonstrations at its nominal rate.

    Gaussian offsets of 3 signals, 6 demonstrations: a new demonstration of the task falls
    below the offset threshold (the held-out PITs of models of 5, the law of the model of 6)
    in about 1 - level of the trials, never much more (the held-out spread only widens it).
    """
    rng = np.random.default_rng(11)
    res, level, K = np.full(3, 1e-3), 0.8, 6
    rejected = []
    for _ in range(150):
        mu, sd = rng.normal(0, 1, 3), rng.uniform(0.1, 1.0, 3)
        train = [np.tile(rng.normal(mu, sd), (4, 1)) for _ in range(K)]
        p = []
        for k in range(K):
            rest = train[:k] + train[k + 1:]
            held = fit_complement(rest, np.ones(3, bool), res)
            law = offset_distribution(held, offset_spread_ratio(rest, res))
            p.append(offset_cdf(law, offset_log_density(held, train[k])))
        comp = fit_complement(train, np.ones(3, bool), res)
        thr = offset_threshold(comp, offset_spread_ratio(train, res), np.array(p), level)
        rejected.append(offset_log_density(comp, rng.normal(mu, sd)[None]) < thr)
    assert 0.1 <= np.mean(rejected) <= 0.27, np.mean(rejected)


def test_offset_threshold_widens_by_the_spread_the_held_out_values_prove():
    """Offset threshold widens by the spread the held out values prove.

    Held-out probabilities spread as the law says leave the law's quantile, and so do ones
    above its median; ones far below it (correlated signals) move the threshold into the
    tail, by the chi-square lower bound of their spread, less than their own spread.
    """
    res = np.full(4, 1e-3)
    rng = np.random.default_rng(2)
    train = [np.tile(rng.normal(0, 1, 4), (3, 1)) for _ in range(30)]
    comp, rho = fit_complement(train, np.ones(4, bool), res), offset_spread_ratio(train, res)
    law = offset_distribution(comp, rho)
    level = PREDICTION_LEVEL
    calm = norm.cdf(np.linspace(-1.5, 1.5, 30))  # z variance 0.8
    assert offset_threshold(comp, rho, calm, level) == pytest.approx(
        offset_quantile(law, 1 - level), abs=1e-6)
    # Far above the law's median says nothing of its lower tail.
    assert offset_threshold(comp, rho, norm.cdf(np.linspace(0.0, 6.0, 30)), level) == (
        pytest.approx(offset_quantile(law, 1 - level), abs=1e-6))
    z = np.linspace(-4.5, 4.5, 30)  # z variance 7.2
    low = z[z < 0]
    phi = np.sum(low ** 2) / chi2.ppf(level, low.size)
    assert 3 < phi < np.mean(low ** 2)
    wide = offset_threshold(comp, rho, norm.cdf(z), level)
    alpha = norm.cdf(np.sqrt(phi) * norm.ppf(1 - level))
    assert wide == pytest.approx(offset_quantile(
        offset_distribution(comp, rho, tail=1e-3 * alpha), alpha), abs=1e-4)
    assert wide < offset_quantile(law, 1 - level) - 1.0
    assert np.isfinite(offset_threshold(comp, rho, np.array([0.0, 1.0, np.nan]), level))


def test_motion_features_derivatives_per_phase():
    """Motion features derivatives per phase.

    Velocity and acceleration are d x / d(t / T) and d^2 x / d(t / T)^2: the same for a
    gesture sampled 60 or 240 times, and the analytic derivatives on a smooth signal.
    """
    for n in (60, 240):
        s = np.linspace(0, 1, n)
        X = np.column_stack([np.sin(2 * np.pi * s), s ** 2])
        F = motion_features(X)
        np.testing.assert_array_equal(F[:, :2], X)
        vel = np.column_stack([2 * np.pi * np.cos(2 * np.pi * s), 2 * s])
        acc = np.column_stack([-(2 * np.pi) ** 2 * np.sin(2 * np.pi * s), np.full(n, 2.0)])
        assert np.max(np.abs(F[:, 2:4] - vel)) < 0.02 * 2 * np.pi
        # The edges' quadratic has one curvature over its window: the interior is compared.
        h = acceleration_window(n) // 2
        assert np.max(np.abs(F[h:n - h, 4:] - acc[h:n - h])) < 0.05 * (2 * np.pi) ** 2
    # The cached weights are SciPy's Savitzky-Golay filter, edges included.
    from scipy.signal import savgol_filter

    X = np.random.default_rng(0).normal(size=(200, 3))
    F = motion_features(X)
    np.testing.assert_allclose(F[:, 3:6] / 199, savgol_filter(
        X, velocity_window(200), 2, deriv=1, axis=0, mode="interp"), atol=1e-12)
    np.testing.assert_allclose(F[:, 6:] / 199 ** 2, savgol_filter(
        X, acceleration_window(200), 2, deriv=2, axis=0, mode="interp"), atol=1e-12)
    # Degenerate: a constant signal has zero derivatives, 1 to 4 samples give zeros, no NaN.
    assert np.all(np.abs(motion_features(np.ones((30, 2)))[:, 2:]) < 1e-9)
    for n in (2, 4):
        assert motion_features(np.ones((n, 3))).shape == (n, 9)
        assert np.all(np.isfinite(motion_features(np.ones((n, 3)))))


def test_derivative_blocks_get_the_positions_total_variance():
    """Derivative blocks get the positions total variance."""
    rng = np.random.default_rng(1)
    s = np.linspace(0, 1, 100)
    demos = [np.column_stack([np.sin(2 * np.pi * s), np.cos(6 * np.pi * s)]) * 3
             + rng.normal(0, 0.01, (100, 2)) for _ in range(3)]
    M = [motion_features(d) for d in demos]
    ranges = np.array([10.0, 10.0])
    c = derivative_scales(M, ranges)
    assert c.shape == (2,)
    C = np.concatenate([m - m.mean(axis=0) for m in M])
    for b in (1, 2):
        assert np.sum((C[:, :2] / ranges) ** 2) == pytest.approx(
            np.sum((C[:, 2 * b:2 * b + 2] / (c[b - 1] * ranges)) ** 2))
    np.testing.assert_array_equal(derivative_scales([np.ones((10, 6))], ranges), [1.0, 1.0])


def test_one_dimensional_signals():
    """1-D recordings (one signal, one component): a bump, a double bump and a dip."""
    sig = (Signal("a", "other", 4.0, 0.01),)
    shape = {"bump": lambda s: np.sin(np.pi * s), "double": lambda s: np.sin(2 * np.pi * s) ** 2,
             "dip": lambda s: -np.sin(np.pi * s)}

    def demos(kind, seed):
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(8):
            n = int(rng.integers(60, 80))
            s = np.linspace(0, 1, n) ** rng.uniform(0.8, 1.25)
            v = shape[kind](s) * rng.uniform(0.9, 1.1) + rng.normal(0, 0.02, n)
            out.append(Demonstration(np.arange(n) / 15.0, v[:, None]))
        return out

    sets = {k: demos(k, i) for i, k in enumerate(shape)}
    models = {k: TaskModel(random_state=0).fit(DemonstrationSet(sig, d[:6], 15.0))
              for k, d in sets.items()}
    for k, d in sets.items():
        for demo in d[6:]:
            scores = {j: m.score(demo) for j, m in models.items()}
            assert np.all(np.isfinite(list(scores.values())))
            assert max(scores, key=scores.get) == k
            assert models[k].belongs(demo)
            assert not any(m.belongs(demo) for j, m in models.items() if j != k), (k, scores)


def _sensor_classes(seed: int) -> dict[str, list[np.ndarray]]:
    """Sensor classes.

    4 gestures over the same 6 signals, 8 demonstrations each (length 60-150, time
    warping, amplitude and offset jitter, noise at 3 resolutions); b and d are a and c
    with every Fourier coefficient moved by 35 % of its mean size.
    """
    rng = np.random.default_rng(seed)
    base = {k: rng.normal(size=(6, 3, 2)) * 1.25 for k in ("a", "c")}
    coef = {"a": base["a"], "b": base["a"] + 0.35 * rng.normal(size=(6, 3, 2)) * np.abs(base["a"]).mean(),
            "c": base["c"], "d": base["c"] + 0.35 * rng.normal(size=(6, 3, 2)) * np.abs(base["c"]).mean()}
    h = np.arange(1, 4)
    out = {}
    for k, cf in coef.items():
        out[k] = []
        for _ in range(8):
            n = int(rng.integers(60, 150))
            u = np.linspace(0, 1, n)
            s = np.maximum.accumulate(np.clip(u + rng.uniform(-0.25, 0.25) * np.sin(np.pi * u) * 0.64, 0, 1))
            X = (np.sin(np.pi * s[:, None] * h) @ cf[:, :, 0].T + np.cos(np.pi * s[:, None] * h) @ cf[:, :, 1].T)
            out[k].append(X * rng.uniform(0.9, 1.1) + rng.normal(0, 0.3, 6) + rng.normal(0, 0.03, X.shape))
    return out


def test_six_signals_similar_gestures_argmax_and_threshold():
    """Six signals similar gestures argmax and threshold.

    Gestures sharing all 6 columns, a and b look-alikes: the argmax must name the right
    one and no other model may say it belongs among the three; d (c's look-alike) has no
    model: none accepts it, even alone.
    """
    classes = _sensor_classes(3)
    sig = tuple(Signal(f"s{i}", "other", 10.0, 0.01) for i in range(6))
    models = {k: TaskModel(random_state=0).fit(DemonstrationSet(
        sig, [Demonstration(np.arange(len(X)) / 15.0, X) for X in classes[k][:6]], 15.0))
        for k in ("a", "b", "c")}
    own = 0
    for k, v in classes.items():
        for X in v[6:]:
            scores = {j: m.score(X) for j, m in models.items()}
            if k in models:
                assert max(scores, key=scores.get) == k, (k, scores)
                own += models[k].belongs(X, list(models.values()))
                assert not any(m.belongs(X, list(models.values()))
                               for j, m in models.items() if j != k), (k, scores)
            else:
                assert not any(m.belongs(X) for m in models.values()), (k, scores)
    assert own >= 5, own  # of 6


def test_two_demonstrations_and_a_constant_signal_give_finite_scores():
    """Two demonstrations and a constant signal give finite scores."""
    rng = np.random.default_rng(4)
    s = np.linspace(0, 1, 40)
    demos = [Demonstration(s, np.column_stack([np.sin(2 * np.pi * s) + rng.normal(0, 0.01, 40),
                                               np.full(40, 3.0)])) for _ in range(2)]
    m = TaskModel(random_state=0).fit(DemonstrationSet(
        (Signal("a", "other", 4.0, 0.01), Signal("b", "other", 4.0, 0.01)), demos, 15.0))
    assert np.all(np.isfinite(m.loo_scores_)) and np.isfinite(m.threshold_)
    assert np.isfinite(m.score(demos[0])) and m.belongs(demos[0])
    # (Two held-out scores bound a third only loosely, a Student-t with 1 degree of freedom:
    # with two demonstrations belongs accepts widely; the argmax still ranks.)


LASA_SHAPES = ("Line", "heee", "Sshape", "GShape", "Angle")


def test_lasa_fold_argmax_and_belongs(lasa_dir):
    """Lasa fold argmax and belongs.

    One fold of LASA leave-one-out (the last demonstration held out) on five shapes; the
    full 30 x 7 is the benchmark's. Line keeps one component, heee was the old false-acceptor.
    """
    sets = {n: load_lasa(n, n_samples=120) for n in LASA_SHAPES}
    models = {n: TaskModel().fit(DemonstrationSet(s.signals, s.demos[:-1], s.rate_hz))
              for n, s in sets.items()}
    accepted, false = [], []
    for n, s in sets.items():
        scores = {k: m.score(s.demos[-1]) for k, m in models.items()}
        assert max(scores, key=scores.get) == n, (n, scores)
        accepted.append(models[n].belongs(s.demos[-1]))
        false += [f"{k} accepts {n}" for k, m in models.items() if k != n and m.belongs(s.demos[-1])]
    # Over all of LASA true acceptance is about 98 % and false acceptance below 1 % (the
    # benchmark's figures): here every held-out demonstration is accepted by its own model only.
    assert all(accepted), accepted
    assert not false, false


def _csv(path, values):
    path.write_text("x,y\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in values) + "\n")


def test_recognize_json(synthetic_models, tmp_path, capsys):
    """Recognize json."""
    models, held = synthetic_models
    paths = []
    for kind in ("circle", "line"):
        models[kind].save(tmp_path / f"{kind}.model")
        paths.append(str(tmp_path / f"{kind}.model"))
    demos = []
    for kind in ("circle", "line", "eight"):
        _csv(tmp_path / f"{kind}.csv", held[kind][0].values)
        demos.append(str(tmp_path / f"{kind}.csv"))
    assert main(["recognize", *demos, "--models", *paths, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["models"] == paths and [d["demo"] for d in out["demos"]] == demos
    for d in out["demos"]:
        assert set(d) == {"demo", "log_likelihood", "belongs", "best", "recognized"}
        assert set(d["log_likelihood"]) == set(d["belongs"]) == set(paths)
        assert d["best"] == max(paths, key=lambda p: d["log_likelihood"][p])
        # Among the models given, a recording belongs to the most likely one or to none.
        assert all(d["best"] == m for m, b in d["belongs"].items() if b)
        assert d["recognized"] == (d["best"] if d["belongs"][d["best"]] else None)
    circle, line, eight = out["demos"]
    assert circle["recognized"] == paths[0] and line["recognized"] == paths[1]
    # Same numbers as the model's own score.
    assert circle["log_likelihood"][paths[0]] == pytest.approx(models["circle"].score(held["circle"][0]))
    # A gesture no model knows: the best model does not accept it.
    assert eight["recognized"] is None and not any(eight["belongs"].values())
    assert main(["recognize", *demos, "--models", *paths]) == 0
    table = capsys.readouterr().out
    assert "circle" in table and "none (best" in table


@pytest.mark.parametrize("D", [1, 2, 5])
def test_batched_emission_density_matches_hmmlearn(D):
    """Batched emission density matches hmmlearn."""
    from hmmlearn.stats import log_multivariate_normal_density

    from oc_imitation.hmm.floor import gaussian_factors, log_gaussian_full

    rng = np.random.default_rng(D)
    X, means = rng.normal(size=(40, D)), rng.normal(size=(4, D))
    A = rng.normal(size=(4, D, D))
    covars = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(D)
    np.testing.assert_allclose(log_gaussian_full(X, means, *gaussian_factors(covars)),
                               log_multivariate_normal_density(X, means, covars, "full"),
                               rtol=1e-12, atol=1e-10)


def _posture_set(random_posture: bool, n_demos: int, seed: int) -> DemonstrationSet:
    """Posture set.

    Circles drawn by one hand while a second signal (the other arm's posture) holds still
    within each demonstration: at 0 in every demonstration, or at a new place in each.
    """
    rng = np.random.default_rng(seed)
    demos = []
    for _ in range(n_demos):
        n = int(rng.integers(70, 90))
        posture = rng.uniform(-10.0, 10.0) if random_posture else 0.0
        hold = posture + rng.normal(0, 0.05, (n, 1))
        demos.append(Demonstration(np.arange(n) / 15.0, np.hstack([_gesture("circle", n, rng), hold])))
    return DemonstrationSet((*SIGNALS, Signal("posture", "hand", 40.0, 0.05)), demos, 15.0)


def test_offset_is_its_own_test_a_fixed_posture_rejects_random_ones():
    """Offset is its own test a fixed posture rejects random ones.

    The hammer-static / hammer-random case: same shape, the posture fixed in one set and
    random between the other's demonstrations. Per sample, the posture's one draw weighs
    1/N; its own held-out test rejects a posture the task never takes.
    """
    fixed, rand = _posture_set(False, 9, seed=5), _posture_set(True, 9, seed=6)
    m = TaskModel(random_state=0).fit(DemonstrationSet(fixed.signals, fixed.demos[:6], 15.0))
    assert all(m.belongs(d) for d in fixed.demos[6:])
    far = [d for d in rand.demos if abs(d.values[:, 2].mean()) > 1.0]  # 20 resolutions off
    assert len(far) >= 6
    assert not any(m.belongs(d) for d in far)
    # ... which the per-sample score alone, against the bound of the held-out per-sample
    # scores, lets in: the offset's own test is what rejects them.
    one_test = belongs_threshold(m.loo_scores_, 3 + int(m.kept_.sum()),
                                 float(np.mean([len(d.values) for d in fixed.demos[:6]])))
    assert any(m.score(d) >= one_test for d in far)


def test_a_gesture_started_half_way_round_does_not_belong(synthetic_models):
    """A gesture started half way round does not belong.

    The left-right recognition HMM: the same circle, the same positions and velocities,
    but started half way round (its parts in another order) is not a demonstration of the
    circle; a fully-connected HMM only pays for it at its first sample and one jump.
    """
    models, held = synthetic_models
    m = models["circle"]
    hmm = m.recognizer_.hmm
    K = hmm.n_components
    assert hmm.startprob_[0] == 1.0 and np.all(np.triu(hmm.transmat_, 2) == 0)
    assert np.all(np.tril(hmm.transmat_, -1) == 0) and K > 1
    rng = np.random.default_rng(21)
    shifted = []
    for _ in range(5):
        n = int(rng.integers(70, 90))
        X = _gesture("circle", n, rng)
        shifted.append(np.roll(X, n // 2, axis=0))  # same samples, from the opposite side
    assert all(m.belongs(X) for X in held["circle"])
    assert not any(m.belongs(X) for X in shifted)
    assert max(m.score(X) for X in shifted) < min(m.score(X) for X in held["circle"])


def test_every_direction_and_every_phase_however_few_the_samples():
    """Every direction and every phase however few the samples.

    Short demonstrations of many signals keep the recognition HMM's phases
    (:data:`RECOGNITION_PHASES`, whatever more Sec. 2.1 would allow) and every resolved
    direction: each phase's covariance is the posterior mean towards the pooled one, which
    stays positive definite where the phase alone could not estimate it.
    """
    rng = np.random.default_rng(4)
    for n_signals, n in ((6, 60), (1, 200)):
        demos = [np.cumsum(rng.normal(size=(n, n_signals)), axis=0) for _ in range(6)]
        ranges, res = np.full(n_signals, 50.0), np.full(n_signals, 0.01)
        rec = fit_recognizer(demos, ranges, res, 20)
        K, L = rec.hmm.n_components, rec.space.projection.shape[1]
        M = [motion_features(D) for D in demos]
        c = np.r_[1.0, derivative_scales(M, ranges)]
        full = fit_gesture_space(M, np.outer(c, ranges).ravel(), np.outer(c, res).ravel(), None)
        assert L == full.projection.shape[1] == MOTION_BLOCKS * n_signals
        assert K == RECOGNITION_PHASES < 20
        assert np.all(np.linalg.eigvalsh(rec.hmm.covars_) > 0)


def test_shrunk_covariances_is_the_inverse_wishart_posterior_mean():
    """Shrunk covariances is the inverse wishart posterior mean.

    Closed forms: a phase seen in no sample gets the pooled covariance; many samples keep
    their own; in between, the weighted mean with the prior's L + 2 pseudo-samples.
    """
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 4, 4))
    covars = A @ np.swapaxes(A, 1, 2) + np.eye(4)
    n = np.array([0.0, 1e12, 10.0])
    out = shrunk_covariances(covars, n, 4)
    pooled = (n[:, None, None] * covars).sum(axis=0) / n.sum()
    np.testing.assert_allclose(out[0], pooled)
    np.testing.assert_allclose(out[1], covars[1], rtol=1e-9)
    np.testing.assert_allclose(out[2], (10 * covars[2] + 6 * pooled) / 16)


def test_a_demonstration_shorter_than_the_phases_scores_minus_infinity(synthetic_models):
    """A demonstration shorter than the phases scores minus infinity.

    The left-right HMM's paths visit every stage of every phase's dwell chain: fewer
    samples than stages is impossible (-inf, never NaN) and belongs nowhere; as many samples
    as stages is finite.
    """
    models, held = synthetic_models
    m = models["circle"]
    K = int(m.recognizer_.dwell.stages.sum())
    X = held["circle"][0].values
    short = m.score_parts(X[np.linspace(0, len(X) - 1, K - 1).astype(int)])
    assert short.total == -np.inf and short.shape == -np.inf and np.isfinite(short.offset)
    assert not m.accepts(short)
    assert np.isfinite(m.score(X[np.linspace(0, len(X) - 1, K).astype(int)]))
