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
  :class:`~.left_right.LeftRightHMM`): the hook ``_compute_log_likelihood``, exposed to
  subclasses as the public :meth:`FlooredGaussianHMM.emission_log_likelihood`;
- EM and scoring over all sequences at once (learning a gesture is some 70 fits of a few
  hundred samples a sequence, where hmmlearn's per-sequence NumPy calls cost more than its
  C forward-backward): the hooks ``_do_estep``, ``_score_log`` and ``_score_scaling``,
  built from the same parts as hmmlearn's own (its C kernels ``_hmmc.forward_*``,
  ``_hmmc.backward_*`` and ``_hmmc.compute_log_xi_sum``, ``_initialize_sufficient_statistics``,
  ``_estep_begin``, ``_compute_posteriors_*``, ``_needs_sufficient_statistics_for_*``), and
  the full-covariance M-step of all states at once (``BaseHMM._do_mstep`` for the
  transitions); with Numba, the scaled recursions, posteriors and expected transitions of
  all sequences in one compiled call (:mod:`~.scaled`) instead of hmmlearn's kernels; a
  test checks they give hmmlearn's own EM, iteration for iteration;
- scoring, posteriors and BIC by the scaled forward pass (several times faster than the
  log one hmmlearn's ``score`` of a log-implementation model runs), the log pass where it
  underflows: :meth:`FlooredGaussianHMM.score_scaled`, ``predict_proba_scaled``,
  ``bic_scaled`` (hmmlearn's parameter count ``_get_n_fit_scalars_per_param``);
- covariances set without hmmlearn's per-state validation, the same checks batched
  (:meth:`FlooredGaussianHMM.set_parameters`, ``_covars_``);
- hmmlearn's own validation of parameters read from a file: ``_check()``
  (:func:`check_parameters`);
- silencing the EM monitor's "not converging" log: the logger ``hmmlearn.base``
  (:func:`quiet_em`, which also runs BLAS single-threaded, :func:`single_threaded`).

Those names may change in any release, so the supported range is declared here and in
``pyproject.toml`` (a test keeps them equal), and importing this module with an hmmlearn
outside it raises an :class:`ImportError` that says so.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import re
import threading
from collections.abc import Iterator
from typing import Any

import hmmlearn
import numpy as np
from hmmlearn import _hmmc
from hmmlearn.base import BaseHMM
from hmmlearn.hmm import GaussianHMM
from threadpoolctl import ThreadpoolController

from ..exceptions import DependencyError
from .floor import floor_covariances, gaussian_factors, log_gaussian_full
from .scaled import forward_backward_scaled, scaled_kernel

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
    """Return the supported hmmlearn versions as a pip requirement specifier, ``">=0.3.3,<0.4"``."""
    return (f">={'.'.join(map(str, HMMLEARN_MIN))},"
            f"<{'.'.join(map(str, HMMLEARN_BELOW))}")


def check_hmmlearn_version(version: str) -> None:
    """Refuse an hmmlearn ``version`` (a release string) outside :func:`supported_range`.

    Raises :class:`~oc_imitation.exceptions.DependencyError` (an ImportError).
    """
    release = _release(version)
    if not HMMLEARN_MIN <= release < HMMLEARN_BELOW:
        raise DependencyError(f"oc-imitation needs hmmlearn {supported_range()} (it extends "
                          f"hmmlearn's EM through private hooks), found {version}: "
                          f"pip install 'hmmlearn{supported_range()}'")


check_hmmlearn_version(hmmlearn.__version__)


def _sequence_ends(X: np.ndarray, lengths: Any) -> tuple[list[int], np.ndarray]:
    """Return the sequences' lengths (one sequence if None) and where each ends in ``X``."""
    lengths = [len(X)] if lengths is None else [int(n) for n in lengths]
    ends = np.cumsum(lengths)
    if ends[-1] != len(X):  # hmmlearn's own message
        raise ValueError(f"lengths array {lengths} doesn't sum to {len(X)} samples")
    return lengths, ends


class FlooredGaussianHMM(GaussianHMM):
    """A :class:`hmmlearn.hmm.GaussianHMM` with ``min_covar`` enforced after every M-step.

    Its emission density is the full-covariance one of :func:`~.floor.log_gaussian_full`.

    Subclasses change the emission density by overriding :meth:`emission_log_likelihood`.
    """

    _factors: tuple | None = None

    def emission_log_likelihood(self, X: np.ndarray,
                                lengths: list[int] | None = None) -> np.ndarray:
        """Return log p(x_t | state k), the density hmmlearn's algorithms use.

        Parameters
        ----------
        X : array, shape (n_samples, n_features)
            One sequence, or several concatenated (the E-step computes all at once).
        lengths : list of int, optional
            The sequences' lengths (None: one sequence). A subclass whose density depends
            on where a sample is in its sequence reads them; the Gaussian does not.

        Returns
        -------
        array, shape (n_samples, n_components)
        """
        if self.covariance_type != "full":
            return super()._compute_log_likelihood(X)
        # The factors are reused while the parameters are the same arrays (Viterbi decoding
        # calls this once per sequence); holding them keeps their ids unique.
        cached = self._factors
        if cached is None or cached[0] is not self.means_ or cached[1] is not self._covars_:
            try:
                cached = (self.means_, self._covars_,
                          *gaussian_factors(self._covars_, compiled=True))
            except np.linalg.LinAlgError:
                raise ValueError("'covars' must be symmetric, positive-definite") from None
            self._factors = cached
        return log_gaussian_full(X, self.means_, cached[2], cached[3], compiled=True)

    def _compute_log_likelihood(self, X: np.ndarray) -> np.ndarray:
        return self.emission_log_likelihood(X)

    def _do_estep(self, X: np.ndarray, lengths: Any) -> Any:
        # hmmlearn's E-step (BaseHMM._do_estep, 0.3.3) with its per-sequence NumPy work done
        # once for all sequences: the emissions, the posteriors' normalisation, the expected
        # transitions and the Gaussian sufficient statistics. Per sequence there remain
        # hmmlearn's own C forward and backward passes. For a gesture's few hundred samples
        # a sequence the per-call overhead was most of the E-step's time.
        lengths, ends = _sequence_ends(X, lengths)
        starts = ends - lengths
        scaling = self.implementation == "scaling"
        lattice = self._frame_lattice(X, lengths, scaling)
        stats = self._initialize_sufficient_statistics()
        self._estep_begin()
        stats["nobs"] += len(lengths)
        kernel = scaled_kernel() if scaling else None
        if kernel is not None:  # the recursions, gamma and xi of all sequences in one call
            curr_logprob, posteriors, xi_sum = forward_backward_scaled(
                self.startprob_, self.transmat_, lattice, ends, True, kernel)
            if "t" in self.params:
                stats["trans"] += xi_sum
        else:
            curr_logprob, fwd, bwd = self._forward_backward(lattice, starts, ends, scaling,
                                                            True)
            if "t" in self.params:
                stats["trans"] += self._expected_transitions(lattice, fwd, bwd, starts, ends,
                                                             scaling)
            posteriors = (self._compute_posteriors_scaling if scaling
                          else self._compute_posteriors_log)(fwd, bwd)
        if "s" in self.params:
            stats["start"] += posteriors[starts].sum(axis=0)
        if self._needs_sufficient_statistics_for_mean():
            stats["post"] += posteriors.sum(axis=0)
            stats["obs"] += posteriors.T @ X
        if self._needs_sufficient_statistics_for_covars():
            if self.covariance_type in ("spherical", "diag"):
                stats["obs**2"] += posteriors.T @ X ** 2
            else:  # sum_t gamma_t(k) x_t x_t^T for every state: one (K, T) x (T, D D)
                # product with the samples' outer products, not a (T, K, D) temporary
                D = X.shape[1]
                outer = (X[:, :, None] * X[:, None, :]).reshape(len(X), D * D)
                stats["obs*obs.T"] += (posteriors.T @ outer).reshape(-1, D, D)
        return stats, curr_logprob

    def _forward_backward(self, lattice: np.ndarray, starts: np.ndarray, ends: np.ndarray,
                          scaling: bool, backward: bool
                          ) -> tuple[float, np.ndarray, np.ndarray]:
        """Run hmmlearn's forward (and backward) pass of each sequence.

        The lattices of all sequences, stacked like ``lattice``, and the total log-likelihood.
        """
        fwd_all, bwd_all = np.empty_like(lattice), np.empty_like(lattice)
        startprob, transmat = self.startprob_, self.transmat_
        log_prob = 0.0
        for a, b in zip(starts, ends, strict=True):
            frame = lattice[a:b]
            if scaling:
                logprob, fwd_all[a:b], factors = _hmmc.forward_scaling(startprob, transmat,
                                                                       frame)
                if backward:
                    bwd_all[a:b] = _hmmc.backward_scaling(startprob, transmat, frame, factors)
            else:
                logprob, fwd_all[a:b] = _hmmc.forward_log(startprob, transmat, frame)
                if backward:
                    bwd_all[a:b] = _hmmc.backward_log(startprob, transmat, frame)
            log_prob += logprob
        return log_prob, fwd_all, bwd_all

    def _expected_transitions(self, lattice: np.ndarray, fwd: np.ndarray, bwd: np.ndarray,
                              starts: np.ndarray, ends: np.ndarray, scaling: bool) -> np.ndarray:
        """Return the sum over sequences and t of xi_t(i, j), hmmlearn's ``compute_*_xi_sum``."""
        transmat = self.transmat_
        if not scaling:
            xi = np.zeros_like(transmat)
            for a, b in zip(starts, ends, strict=True):
                if b - a > 1:  # a sequence of one sample has no transition
                    with np.errstate(under="ignore"):
                        xi += np.exp(_hmmc.compute_log_xi_sum(fwd[a:b], transmat, bwd[a:b],
                                                              lattice[a:b]))
            return xi
        # Scaled lattices: xi_t(i, j) = fwd_t(i) a_ij p_{t+1}(j) bwd_{t+1}(j), the sum of
        # hmmlearn's kernel as one matrix product over every t of every sequence; a
        # sequence's last sample has no successor in it, so its row is left out.
        left = fwd[:-1].copy()
        left[ends[:-1] - 1] = 0.0
        return transmat * (left.T @ (lattice[1:] * bwd[1:]))

    def score_scaled(self, X: np.ndarray, lengths: list[int] | None = None) -> float:
        """Return hmmlearn's ``score`` (log-likelihood, nats) by the scaled forward pass.

        The scaled pass is several times faster than the log one; where it underflows (a
        sample no state explains), the log pass gives the number.

        Parameters
        ----------
        X : array, shape (n_samples, n_features)
        lengths : list of int, optional
        """
        return float(self._scaled_or_log(X, lengths, posteriors=False)[0])

    def predict_proba_scaled(self, X: np.ndarray,
                             lengths: list[int] | None = None) -> np.ndarray:
        """Return hmmlearn's ``predict_proba`` (state posteriors) by the scaled forward-backward.

        As :meth:`score_scaled`: the log pass where the scaled one underflows.

        Returns
        -------
        array, shape (n_samples, n_components)
        """
        return self._scaled_or_log(X, lengths, posteriors=True)[1]

    def bic_scaled(self, X: np.ndarray, lengths: list[int] | None = None) -> float:
        """Return hmmlearn's ``bic`` (its parameter count) with :meth:`score_scaled`."""
        n_params = sum(self._get_n_fit_scalars_per_param().values())
        return -2.0 * self.score_scaled(X, lengths) + n_params * float(np.log(len(X)))

    def _scaled_or_log(self, X: np.ndarray, lengths: list[int] | None,
                       posteriors: bool) -> Any:
        X = np.asarray(X, dtype=float)
        try:
            return self._score_batched(X, lengths, posteriors, scaling=True)
        except ValueError:  # hmmlearn's "forward pass failed with underflow"
            return self._score_batched(X, lengths, posteriors, scaling=False)

    def _score_log(self, X: np.ndarray, lengths: Any = None, *,
                   compute_posteriors: bool) -> Any:
        return self._score_batched(X, lengths, compute_posteriors, scaling=False)

    def _score_scaling(self, X: np.ndarray, lengths: Any = None, *,
                       compute_posteriors: bool) -> Any:
        return self._score_batched(X, lengths, compute_posteriors, scaling=True)

    def _score_batched(self, X: np.ndarray, lengths: Any, compute_posteriors: bool,
                       scaling: bool) -> Any:
        # hmmlearn's scoring (BaseHMM._score_log / _score_scaling, 0.3.3), the emissions and
        # the posteriors' normalisation once for all sequences, as in the E-step.
        lengths, ends = _sequence_ends(X, lengths)
        lattice = self._frame_lattice(X, lengths, scaling)
        kernel = scaled_kernel() if scaling else None
        if kernel is not None:
            fb = forward_backward_scaled(self.startprob_, self.transmat_, lattice, ends,
                                         compute_posteriors, kernel)
            return fb.log_prob, (fb.posteriors if compute_posteriors
                                 else np.empty((0, self.n_components)))
        log_prob, fwd, bwd = self._forward_backward(lattice, ends - lengths, ends, scaling,
                                                    compute_posteriors)
        if not compute_posteriors:
            return log_prob, np.empty((0, self.n_components))
        return log_prob, (self._compute_posteriors_scaling if scaling
                          else self._compute_posteriors_log)(fwd, bwd)

    def _frame_lattice(self, X: np.ndarray, lengths: list[int], scaling: bool) -> np.ndarray:
        """Emission log-likelihoods of all sequences, C-ordered as hmmlearn's kernels read rows.

        Their exponential for hmmlearn's scaled forward-backward.
        """
        lattice = np.ascontiguousarray(self.emission_log_likelihood(X, lengths))
        if scaling:
            with np.errstate(under="ignore"):  # exp(-large) = 0 is fine, as in hmmlearn
                lattice = np.exp(lattice)
        return lattice

    def set_parameters(self, startprob: np.ndarray, transmat: np.ndarray, means: np.ndarray,
                       covars: np.ndarray) -> None:
        """Set ``startprob_``, ``transmat_``, ``means_``, ``covars_`` (and ``n_features``).

        For full covariances, hmmlearn's own checks of ``covars_`` (shape, symmetric,
        positive-definite: the same ValueError) done for all states in one batched
        eigen-decomposition; hmmlearn's setter decomposes one state at a time, and that was
        a tenth of learning a gesture (a model is set up several times a fit).

        Parameters
        ----------
        startprob : array, shape (n_components,)
        transmat : array, shape (n_components, n_components)
        means : array, shape (n_components, n_features)
        covars : array, shape (n_components, n_features, n_features) for "full", else
            as hmmlearn's ``covars_`` setter takes them.
        """
        self.startprob_, self.transmat_, self.means_ = startprob, transmat, means
        self.n_features = np.shape(means)[1]
        if self.covariance_type != "full":
            self.covars_ = covars
            return
        covars = np.array(covars, dtype=float, copy=True)
        if covars.ndim != 3 or covars.shape[1] != covars.shape[2]:
            raise ValueError("'full' covars must have shape (n_components, n_dim, n_dim)")
        # np.isclose's test (rtol 1e-5, atol 1e-8) without its handling of infinities: a
        # non-finite covariance is refused below whatever this says
        transposed = np.swapaxes(covars, 1, 2)
        with np.errstate(invalid="ignore"):
            symmetric = (np.abs(covars - transposed) <= 1e-8 + 1e-5 * np.abs(transposed)
                         ).all(axis=(1, 2))
        finite = np.isfinite(covars).all(axis=(1, 2))
        positive = np.zeros(len(covars), dtype=bool)
        if finite.any():
            positive[finite] = np.linalg.eigvalsh(covars[finite]).min(axis=1) > 0
        bad = np.flatnonzero(~(symmetric & positive))
        if bad.size:
            raise ValueError(f"component {bad[0]} of 'full' covars must be symmetric, "
                             "positive-definite")
        self._covars_ = covars

    def _do_mstep(self, stats: dict) -> None:
        if self.covariance_type == "full":
            self._full_mstep(stats)
        else:
            super()._do_mstep(stats)
        if "c" in self.params:
            self._covars_ = floor_covariances(self._covars_, self.covariance_type,
                                              self.min_covar)

    def _full_mstep(self, stats: dict) -> None:
        # hmmlearn's M-step for full covariances (GaussianHMM._do_mstep, 0.3.3, with its
        # priors means_prior, means_weight, covars_prior, covars_weight), every state at
        # once instead of a loop of outer products per state.
        BaseHMM._do_mstep(self, stats)  # start probabilities and transitions
        post = stats["post"]
        means_weight = self.means_weight
        if "m" in self.params:
            self.means_ = ((means_weight * self.means_prior + stats["obs"])
                           / (means_weight + post[:, None]))
        if "c" in self.params:
            means = self.means_
            meandiff = means - self.means_prior
            obsmean = stats["obs"][:, :, None] * means[:, None, :]
            c_n = (means_weight * meandiff[:, :, None] * meandiff[:, None, :]
                   + stats["obs*obs.T"] - obsmean - np.swapaxes(obsmean, 1, 2)
                   + means[:, :, None] * means[:, None, :] * post[:, None, None])
            cvweight = max(self.covars_weight - self.n_features, 0)
            self._covars_ = (self.covars_prior + c_n) / (cvweight + post[:, None, None])


def check_parameters(hmm: GaussianHMM) -> None:
    """Run hmmlearn's own validation of a model's parameters; raise ValueError.

    The start probabilities and transition rows sum to 1, the means have their shape.
    """
    hmm._check()


@functools.cache
def _blas() -> ThreadpoolController:
    # Found once: scanning the loaded libraries took 1.6 ms, on every one of the ~70 fits
    # of learning one task.
    return ThreadpoolController()


#: Threads of this process inside :func:`single_threaded` (its nested calls set nothing).
_SINGLE = threading.local()


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """Run BLAS and LAPACK single-threaded (threadpoolctl; the previous limit is restored).

    The matrices of learning and scoring a gesture are tiny (a few dozen signals, a few
    hundred samples); a multi-threaded BLAS spends longer starting and synchronising its
    threads than computing, and on a busy machine far longer: learning the fondue took
    1.9 s with OpenBLAS's 2 threads on 2 shared cores, 0.27 s with one. Inside another
    ``single_threaded`` of the same thread it changes nothing (the outer one restores).
    """
    if getattr(_SINGLE, "depth", 0):
        _SINGLE.depth += 1
        try:
            yield
        finally:
            _SINGLE.depth -= 1
        return
    with _blas().limit(limits=1, user_api="blas"):
        _SINGLE.depth = 1
        try:
            yield
        finally:
            _SINGLE.depth = 0


class _ErrorsOnly(logging.Filter):
    """Pass the records of ERROR and above."""

    def filter(self, record: logging.LogRecord) -> bool:
        """Whether ``record`` is an error."""
        return record.levelno >= logging.ERROR


@contextlib.contextmanager
def quiet_em() -> Iterator[None]:
    """Run hmmlearn fits single-threaded (:func:`single_threaded`) and without its "not converging" log.

    With a covariance prior and floor, and with as few as 2 iterations (Sec. 2.1), the
    likelihood hmmlearn monitors may dip slightly; that is expected here, not a fault. The
    logger keeps its level (setting one clears every logger's cache); a filter of this
    context's own drops its records below ERROR.
    """
    log = logging.getLogger("hmmlearn.base")
    errors_only = _ErrorsOnly()  # this context's own: a nested one removes only its own
    log.addFilter(errors_only)
    try:
        with single_threaded():
            yield
    finally:
        log.removeFilter(errors_only)
