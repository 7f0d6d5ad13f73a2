"""The scaled forward-backward pass of every sequence in one compiled call (Rabiner 1989, Sec. V.A).

hmmlearn's C kernels (``_hmmc.forward_scaling``, ``_hmmc.backward_scaling``) run one
sequence a call; learning a gesture runs hundreds of E-steps over a handful of sequences of a
few hundred samples, where the calls' overhead, and the NumPy normalisation of the
posteriors and the expected transitions around them, cost more than the recursions.
:func:`forward_backward_scaled` is the same recursion as hmmlearn's kernels (the same
products and the same underflow check; the sums in another order), together with the posteriors
gamma_t(k) and the expected transitions sum_t xi_t(i, j) of Baum-Welch, for all sequences at
once, compiled by Numba (the ``fast`` extra, :mod:`oc_imitation.fast`).

:class:`~.engine.FlooredGaussianHMM` calls it when Numba is there
(:func:`scaled_kernel`) and hmmlearn's kernels otherwise; ``tests/test_hmm_engine.py``
checks the two agree.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ..fast import numba_module

#: hmmlearn's underflow limit of a scaled forward step's sum (``_hmmc.cpp``, 0.3.3).
MIN_SUM = 1e-300


class ForwardBackward(NamedTuple):
    """Result of :func:`forward_backward_scaled`.

    Attributes
    ----------
    log_prob : float
        Sum over the sequences of log p(sequence), nats.
    posteriors : array, shape (n_samples, n_states)
        gamma_t(k) = p(state k at t | its sequence); a row of zeros where the forward and
        backward variables are both zero (hmmlearn's ``normalize``). Empty when not asked for.
    xi_sum : array, shape (n_states, n_states)
        Sum over the sequences and t of xi_t(i, j) = p(i at t, j at t + 1 | sequence).
        Zeros when not asked for.
    """

    log_prob: float
    posteriors: np.ndarray
    xi_sum: np.ndarray


def _forward_one(startprob: np.ndarray, transmat: np.ndarray, frameprob: np.ndarray,
                 a: int, b: int, fwd: np.ndarray, scaling: np.ndarray) -> tuple[float, bool]:
    """Scaled forward pass of samples ``a:b`` into ``fwd`` and ``scaling``; log p, underflow."""
    K = frameprob.shape[1]
    log_prob = 0.0
    for t in range(a, b):
        if t == a:
            for j in range(K):
                fwd[t, j] = startprob[j] * frameprob[t, j]
        else:  # fwd_t(j) = sum_i fwd_{t-1}(i) a_ij p_t(j)
            for i in range(K):
                f = fwd[t - 1, i]
                for j in range(K):
                    fwd[t, j] += f * transmat[i, j]
            for j in range(K):
                fwd[t, j] *= frameprob[t, j]
        total = 0.0
        for j in range(K):
            total += fwd[t, j]
        if total < MIN_SUM:
            return log_prob, True
        scale = 1.0 / total
        scaling[t] = scale
        log_prob -= np.log(scale)
        for j in range(K):
            fwd[t, j] *= scale
    return log_prob, False


def _backward_one(trans_t: np.ndarray, frameprob: np.ndarray, a: int, b: int,
                  fwd: np.ndarray, scaling: np.ndarray, bwd: np.ndarray, xi: np.ndarray) -> None:
    """Scaled backward pass of samples ``a:b`` into ``bwd``, its xi (without a_ij) added to ``xi``.

    bwd_t(i) = sum_j a_ij p_{t+1}(j) bwd_{t+1}(j), and xi_t(i, j) = fwd_t(i) a_ij p_{t+1}(j)
    bwd_{t+1}(j) for the scaled variables; ``trans_t`` is the transposed transition matrix.
    """
    K = frameprob.shape[1]
    weighted = np.empty(K)
    for i in range(K):
        bwd[b - 1, i] = scaling[b - 1]
    for t in range(b - 2, a - 1, -1):
        for j in range(K):
            weighted[j] = frameprob[t + 1, j] * bwd[t + 1, j]
        for j in range(K):
            w = weighted[j]
            for i in range(K):
                bwd[t, i] += trans_t[j, i] * w
        for i in range(K):
            bwd[t, i] *= scaling[t]
            f = fwd[t, i]
            for j in range(K):
                xi[i, j] += f * weighted[j]


def _posteriors_one(fwd: np.ndarray, bwd: np.ndarray, a: int, b: int, post: np.ndarray) -> None:
    """gamma_t = fwd_t bwd_t normalised, samples ``a:b``; a zero row stays zero (hmmlearn's)."""
    K = fwd.shape[1]
    for t in range(a, b):
        total = 0.0
        for k in range(K):
            post[t, k] = fwd[t, k] * bwd[t, k]
            total += post[t, k]
        if total == 0.0:
            total = 1.0
        for k in range(K):
            post[t, k] /= total


def _forward_backward(startprob: np.ndarray, transmat: np.ndarray, frameprob: np.ndarray,
                      starts: np.ndarray, ends: np.ndarray, backward: bool
                      ) -> tuple[float, np.ndarray, np.ndarray, bool]:
    """Scaled forward(-backward) of each sequence ``frameprob[starts[s]:ends[s]]``.

    Returns the log-likelihood, the posteriors (shape (0, K) without ``backward``), the
    expected transitions and False, or True in the last place where a step's sum underflowed
    (hmmlearn raises there; the compiled code cannot raise a message of its own). Every inner
    loop runs along a contiguous row (a multiply-add of two rows, which the compiler
    vectorises), so the sums add the same terms as hmmlearn's in another order.
    """
    T, K = frameprob.shape
    log_prob = 0.0
    fwd = np.zeros((T, K))
    scaling = np.zeros(T)
    post = np.zeros((T if backward else 0, K))
    bwd = np.zeros((T if backward else 0, K))
    xi = np.zeros((K, K))
    trans_t = np.ascontiguousarray(transmat.T)
    for s in range(len(starts)):
        one, underflow = _forward_one(startprob, transmat, frameprob, starts[s], ends[s], fwd,
                                      scaling)
        if underflow:
            return 0.0, post, xi, True
        log_prob += one
        if backward:
            _backward_one(trans_t, frameprob, starts[s], ends[s], fwd, scaling, bwd, xi)
            _posteriors_one(fwd, bwd, starts[s], ends[s], post)
    if backward:
        xi *= transmat
    return log_prob, post, xi, False


@functools.cache
def scaled_kernel() -> Callable[..., tuple[float, np.ndarray, np.ndarray, bool]] | None:
    """Compile :func:`_forward_backward` (Numba, cached on disk), or None without Numba.

    ``OC_IMITATION_NUMBA=0`` disables it (:mod:`oc_imitation.fast`).
    """
    numba = numba_module()
    if numba is None:
        return None
    from numba.extending import register_jitable
    for inner in (_forward_one, _backward_one, _posteriors_one):
        register_jitable(inner)
    kernel: Callable[..., tuple[float, np.ndarray, np.ndarray, bool]] = numba.njit(
        cache=True, nogil=True)(_forward_backward)
    return kernel


def forward_backward_scaled(startprob: np.ndarray, transmat: np.ndarray, frameprob: np.ndarray,
                            ends: np.ndarray, backward: bool = True,
                            kernel: Callable | None = None) -> ForwardBackward:
    """Scaled forward-backward of concatenated sequences, with gamma and the sum of xi.

    Parameters
    ----------
    startprob : array, shape (K,)
    transmat : array, shape (K, K)
    frameprob : array, shape (n_samples, K)
        p(x_t | state k) of every sequence, stacked (hmmlearn's scaled lattice).
    ends : array of int, shape (n_sequences,)
        Where each sequence ends in ``frameprob`` (exclusive); the last is ``n_samples``.
    backward : bool
        Also the backward pass, the posteriors and the expected transitions.
    kernel : callable, optional
        :func:`scaled_kernel`'s; default: the plain Python of the same source (slow, the
        reference of the tests).

    Raises
    ------
    ValueError
        Where a forward step underflows (hmmlearn's message): use the log implementation.
    """
    ends = np.asarray(ends, dtype=np.int64)
    starts = np.concatenate([np.zeros(1, dtype=np.int64), ends[:-1]])
    run = _forward_backward if kernel is None else kernel
    log_prob, post, xi, underflow = run(np.ascontiguousarray(startprob, dtype=float),
                                        np.ascontiguousarray(transmat, dtype=float),
                                        np.ascontiguousarray(frameprob, dtype=float),
                                        starts, ends, backward)
    if underflow:
        raise ValueError("forward pass failed with underflow; consider using "
                         "implementation='log' instead")
    return ForwardBackward(float(log_prob), post, xi)
