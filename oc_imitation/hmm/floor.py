"""Covariance floor and the batched full-covariance Gaussian density.

hmmlearn applies ``min_covar`` only when it initialises covariances itself; its M-step can
still shrink a state onto a few identical samples and make it singular (hmmlearn #285, #365).
:func:`floor_covariances` is the floor re-applied after every M-step, and
:func:`log_gaussian_full` the emission density, by
:class:`~.engine.FlooredGaussianHMM` (the only module touching hmmlearn's hooks); in its EM,
with Numba, the density and its factors are :mod:`~.compiled_gaussian`'s loops, in NumPy
otherwise.
"""

from __future__ import annotations

import numpy as np

from .compiled_gaussian import gaussian_kernels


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
    shifted = sym - floor * np.eye(sym.shape[1])
    # every eigenvalue above the floor (sym - floor I positive-definite): nothing to lift; a
    # factor is a fifth of a decomposition's cost, so only the states that fail it are lifted
    if _positive_definite(shifted):
        return sym
    low = np.array([not _positive_definite(S[None]) for S in shifted])
    vals, vecs = np.linalg.eigh(sym[low])
    out = sym.copy()
    out[low] = np.einsum("kij,kj,klj->kil", vecs, np.maximum(vals, floor), vecs)
    return out


def _positive_definite(matrices: np.ndarray) -> bool:
    """Whether every matrix of the stack has a Cholesky factor."""
    try:
        np.linalg.cholesky(matrices)
    except np.linalg.LinAlgError:
        return False
    return True


def gaussian_factors(covars: np.ndarray, compiled: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Inverse Cholesky factors and log-determinants of full covariances.

    Parameters
    ----------
    covars : array, shape (n_states, n_features, n_features)
        Symmetric positive-definite.
    compiled : bool
        Run :mod:`~.compiled_gaussian`'s loops where Numba is there (EM's many calls);
        False: NumPy, and a one-off call (scoring) does not import Numba.

    Returns
    -------
    inv_chol : array, shape (n_states, n_features, n_features)
        L^{-1}, with covars = L L^T.
    log_det : array, shape (n_states,)
    """
    kernels = gaussian_kernels() if compiled else None
    if kernels is not None:
        return kernels.factors(np.ascontiguousarray(covars, dtype=float))
    chol = np.linalg.cholesky(covars)
    eye = np.broadcast_to(np.eye(covars.shape[1]), covars.shape)
    inv_chol = np.linalg.solve(chol, eye)
    return inv_chol, 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)


def log_gaussian_full(X: np.ndarray, means: np.ndarray, inv_chol: np.ndarray,
                      log_det: np.ndarray, compiled: bool = False) -> np.ndarray:
    """Log-density of every sample under every full-covariance Gaussian, all states at once.

    The same numbers as hmmlearn's ``log_multivariate_normal_density(..., "full")``, which
    loops over states with one SciPy Cholesky and triangular solve each, on every call; for
    the few signals and states of a gesture that loop's overhead dominates learning a task
    (``scripts/bench.py``). Here the factors (:func:`gaussian_factors`) are computed once per M-step.

    Parameters
    ----------
    X : array, shape (n_samples, n_features)
    means : array, shape (n_states, n_features)
    inv_chol, log_det : from :func:`gaussian_factors`
    compiled : bool
        As :func:`gaussian_factors`'s.

    Returns
    -------
    array, shape (n_samples, n_states)
    """
    kernels = gaussian_kernels() if compiled else None
    if kernels is not None:
        return kernels.log_density(*(np.ascontiguousarray(a, dtype=float)
                                      for a in (X, means, inv_chol, log_det)))
    N, D = X.shape
    K = len(means)
    # L_k^{-1} (x - mu_k) = L_k^{-1} x - L_k^{-1} mu_k: every state's transform of every
    # sample in one (N, D) x (D, D K) matrix product; batched (K, N, D) products of small
    # factors cost several times more. Both about the means' centre, so that data far from
    # the origin lose no digits to the difference.
    centre = means.mean(axis=0)
    A = np.ascontiguousarray(np.transpose(inv_chol, (2, 1, 0)).reshape(D, D * K))
    sol = ((X - centre) @ A).reshape(N, D, K)  # [n, i, k] = (L_k^{-1} x_n)_i
    sol -= np.einsum("kij,kj->ik", inv_chol, means - centre)
    return -0.5 * (D * np.log(2 * np.pi) + np.einsum("nik,nik->nk", sol, sol) + log_det)
