"""A GaussianHMM whose covariances never fall below a floor, at any EM step.

hmmlearn applies ``min_covar`` only when it initialises covariances itself; its M-step can
still shrink a state onto a few identical samples and make it singular (hmmlearn #285, #365).
This subclass re-applies the floor after every M-step, which is all the paper needs on top of
hmmlearn's Baum-Welch.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator

import numpy as np
from hmmlearn.hmm import GaussianHMM
from threadpoolctl import threadpool_limits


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


class FlooredGaussianHMM(GaussianHMM):
    """:class:`hmmlearn.hmm.GaussianHMM` with ``min_covar`` enforced after every M-step."""

    def _do_mstep(self, stats):
        super()._do_mstep(stats)
        if "c" in self.params:
            self._covars_ = floor_covariances(self._covars_, self.covariance_type,
                                              self.min_covar)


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
        with threadpool_limits(limits=1, user_api="blas"):
            yield
    finally:
        log.setLevel(level)
