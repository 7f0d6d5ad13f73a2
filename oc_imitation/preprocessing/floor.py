"""A GaussianHMM whose covariances never fall below a floor, at any EM step.

hmmlearn applies ``min_covar`` only when it initialises covariances itself; its M-step can
still shrink a state onto a few identical samples and make it singular (hmmlearn #285, #365).
This subclass re-applies the floor after every M-step, which is all the paper needs on top of
hmmlearn's Baum-Welch.
"""

from __future__ import annotations

import contextlib
import functools
import logging
from collections.abc import Iterator

import numpy as np
from hmmlearn.hmm import GaussianHMM
from threadpoolctl import ThreadpoolController


def floor_covariances(covars: np.ndarray, covariance_type: str, floor: float) -> np.ndarray:
    """Covariances with every variance (eigenvalue, for ``"full"``) at least ``floor``.

    Parameters
    ----------
    covars : array, shape (n_states, n_features) for "diag", (n_states, n, n) for "full"
    covariance_type : {"diag", "full"}
    floor : float
        Smallest variance, in the (scaled) data's unit squared.
    """
    if covariance_type == "diag":
        return np.maximum(covars, floor)
    if covariance_type != "full":
        raise ValueError(f"unsupported covariance_type {covariance_type!r}")
    sym = 0.5 * (covars + np.swapaxes(covars, 1, 2))
    vals, vecs = np.linalg.eigh(sym)
    return np.einsum("kij,kj,klj->kil", vecs, np.maximum(vals, floor), vecs)


def gaussian_factors(covars: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse Cholesky factors and log-determinants of full covariances.

    Parameters
    ----------
    covars : array, shape (n_states, n_features, n_features)
        Symmetric positive-definite.

    Returns
    -------
    inv_chol : array, shape (n_states, n_features, n_features)
        L^{-1}, with covars = L L^T.
    log_det : array, shape (n_states,)
    """
    chol = np.linalg.cholesky(covars)
    eye = np.broadcast_to(np.eye(covars.shape[1]), covars.shape)
    inv_chol = np.linalg.solve(chol, eye)
    return inv_chol, 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)


def log_gaussian_full(X: np.ndarray, means: np.ndarray, inv_chol: np.ndarray,
                      log_det: np.ndarray) -> np.ndarray:
    """Log-density of every sample under every full-covariance Gaussian, all states at once.

    The same numbers as hmmlearn's ``log_multivariate_normal_density(..., "full")``, which
    loops over states with one SciPy Cholesky and triangular solve each, on every call; for
    the few signals and states of a gesture that loop's overhead was 60 % of learning a
    task. Here the factors (:func:`gaussian_factors`) are computed once per M-step.

    Parameters
    ----------
    X : array, shape (n_samples, n_features)
    means : array, shape (n_states, n_features)
    inv_chol, log_det : from :func:`gaussian_factors`

    Returns
    -------
    array, shape (n_samples, n_states)
    """
    diff = X[None, :, :] - means[:, None, :]
    sol = diff @ np.swapaxes(inv_chol, 1, 2)  # L^{-1} (x - mu) for every state and sample
    D = X.shape[1]
    return (-0.5 * (D * np.log(2 * np.pi) + (sol ** 2).sum(axis=2) + log_det[:, None])).T


class FlooredGaussianHMM(GaussianHMM):
    """:class:`hmmlearn.hmm.GaussianHMM` with ``min_covar`` enforced after every M-step
    (and the full-covariance emission density of :func:`log_gaussian_full`)."""

    _factors: tuple | None = None

    def _compute_log_likelihood(self, X):
        if self.covariance_type != "full":
            return super()._compute_log_likelihood(X)
        # The factors are reused while the parameters are the same arrays (hmmlearn calls
        # this once per sequence between M-steps); holding them keeps their ids unique.
        cached = self._factors
        if cached is None or cached[0] is not self.means_ or cached[1] is not self._covars_:
            try:
                cached = (self.means_, self._covars_, *gaussian_factors(self._covars_))
            except np.linalg.LinAlgError:
                raise ValueError("'covars' must be symmetric, positive-definite") from None
            self._factors = cached
        return log_gaussian_full(X, self.means_, cached[2], cached[3])

    def _do_mstep(self, stats):
        super()._do_mstep(stats)
        if "c" in self.params:
            self._covars_ = floor_covariances(self._covars_, self.covariance_type,
                                              self.min_covar)


@functools.cache
def _blas() -> ThreadpoolController:
    # Found once: scanning the loaded libraries took 1.6 ms, on every one of the ~70 fits
    # of learning one task.
    return ThreadpoolController()


@contextlib.contextmanager
def quiet_em() -> Iterator[None]:
    """Run hmmlearn fits single-threaded and without its "not converging" log.

    The matrices of these HMMs are tiny (a few signals, a few hundred samples a state); a
    multi-threaded BLAS spends ten times longer starting threads than computing. With a
    covariance prior and floor, and with as few as 2 iterations (Sec. 2.1), the likelihood
    hmmlearn monitors may dip slightly; that is expected here, not a fault.
    """
    log = logging.getLogger("hmmlearn.base")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        with _blas().limit(limits=1, user_api="blas"):
            yield
    finally:
        log.setLevel(level)
