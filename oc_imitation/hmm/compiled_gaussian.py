"""The full-covariance Gaussian of :mod:`~.floor`, compiled by Numba (the ``fast`` extra).

A gesture's emissions are a few thousand samples in a few dimensions under some twenty
states, recomputed at every EM iteration of dozens of fits: NumPy's per-call overhead
(a batched Cholesky, a solve, an einsum) is most of their cost. These loops compute the
same quantities, the factors with LAPACK's Cholesky through Numba, the densities with
every inner loop along the samples (contiguous, vectorised). :func:`~.floor.gaussian_factors`
and :func:`~.floor.log_gaussian_full` call them when asked (``compiled=True``, the EM of
:class:`~.engine.FlooredGaussianHMM`) and Numba is there (:func:`gaussian_kernels`), and run
NumPy otherwise; ``tests/test_hmm_engine.py`` checks both against hmmlearn's
density.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ..fast import numba_module


def _factors(covars: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """L^{-1} and log det of every state's covariance (covars = L L^T, LAPACK's Cholesky)."""
    K, D = covars.shape[0], covars.shape[1]
    inv_chol = np.zeros((K, D, D))
    log_det = np.zeros(K)
    eye = np.eye(D)
    for k in range(K):
        chol = np.linalg.cholesky(np.ascontiguousarray(covars[k]))
        inv_chol[k] = np.linalg.solve(chol, eye)
        for i in range(D):
            log_det[k] += 2.0 * np.log(chol[i, i])
    return inv_chol, log_det


def _log_density(X: np.ndarray, means: np.ndarray, inv_chol: np.ndarray,
                 log_det: np.ndarray) -> np.ndarray:
    """Return log N(x_n; mu_k, L_k L_k^T) of every sample and state, shape (n_samples, n_states)."""
    N, D = X.shape
    K = means.shape[0]
    Xt = np.ascontiguousarray(X.T)
    out = np.empty((K, N))
    diff = np.empty((D, N))
    acc = np.empty(N)
    constant = D * np.log(2.0 * np.pi)
    for k in range(K):
        for j in range(D):
            for n in range(N):
                diff[j, n] = Xt[j, n] - means[k, j]
        for n in range(N):
            out[k, n] = 0.0
        for i in range(D):  # (L_k^{-1} (x_n - mu_k))_i, squared and summed over i
            for n in range(N):
                acc[n] = 0.0
            for j in range(D):
                c = inv_chol[k, i, j]
                for n in range(N):
                    acc[n] += c * diff[j, n]
            for n in range(N):
                out[k, n] += acc[n] * acc[n]
        for n in range(N):
            out[k, n] = -0.5 * (constant + out[k, n] + log_det[k])
    return np.ascontiguousarray(out.T)


class GaussianKernels(NamedTuple):
    """The compiled :func:`_factors` and :func:`_log_density`."""

    factors: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    log_density: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@functools.cache
def gaussian_kernels() -> GaussianKernels | None:
    """Compile the kernels (Numba, cached on disk), or None when Numba is missing or disabled.

    ``OC_IMITATION_NUMBA=0`` disables them (:mod:`oc_imitation.fast`).
    """
    numba = numba_module()
    if numba is None:
        return None
    jit = numba.njit(cache=True, nogil=True)
    return GaussianKernels(jit(_factors), jit(_log_density))
