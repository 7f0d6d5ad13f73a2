"""Recognition (Sec. 2.2): scores that compare across models, a held-out threshold, ``recognize``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import multivariate_normal
from scipy.stats import t as student_t

from oc_imitation.cli import main
from oc_imitation.demonstrations import (
    Demonstration,
    DemonstrationSet,
    Signal,
    load_lasa,
)
from oc_imitation.encoding.hmm import as_gaussian_hmm
from oc_imitation.encoding.recognition import (
    OUTLIER_SIGMAS,
    belongs_threshold,
    fit_complement,
    log_likelihood,
)
from oc_imitation.encoding.space import fit_gesture_space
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
    models, _ = synthetic_models
    # The line keeps one principal component, the others two: the case where densities in
    # each model's own latent space made the line win every comparison.
    assert models["line"].space_.projection.shape[1] == 1
    assert all(models[k].space_.projection.shape[1] == 2 for k in ("circle", "eight"))


def test_argmax_of_scores_is_the_true_gesture(synthetic_models):
    models, held = synthetic_models
    for kind, demos in held.items():
        for d in demos:
            scores = {k: m.score(d) for k, m in models.items()}
            assert max(scores, key=scores.get) == kind, (kind, scores)


def test_threshold_accepts_held_out_and_rejects_other_gestures(synthetic_models):
    models, held = synthetic_models
    for kind, m in models.items():
        assert all(m.belongs(d) for d in held[kind]), kind
        for other, demos in held.items():
            if other != kind:
                assert not any(m.belongs(d) for d in demos), (kind, other)
    # The same path drawn backwards shares every column and every position: only the order
    # of the states tells it apart.
    back = _set("back", 3, seed=99)
    assert not any(models["line"].belongs(d) for d in back.demos)


def test_log_likelihood_is_the_gaussian_density_in_signal_units():
    """One state, one of two components kept: the score must be the explicit Gaussian of the
    signals (PCA back-projected, the left-out direction at its residual variance), plus the
    Student-t of the demonstration's mean: an independent reference for the change of
    variables, the residual term and the offset term."""
    rng = np.random.default_rng(3)
    res = np.array([0.01, 0.02, 0.05])
    ranges = np.array([2.0, 5.0, 1.0])
    demos = []
    for _ in range(4):
        z = rng.normal(size=(60, 1))
        demos.append(np.column_stack([z[:, 0] * 0.5, 1.2 * z[:, 0] + rng.normal(0, 0.05, 60),
                                      rng.normal(0, 0.3, 60)]) + rng.normal(0, 1, 3))
    kept = np.array([True, True, False])
    space = fit_gesture_space([d[:, kept] for d in demos], ranges[kept], res[kept])
    assert space.projection.shape == (2, 1)
    mu, var = np.array([[0.3]]), np.array([[[1.7]]])
    hmm = as_gaussian_hmm(np.ones(1), np.ones((1, 1)), mu, var)
    comp = fit_complement(demos, kept, res)
    X = demos[0] + rng.normal(0, 0.1, demos[0].shape)
    # Reference: covariance of the kept, centred signals in signal units.
    P = space.projection
    V = P / np.linalg.norm(P, axis=0)
    sigma = 1 / np.linalg.norm(P, axis=0)
    R = np.diag(ranges[kept])
    cov_u = V @ np.diag(sigma) @ var[0] @ np.diag(sigma) @ V.T + space.residual_var * (np.eye(2) - V @ V.T)
    mean_u = (V * sigma) @ mu[0]
    c = X - X.mean(axis=0)
    ref = multivariate_normal(R @ mean_u, R @ cov_u @ R).logpdf(c[:, kept]).sum()
    ref += multivariate_normal(0.0, comp.dropped_std[0] ** 2).logpdf(c[:, 2]).sum()
    ref += student_t(comp.offset_dof, comp.offset_loc, comp.offset_scale).logpdf(X.mean(axis=0)).sum()
    # The centred samples' N - 1 degrees of freedom: the change of variables of the kept
    # signals counted once less, the dropped signal's normalisation once less.
    ref += np.sum(np.log(sigma)) + np.sum(np.log(ranges[kept])) + 0.5 * np.log(2 * np.pi * comp.dropped_std[0] ** 2)
    assert log_likelihood(hmm, space, comp, X) == pytest.approx(ref, rel=1e-9, abs=1e-7)


def test_scores_change_with_the_unit_by_the_jacobian_alone():
    """Recording in other units (x 1000, ranges and resolutions too) must shift every score by
    -2 log(1000) per sample, the same for every model, so the argmax cannot change."""
    ds = _set("eight", 6, seed=5)
    m = TaskModel(random_state=0).fit(ds)
    big = DemonstrationSet(tuple(Signal(s.name, s.group, s.range * 1e3, s.resolution * 1e3)
                                 for s in SIGNALS),
                           [Demonstration(d.t, d.values * 1e3) for d in ds.demos], 15.0)
    mb = TaskModel(random_state=0).fit(big)
    X = _set("eight", 1, seed=6).demos[0].values
    assert mb.score(X * 1e3) == pytest.approx(m.score(X) - 2 * np.log(1e3), abs=1e-6)
    assert mb.threshold_ == pytest.approx(m.threshold_ - 2 * np.log(1e3), abs=1e-6)


def test_threshold_is_robust_to_one_outlying_demonstration():
    loo = np.array([-4.0, -6.2, -3.9, -5.1, -4.3, -7.05])
    base = belongs_threshold(loo, 2)
    spread = 1.4826 * np.median(np.abs(loo - np.median(loo)))
    assert spread > 1.0  # above the floor of 2 signals
    assert base == pytest.approx(np.median(loo) - OUTLIER_SIGMAS * spread)
    outlier = loo.copy()
    outlier[0] = -40.0
    # min - max(1, max - min), the rule it replaces, drops by 66 nats per sample here.
    def old(x):
        return x.min() - max(1.0, x.max() - x.min())

    assert abs(belongs_threshold(outlier, 2) - base) < 0.1 * abs(old(outlier) - old(loo))
    # ... and the outlying demonstration itself no longer belongs to the model it was part of.
    assert belongs_threshold(outlier, 2) > -40.0 > old(outlier)
    # Identical held-out scores: the floor sqrt(D / 2) of D = 8 signals.
    assert belongs_threshold(np.full(5, -3.0), 8) == pytest.approx(-3.0 - OUTLIER_SIGMAS * 2.0)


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
    # (In one dimension the threshold's floor, sqrt(1/2) nats per sample, is wider than what
    # separates these three: belongs does not reject them, the argmax tells them apart.)


LASA_SHAPES = ("Line", "heee", "Sshape", "GShape", "Angle")


def test_lasa_fold_argmax_and_belongs(lasa_dir):
    """One fold of LASA leave-one-out (the last demonstration held out) on five shapes; the
    full 30 x 7 is the benchmark's. Line keeps one component, heee was the old false-acceptor."""
    sets = {n: load_lasa(n, n_samples=120) for n in LASA_SHAPES}
    models = {n: TaskModel().fit(DemonstrationSet(s.signals, s.demos[:-1], s.rate_hz))
              for n, s in sets.items()}
    accepted, false = [], []
    for n, s in sets.items():
        scores = {k: m.score(s.demos[-1]) for k, m in models.items()}
        assert max(scores, key=scores.get) == n, (n, scores)
        accepted.append(models[n].belongs(s.demos[-1]))
        false += [f"{k} accepts {n}" for k, m in models.items() if k != n and m.belongs(s.demos[-1])]
    # Over all of LASA true acceptance is about 95 % and false acceptance about 1 % (the
    # benchmark's figures); here GShape's model accepts heee's demonstration by 0.2 nats.
    assert sum(accepted) >= len(sets) - 1, accepted
    assert len(false) <= 1, false


def _csv(path, values):
    path.write_text("x,y\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in values) + "\n")


def test_recognize_json(synthetic_models, tmp_path, capsys):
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
    from hmmlearn.stats import log_multivariate_normal_density

    from oc_imitation.preprocessing.floor import gaussian_factors, log_gaussian_full

    rng = np.random.default_rng(D)
    X, means = rng.normal(size=(40, D)), rng.normal(size=(4, D))
    A = rng.normal(size=(4, D, D))
    covars = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(D)
    np.testing.assert_allclose(log_gaussian_full(X, means, *gaussian_factors(covars)),
                               log_multivariate_normal_density(X, means, covars, "full"),
                               rtol=1e-12, atol=1e-10)
