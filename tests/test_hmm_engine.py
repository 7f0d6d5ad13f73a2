"""The hmmlearn adapter: its supported range, its floored M-step and its emission density."""

from __future__ import annotations

import logging
import subprocess
import sys
import tomllib
from pathlib import Path

import hmmlearn
import numpy as np
import pytest
from hmmlearn import _hmmc
from hmmlearn.hmm import GaussianHMM

from oc_imitation.hmm import engine, floor
from oc_imitation.hmm.compiled_gaussian import gaussian_kernels
from oc_imitation.hmm.engine import (
    FlooredGaussianHMM,
    check_hmmlearn_version,
    check_parameters,
    quiet_em,
    single_threaded,
    supported_range,
)
from oc_imitation.hmm.scaled import forward_backward_scaled, scaled_kernel

ROOT = Path(__file__).resolve().parents[1]


def test_supported_range_is_the_pyproject_pin():
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    assert f"hmmlearn{supported_range()}" in deps
    check_hmmlearn_version(hmmlearn.__version__)  # the installed one is inside it


@pytest.mark.parametrize("version, ok", [("0.3.3", True), ("0.3.4.dev2+g1234", True),
                                         ("0.3.10", True), ("0.3.2", False), ("0.2.8", False),
                                         ("0.4.0", False), ("1.0", False)])
def test_version_outside_the_range_is_a_clear_import_error(version, ok):
    if ok:
        check_hmmlearn_version(version)
        return
    with pytest.raises(ImportError, match=rf"needs hmmlearn >=0\.3\.3,<0\.4 .*found {version}"):
        check_hmmlearn_version(version)


def test_importing_the_adapter_with_another_hmmlearn_fails_clearly():
    """The check runs at import (a fresh interpreter, hmmlearn's version string replaced)."""
    code = ("import hmmlearn; hmmlearn.__version__ = '0.4.1'; "
            "import oc_imitation.preprocessing.variability")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode != 0
    assert done.stderr.strip().splitlines()[-1] == (
        "oc_imitation.exceptions.DependencyError: oc-imitation needs hmmlearn >=0.3.3,<0.4 (it extends hmmlearn's EM "
        "through private hooks), found 0.4.1: pip install 'hmmlearn>=0.3.3,<0.4'")


def test_the_command_line_says_a_wrong_hmmlearn_in_one_line():
    """A wrong hmmlearn reaches the user as one line and exit 1, not a traceback."""
    code = ("import sys, hmmlearn; hmmlearn.__version__ = '0.4.1'; "
            "from oc_imitation.cli import main; sys.exit(main(['inspect', 'no-such.npz']))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 1
    assert done.stderr.strip().splitlines() == [
        "oc-imitation: oc-imitation needs hmmlearn >=0.3.3,<0.4 (it extends hmmlearn's EM "
        "through private hooks), found 0.4.1: pip install 'hmmlearn>=0.3.3,<0.4'"]


def _two_clusters(rng: np.random.Generator) -> tuple[np.ndarray, list[int]]:
    X = np.concatenate([rng.normal([0.0, 0.0, 1.0], 0.5, (60, 3)),
                        rng.normal([3.0, -1.0, 0.0], 0.7, (60, 3))])
    return np.concatenate([X, X[::-1] + 0.1]), [120, 120]


def _set(hmm: GaussianHMM, K: int, X: np.ndarray, covariance_type: str) -> GaussianHMM:
    hmm.startprob_ = np.full(K, 1.0 / K)
    hmm.transmat_ = np.full((K, K), 0.1 / (K - 1)) + np.eye(K) * (0.9 - 0.1 / (K - 1))
    hmm.means_ = X[[0, -1]]
    cov = np.cov(X.T)
    hmm.covars_ = np.tile(cov, (K, 1, 1)) if covariance_type == "full" else np.tile(np.diag(cov), (K, 1))
    return hmm


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("implementation", ["log", "scaling"])
@pytest.mark.parametrize("covariance_type", ["full", "diag"])
def test_without_a_binding_floor_em_is_hmmlearn_s(covariance_type, implementation, compiled,
                                                  monkeypatch):
    """Same start, floor far below every variance: the custom emission density, the E-step
    over all sequences at once and the floored M-step give hmmlearn's own EM, iteration for
    iteration (sequences of unequal lengths, one of a single sample), with the compiled
    scaled forward-backward and with hmmlearn's kernels."""
    if not compiled:
        monkeypatch.setattr(engine, "scaled_kernel", lambda: None)
        monkeypatch.setattr(floor, "gaussian_kernels", lambda: None)
    elif scaled_kernel() is None:
        pytest.skip("Numba is not installed")
    X, _ = _two_clusters(np.random.default_rng(0))
    lengths = [120, 1, 70, 49]
    kw = dict(n_components=2, covariance_type=covariance_type, min_covar=1e-9, n_iter=4,
              tol=0.0, init_params="", params="stmc", implementation=implementation)
    ours = _set(FlooredGaussianHMM(**kw), 2, X, covariance_type)
    theirs = _set(GaussianHMM(**kw), 2, X, covariance_type)
    assert ours.score(X, lengths) == pytest.approx(theirs.score(X, lengths), rel=1e-12)
    np.testing.assert_allclose(ours.predict_proba(X, lengths), theirs.predict_proba(X, lengths),
                               rtol=1e-10, atol=1e-12)
    ours.fit(X, lengths)
    theirs.fit(X, lengths)
    for name in ("startprob_", "transmat_", "means_", "covars_"):
        np.testing.assert_allclose(getattr(ours, name), getattr(theirs, name), rtol=1e-9,
                                   atol=1e-12, err_msg=name)
    assert np.ptp(ours.means_[:, 0]) > 2  # EM moved somewhere: the two clusters


@pytest.mark.parametrize("covariance_type", ["full", "diag"])
def test_floored_m_step_floors_where_hmmlearn_does_not(covariance_type):
    """Three states on data with one constant column and three repeated values: hmmlearn's
    M-step shrinks the states onto the repeated values (variance ~0); the adapter's keeps
    every variance (eigenvalue) at min_covar."""
    Z = np.column_stack([np.zeros(600), np.tile(np.repeat(np.arange(3.0), 100), 2)])
    floor = 1e-3
    kw = dict(n_components=3, covariance_type=covariance_type, min_covar=floor, n_iter=5,
              init_params="", params="stmc")
    start = dict(startprob_=np.full(3, 1 / 3), transmat_=np.full((3, 3), 1 / 3),
                 means_=np.array([[0.0, 0.1], [0.0, 1.1], [0.0, 1.9]]))
    fitted = []
    for cls in (GaussianHMM, FlooredGaussianHMM):
        hmm = cls(**kw)
        for name, value in start.items():
            setattr(hmm, name, value)
        hmm.covars_ = (np.tile(np.eye(2), (3, 1, 1)) if covariance_type == "full"
                       else np.ones((3, 2)))
        fitted.append(np.linalg.eigvalsh(hmm.fit(Z, [300, 300]).covars_).min())
    plain, floored = fitted
    assert plain < floor / 10
    assert floored >= floor * (1 - 1e-9)


def test_check_parameters_refuses_rows_that_do_not_sum_to_one():
    X, _ = _two_clusters(np.random.default_rng(1))
    hmm = _set(FlooredGaussianHMM(n_components=2, covariance_type="full"), 2, X, "full")
    check_parameters(hmm)
    hmm.transmat_ = np.array([[0.5, 0.4], [0.5, 0.5]])
    with pytest.raises(ValueError, match="transmat_ rows must sum to 1"):
        check_parameters(hmm)


@pytest.mark.parametrize("case", ["valid", "indefinite", "asymmetric", "nan", "shape"])
def test_set_parameters_accepts_and_rejects_what_hmmlearn_s_setter_does(case):
    """The batched covariance check says yes or no as hmmlearn's per-state setter does, with
    its message (the component named is the first bad one)."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 2, 2))
    covars = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(2)
    if case == "indefinite":
        covars[1] = np.array([[1.0, 2.0], [2.0, 1.0]])
    elif case == "asymmetric":
        covars[2, 0, 1] += 0.5
    elif case == "nan":
        covars[1, 1, 1] = np.nan
    elif case == "shape":
        covars = covars[:, 0]
    theirs = GaussianHMM(n_components=3, covariance_type="full")
    ours = FlooredGaussianHMM(n_components=3, covariance_type="full")
    start, trans, means = np.full(3, 1 / 3), np.full((3, 3), 1 / 3), rng.normal(size=(3, 2))
    try:
        theirs.covars_ = covars
    except ValueError as error:
        expected = str(error)
    else:
        expected = None
    if expected is None:
        ours.set_parameters(start, trans, means, covars)
        np.testing.assert_array_equal(ours.covars_, covars)
        assert ours.covars_ is not covars  # a copy, as hmmlearn's setter makes
    else:
        assert case != "valid"
        with pytest.raises(ValueError) as error:
            ours.set_parameters(start, trans, means, covars)
        assert str(error.value) == expected or case == "nan"


@pytest.mark.parametrize("covariance_type", ["full", "diag"])
def test_scaled_score_posteriors_and_bic_are_hmmlearn_s(covariance_type):
    """The scaled forward(-backward) gives hmmlearn's log-implementation score, posteriors
    and BIC; a sample hundreds of standard deviations from every state (the scaled pass
    underflows) still gets the log pass's number."""
    X, _ = _two_clusters(np.random.default_rng(1))
    lengths = [120, 1, 70, 49]
    kw = dict(n_components=2, covariance_type=covariance_type, implementation="log")
    theirs = _set(GaussianHMM(**kw), 2, X, covariance_type)
    ours = FlooredGaussianHMM(**kw)
    cov = np.cov(X.T)
    ours.set_parameters(theirs.startprob_, theirs.transmat_, theirs.means_,
                        np.tile(cov, (2, 1, 1)) if covariance_type == "full"
                        else np.tile(np.diag(cov), (2, 1)))
    assert ours.score_scaled(X, lengths) == pytest.approx(theirs.score(X, lengths), rel=1e-12)
    assert ours.bic_scaled(X, lengths) == pytest.approx(theirs.bic(X, lengths), rel=1e-12)
    np.testing.assert_allclose(ours.predict_proba_scaled(X, lengths),
                               theirs.predict_proba(X, lengths), rtol=1e-9, atol=1e-12)
    far = X.copy()
    far[5] += 1e3
    with pytest.raises(ValueError, match="underflow"):
        ours._score_batched(far, lengths, False, scaling=True)
    assert ours.score_scaled(far, lengths) == pytest.approx(theirs.score(far, lengths),
                                                            rel=1e-12)


def _hmmlearn_forward_backward(startprob, transmat, frameprob, lengths):
    """hmmlearn's own scaled kernels, one sequence a call, and its posteriors' normalisation."""
    log_prob, posteriors, xi, a = 0.0, [], np.zeros_like(transmat), 0
    for n in lengths:
        frame = frameprob[a:a + n]
        one, fwd, scaling = _hmmc.forward_scaling(startprob, transmat, frame)
        bwd = _hmmc.backward_scaling(startprob, transmat, frame, scaling)
        log_prob += one
        gamma = fwd * bwd
        posteriors.append(gamma / np.where(gamma.sum(axis=1) == 0, 1.0, gamma.sum(axis=1))[:, None])
        if n > 1:
            xi += _hmmc.compute_scaling_xi_sum(fwd, transmat, bwd, frame)
        a += n
    return log_prob, np.concatenate(posteriors), xi


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("seed", range(3))
def test_the_batched_scaled_forward_backward_is_hmmlearn_s(seed, compiled):
    """Log-likelihood, posteriors and expected transitions of several sequences at once
    (one of a single sample, a structurally zero transition, a sample no state emits)
    are those of hmmlearn's per-sequence kernels; an underflowing step raises hmmlearn's
    ValueError."""
    kernel = scaled_kernel() if compiled else None
    if compiled and kernel is None:
        pytest.skip("Numba is not installed")
    rng = np.random.default_rng(seed)
    K, lengths = 5, [40, 1, 17, 60]
    transmat = rng.random((K, K))
    transmat[0, 3] = 0.0
    transmat /= transmat.sum(axis=1, keepdims=True)
    startprob = rng.dirichlet(np.ones(K))
    frameprob = rng.random((sum(lengths), K)) ** 3
    frameprob[10, :2] = 0.0
    ends = np.cumsum(lengths)
    ours = forward_backward_scaled(startprob, transmat, frameprob, ends, True, kernel)
    log_prob, posteriors, xi = _hmmlearn_forward_backward(startprob, transmat, frameprob, lengths)
    assert ours.log_prob == pytest.approx(log_prob, rel=1e-12)
    np.testing.assert_allclose(ours.posteriors, posteriors, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(ours.xi_sum, xi, rtol=1e-10, atol=1e-14)
    assert ours.xi_sum[0, 3] == 0.0
    forward_only = forward_backward_scaled(startprob, transmat, frameprob, ends, False, kernel)
    assert forward_only.log_prob == ours.log_prob and forward_only.posteriors.size == 0
    frameprob[50] = 0.0
    with pytest.raises(ValueError, match="underflow"):
        forward_backward_scaled(startprob, transmat, frameprob, ends, True, kernel)


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("D", [1, 2, 5])
def test_the_emission_density_is_hmmlearn_s_compiled_or_not(D, compiled):
    """The factors and the density of every sample under every state, by the compiled loops
    and by NumPy, are hmmlearn's full-covariance density, far from the origin too; a
    covariance that is not positive-definite is refused by both."""
    from hmmlearn.stats import log_multivariate_normal_density

    if compiled and gaussian_kernels() is None:
        pytest.skip("Numba is not installed")
    rng = np.random.default_rng(D)
    X, means = rng.normal(size=(40, D)) + 50.0, rng.normal(size=(4, D)) + 50.0
    A = rng.normal(size=(4, D, D))
    covars = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(D)
    inv_chol, log_det = floor.gaussian_factors(covars, compiled)
    np.testing.assert_allclose(log_det, np.linalg.slogdet(covars)[1], rtol=1e-12)
    np.testing.assert_allclose(inv_chol @ covars @ np.swapaxes(inv_chol, 1, 2),
                               np.broadcast_to(np.eye(D), covars.shape), atol=1e-9)
    np.testing.assert_allclose(floor.log_gaussian_full(X[::2], means, inv_chol, log_det, compiled),
                               log_multivariate_normal_density(X[::2], means, covars, "full"),
                               rtol=1e-12, atol=1e-10)
    covars[1] = -np.eye(D)
    with pytest.raises(np.linalg.LinAlgError):
        floor.gaussian_factors(covars, compiled)


def test_quiet_em_drops_warnings_until_the_outermost_context_ends(caplog):
    """hmmlearn's "not converging" warnings are dropped inside nested contexts, errors are
    not, and the logger says everything again once they end."""
    log = logging.getLogger("hmmlearn.base")
    with caplog.at_level(logging.WARNING, logger="hmmlearn.base"):
        with quiet_em():
            with quiet_em():
                log.warning("inner")
            log.warning("outer")
            log.error("an error")
        log.warning("after")
    assert [r.getMessage() for r in caplog.records] == ["an error", "after"]
    assert not log.filters


def test_single_threaded_holds_one_blas_thread_until_the_outermost_context_ends():
    """Nested contexts keep one BLAS thread until the outer one ends, which restores the
    previous limit."""
    from threadpoolctl import threadpool_info

    def blas_threads():
        return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]

    before = blas_threads()
    with single_threaded():
        with single_threaded():
            assert set(blas_threads()) <= {1}
        assert set(blas_threads()) <= {1}
    assert blas_threads() == before


def test_the_floor_lifts_only_the_states_below_it():
    """States whose every eigenvalue is above the floor come back symmetrised and
    otherwise untouched; the others get their eigenvalues raised to the floor, eigenvectors
    kept (the eigen-decomposition's reconstruction)."""
    rng = np.random.default_rng(5)
    A = rng.normal(size=(4, 3, 3))
    covars = A @ np.swapaxes(A, 1, 2) + 0.5 * np.eye(3)
    covars[2] = np.diag([1.0, 1e-6, 2.0])
    covars[0, 0, 1] += 1e-9  # asymmetric by rounding
    floored = floor.floor_covariances(covars, "full", 1e-3)
    sym = 0.5 * (covars + np.swapaxes(covars, 1, 2))
    np.testing.assert_array_equal(floored[[0, 1, 3]], sym[[0, 1, 3]])
    vals, vecs = np.linalg.eigh(sym[2])
    np.testing.assert_allclose(floored[2], vecs @ np.diag(np.maximum(vals, 1e-3)) @ vecs.T,
                               rtol=1e-12, atol=1e-15)
    assert np.linalg.eigvalsh(floored[2]).min() == pytest.approx(1e-3, rel=1e-9)
