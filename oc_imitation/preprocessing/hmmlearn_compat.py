"""The one module that reaches into hmmlearn's private API, for the versions it was tested with.

Everything else uses hmmlearn's public API only (``fit``, ``score``, ``decode``,
``predict_proba``, ``bic`` and the ``startprob_``, ``transmat_``, ``means_``, ``covars_``
attributes). What the paper needs beyond it, and the private names it takes:

- a covariance floor after every M-step (hmmlearn applies ``min_covar`` only when it
  initialises covariances itself; its M-step can shrink a state onto a few identical samples
  and make it singular, hmmlearn #285, #365): the hook ``_do_mstep`` and the stored
  covariances ``_covars_`` (:class:`FlooredGaussianHMM`);
- an emission density of our own (the batched full-covariance Gaussian of
  :func:`~.floor.log_gaussian_full`, and the left-right end-state constraint of
  :class:`~.variability.LeftRightHMM`): the hook ``_compute_log_likelihood``, exposed to
  subclasses as the public :meth:`FlooredGaussianHMM.emission_log_likelihood`;
- hmmlearn's own validation of parameters read from a file: ``_check()``
  (:func:`check_parameters`);
- silencing the EM monitor's "not converging" log: the logger ``hmmlearn.base``
  (:func:`quiet_em`).

Those names may change in any release, so the supported range is declared here and in
``pyproject.toml`` (a test keeps them equal), and importing this module with an hmmlearn
outside it raises an :class:`ImportError` that says so.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import re
from collections.abc import Iterator

import hmmlearn
import numpy as np
from hmmlearn.hmm import GaussianHMM
from threadpoolctl import ThreadpoolController

from ..exceptions import DependencyError
from .floor import floor_covariances, gaussian_factors, log_gaussian_full

#: Oldest hmmlearn release the private names above were tested with (inclusive) ...
HMMLEARN_MIN = (0, 3, 3)
#: ... and the first release not supported (exclusive): a minor release may rename them.
HMMLEARN_BELOW = (0, 4)


def _release(version: str) -> tuple[int, ...]:
    match = re.match(r"\d+(\.\d+)*", version)
    if match is None:
        raise ImportError(f"cannot read hmmlearn's version {version!r}")
    return tuple(int(part) for part in match.group().split("."))


def supported_range() -> str:
    """The supported hmmlearn versions as a pip requirement specifier, ``">=0.3.3,<0.4"``."""
    return (f">={'.'.join(map(str, HMMLEARN_MIN))},"
            f"<{'.'.join(map(str, HMMLEARN_BELOW))}")


def check_hmmlearn_version(version: str) -> None:
    """Raise :class:`~oc_imitation.exceptions.DependencyError` (an ImportError) unless
    ``version`` (a release string) is in :func:`supported_range`."""
    release = _release(version)
    if not HMMLEARN_MIN <= release < HMMLEARN_BELOW:
        raise DependencyError(f"oc-imitation needs hmmlearn {supported_range()} (it extends "
                          f"hmmlearn's EM through private hooks), found {version}: "
                          f"pip install 'hmmlearn{supported_range()}'")


check_hmmlearn_version(hmmlearn.__version__)


class FlooredGaussianHMM(GaussianHMM):
    """:class:`hmmlearn.hmm.GaussianHMM` with ``min_covar`` enforced after every M-step,
    and the full-covariance emission density of :func:`~.floor.log_gaussian_full`.

    Subclasses change the emission density by overriding :meth:`emission_log_likelihood`.
    """

    _factors: tuple | None = None

    def emission_log_likelihood(self, X: np.ndarray) -> np.ndarray:
        """log p(x_t | state k) of one sequence, the density hmmlearn's algorithms use.

        Parameters
        ----------
        X : array, shape (n_samples, n_features)

        Returns
        -------
        array, shape (n_samples, n_components)
        """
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

    def _compute_log_likelihood(self, X):
        return self.emission_log_likelihood(X)

    def _do_mstep(self, stats):
        super()._do_mstep(stats)
        if "c" in self.params:
            self._covars_ = floor_covariances(self._covars_, self.covariance_type,
                                              self.min_covar)


def check_parameters(hmm: GaussianHMM) -> None:
    """hmmlearn's own validation of a model's parameters (start probabilities and
    transition rows sum to 1, means' shape); raises ValueError."""
    hmm._check()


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
