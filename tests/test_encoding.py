"""Encoding (Sec. 2.2): BIC (Eq. 3), recognition by the forward algorithm, retrieval (Fig. 9)."""

from __future__ import annotations

import numpy as np
import pytest
from hmmlearn.hmm import GaussianHMM

from oc_imitation.demonstrations import DemonstrationSet, load_lasa
from oc_imitation.encoding.retrieval import generalised_trajectory, keypoints
from oc_imitation.encoding.space import VARIANCE_KEPT, fit_gesture_space, state_means, state_posteriors
from oc_imitation.hmm.full import MIN_COVAR, fit_full_hmm, max_supported_states, select_by_bic
from oc_imitation.model import TaskModel
from oc_imitation.preprocessing.scaling import Scaling
from oc_imitation.preprocessing.timenorm import resampled_stack


@pytest.fixture(scope="module")
def sshape(lasa_dir):
    """Sshape, 100 samples a demo; the model learns the first 6 demos, the 7th is held back."""
    ds = load_lasa("Sshape", n_samples=100)
    train = DemonstrationSet(ds.signals, ds.demos[:6], ds.rate_hz, ds.source)
    return ds, TaskModel(random_state=0).fit(train)


def eq3_n_parameters(K: int, D: int) -> int:
    """n_p of Eq. 3 for a fully-connected full-covariance HMM (NOTES.md), written out here as
    the reference select_by_bic's use of hmmlearn's bic() must match."""
    return (K - 1) + K * (K - 1) + K * D + K * D * (D + 1) // 2


@pytest.mark.parametrize("K, D", [(1, 1), (3, 2), (7, 5), (20, 10)])
def test_hmmlearn_bic_counts_the_parameters_of_eq3(K, D):
    """hmmlearn's bic() - (-2 score) is n_p log T, with Eq. 3's n_p (public API only)."""
    rng = np.random.default_rng(K + D)
    X = rng.normal(size=(50, D))
    hmm = GaussianHMM(n_components=K, covariance_type="full")
    hmm.startprob_ = np.full(K, 1.0 / K)
    hmm.transmat_ = np.full((K, K), 1.0 / K)
    hmm.means_ = rng.normal(size=(K, D))
    hmm.covars_ = np.tile(np.eye(D), (K, 1, 1))
    L = hmm.score(X)  # first: it sets n_features, which bic() reads before scoring
    n_p = (hmm.bic(X) + 2 * L) / np.log(len(X))
    assert n_p == pytest.approx(eq3_n_parameters(K, D), abs=1e-6)


def test_bic_is_eq3_in_signal_units():
    """BIC of every K is -2 L + n_p log T with L in signal units (score in the gesture space
    plus the log-Jacobian), whichever way the gesture space scales and rotates the data."""
    ds = load_lasa("Sshape", n_samples=60)
    demos = [d.values for d in ds.demos[:4]]
    space = fit_gesture_space(demos, np.array([s.range for s in ds.signals]),
                              np.array([s.resolution for s in ds.signals]))
    assert abs(space.log_jacobian()) > 1  # the check below would not see a missing Jacobian
    X, lengths = np.concatenate(demos), [len(D) for D in demos]
    sel = select_by_bic(X, lengths, space, max_states=4, random_state=0, patience=None)
    Z, T = space.apply(X, lengths), len(X)
    L = sel.hmm.score(Z, lengths) + T * space.log_jacobian()
    K, D = sel.n_states, Z.shape[1]
    assert sel.log_likelihood == pytest.approx(L, rel=1e-12)
    assert sel.bic[K] == pytest.approx(-2 * L + eq3_n_parameters(K, D) * np.log(T), rel=1e-12)


def test_bic_matches_hmmlearn_in_unit_scaling():
    rng = np.random.default_rng(0)
    X = np.concatenate([np.column_stack([np.sin(np.linspace(0, 6, 80)), np.linspace(0, 1, 80)])
                        + rng.normal(0, 0.05, (80, 2)) for _ in range(3)])
    sel = select_by_bic(X, [80] * 3, Scaling(np.zeros(2), np.ones(2)), max_states=6,
                        random_state=0, patience=None)
    assert sorted(sel.bic) == list(range(1, 7))
    assert sel.bic[sel.n_states] == pytest.approx(sel.hmm.bic(X, [80] * 3), rel=1e-9)
    assert sel.bic[sel.n_states] == min(sel.bic.values())
    assert sel.n_states > 1


def test_state_cap_follows_the_data():
    assert max_supported_states([10] * 5, 2) == 5
    assert max_supported_states([10] * 5, 30) == 1
    assert max_supported_states([500] * 5, 2, max_states=20) == 20


def test_covariance_floor_holds_on_degenerate_data():
    Z = np.column_stack([np.zeros(6000), np.tile(np.repeat(np.arange(3.0), 1000), 2)])
    plain = GaussianHMM(n_components=3, covariance_type="full", min_covar=MIN_COVAR, n_iter=5,
                        random_state=0).fit(Z, [3000, 3000])
    assert np.linalg.eigvalsh(plain.covars_).min() < MIN_COVAR  # hmmlearn alone goes below
    hmm = fit_full_hmm(Z, [3000, 3000], 3)
    eig = np.linalg.eigvalsh(hmm.covars_)
    assert np.all(np.isfinite(hmm.means_)) and eig.min() >= MIN_COVAR * (1 - 1e-9)


def test_keypoints_at_mid_times():
    kp = keypoints(np.array([0, 0, 0, 1, 1, 2]))
    np.testing.assert_allclose(kp.s, [0.0, 1 / 5, 3.5 / 5, 1.0])
    np.testing.assert_array_equal(kp.state, [0, 0, 1, 2])


def test_generalised_trajectory_interpolates_without_overshoot():
    means = np.array([[0.0], [1.0], [3.0]])
    kp = keypoints(np.array([0] * 10 + [1] * 10 + [2] * 10))
    traj = generalised_trajectory(means, kp, 301)
    s = np.linspace(0, 1, 301)
    for t, v in zip(kp.s, means[kp.state, 0]):
        assert traj[np.argmin(abs(s - t)), 0] == pytest.approx(v, abs=0.05)
    assert np.all(np.diff(traj[:, 0]) >= -1e-12) and traj.min() >= 0 and traj.max() <= 3


def test_bic_picks_several_states_and_retrieval_follows_the_demos(sshape):
    ds, model = sshape
    assert model.n_states_ > 1 and model.bic_[model.n_states_] < model.bic_[1]
    n = 100
    demos = resampled_stack([d.values for d in ds.demos[:6]], n)
    traj = model.retrieve(n)
    size = np.hypot(*np.ptp(ds.stacked(), axis=0))  # diagonal of the figure, mm
    rmse_mean = np.sqrt(((traj - demos.mean(axis=0)) ** 2).sum(axis=1).mean())
    rmse_each = np.sqrt(((traj - demos) ** 2).sum(axis=2).mean(axis=1))
    assert rmse_mean < 0.03 * size  # within 3% of the figure of the mean demonstration
    assert rmse_each.max() < 0.10 * size
    # Retrieval beats the crudest generalisation, the figure's centre.
    assert rmse_mean < 0.2 * np.sqrt(((demos.mean(axis=0) - demos.mean(axis=(0, 1))) ** 2)
                                     .sum(axis=1).mean())


def test_held_back_demo_belongs_other_shapes_do_not(sshape, lasa_dir):
    ds, model = sshape
    assert model.belongs(ds.demos[6])
    for name in ("GShape", "Angle", "NShape"):
        other = load_lasa(name, n_samples=100)
        assert not any(model.belongs(d) for d in other.demos[:3]), name
    assert model.score(ds.demos[6]) > max(model.score(d) for d in load_lasa("GShape", n_samples=100).demos)


def _gesture_demos(seed: int = 0, n_demos: int = 4):
    """A 2-D circle drawn twice per demonstration, plus a signal copying x, one of pure noise,
    every demonstration offset by a random context (as a displaced object would)."""
    rng = np.random.default_rng(seed)
    demos = []
    for _ in range(n_demos):
        s = np.linspace(0, 1, int(rng.integers(80, 120)))
        circle = np.column_stack([np.cos(4 * np.pi * s), np.sin(4 * np.pi * s)])
        X = np.column_stack([circle, circle[:, 0], 0.01 * rng.standard_normal(len(s))])
        demos.append(X + rng.normal(0, 0.5, 4))
    return demos, np.full(4, 2.0), np.full(4, 0.02)


def test_gesture_space_ignores_each_demonstrations_offset():
    demos, ranges, res = _gesture_demos()
    space = fit_gesture_space(demos, ranges, res)
    shifted = [D + np.array([3.0, -1.0, 0.5, 2.0]) * k for k, D in enumerate(demos)]
    np.testing.assert_allclose(fit_gesture_space(shifted, ranges, res).projection,
                               space.projection, atol=1e-10)
    lengths = [len(D) for D in demos]
    np.testing.assert_allclose(space.apply(np.concatenate(shifted), lengths),
                               space.apply(np.concatenate(demos), lengths), atol=1e-10)
    np.testing.assert_allclose(space.apply(shifted[1]), space.apply(demos[1]), atol=1e-10)


def test_gesture_space_keeps_the_gesture_whitened_and_drops_the_noise():
    demos, ranges, res = _gesture_demos()
    space = fit_gesture_space(demos, ranges, res)
    lengths = [len(D) for D in demos]
    Z = space.apply(np.concatenate(demos), lengths)
    # the circle spans 2 directions (x and its copy are one); the 1 % noise is dropped
    assert Z.shape[1] == 2
    np.testing.assert_allclose(np.cov(Z.T), np.eye(2), atol=1e-9)  # unit sample variance
    # the kept directions explain at least VARIANCE_KEPT of the centred, range-scaled data
    centred = np.concatenate([(D - D.mean(axis=0)) / ranges for D in demos])
    V = space.projection / np.linalg.norm(space.projection, axis=0)
    kept = np.sum((centred @ V) ** 2) / np.sum(centred ** 2)
    assert VARIANCE_KEPT <= kept <= 1.0


def test_state_means_are_posterior_weighted_signal_means():
    demos, ranges, res = _gesture_demos(seed=1)
    space = fit_gesture_space(demos, ranges, res)
    lengths = [len(D) for D in demos]
    hmm = fit_full_hmm(space.apply(np.concatenate(demos), lengths), lengths, 4)
    num, den = np.zeros((4, 4)), np.zeros(4)
    for D in demos:  # one demonstration at a time, by hand
        gamma = hmm.predict_proba(space.apply(D))
        num += gamma.T @ D
        den += gamma.sum(axis=0)
    gamma = state_posteriors(hmm, space, demos)
    np.testing.assert_allclose(state_means(gamma, demos), num / den[:, None], rtol=1e-10)


def test_a_constant_set_gives_a_finite_space():
    demos = [np.ones((20, 3)) * k for k in range(3)]
    space = fit_gesture_space(demos, np.ones(3), np.full(3, 0.01))
    assert space.projection.shape == (3, 1) and np.all(np.isfinite(space.projection))
    np.testing.assert_array_equal(space.apply(demos[2]), 0.0)
