"""The left-right HMM of Sec. 2.1: every demonstration aligned over all the states, in order.

Its states are the phases along which :mod:`oc_imitation.preprocessing.variability` measures
each signal's spread (Eq. 2). A path starts in the first state and ends in the last
(:class:`LeftRightHMM`, an end-state constraint in EM and in Viterbi). Without it a path may
stop in an early state and leave the rest of its samples to a few wide states. Its number of
states is set by the data (:func:`left_right_states`), never by BIC: Eq. 3's parameter count
would over-count its fixed start and structurally zero transitions.
"""

from __future__ import annotations

import numpy as np

from .engine import FlooredGaussianHMM, quiet_em

#: Up to 20 states (Sec. 2.1) ...
MAX_STATES = 20
#: ... but never fewer than this many samples per state in the shortest demonstration.
MIN_SAMPLES_PER_STATE = 2
#: Variance floor in standardised units during EM (keeps states non-singular).
EM_MIN_COVAR = 1e-4


class LeftRightHMM(FlooredGaussianHMM):
    """A left-right :class:`FlooredGaussianHMM` whose every sequence ends in its last state.

    The constraint is an end-of-sequence observation that only the last state emits: the
    emission log-likelihood of the other states at a sequence's final sample is -inf (at the
    end of each of the concatenated sequences ``lengths`` says), so the same constraint holds in
    Baum-Welch (forward-backward), in scoring and in Viterbi decoding, with hmmlearn's own
    algorithms. With a start in state 0 and an upper-bidiagonal transition matrix, every path
    then visits every state in order; a sequence needs at least ``n_components`` samples.
    """

    def emission_log_likelihood(self, X: np.ndarray,
                                lengths: list[int] | None = None) -> np.ndarray:
        """Return the base density, -inf but for the last state at each sequence's end."""
        log_prob = super().emission_log_likelihood(X, lengths)
        ends = np.cumsum(lengths if lengths is not None else [len(X)]) - 1
        log_prob[ends, :-1] = -np.inf
        return log_prob


def left_right_states(lengths: list[int], max_states: int = MAX_STATES) -> int:
    """States the data supports: at most ``max_states``, at least 2 samples a state a demo."""
    return max(1, min(max_states, min(lengths) // MIN_SAMPLES_PER_STATE))


def uniform_segmentation(lengths: list[int], n_states: int) -> np.ndarray:
    """State of each sample when every demo is cut into ``n_states`` equal time segments.

    Returns
    -------
    array of int, shape (sum(lengths),)
    """
    return np.concatenate([np.arange(n) * n_states // n for n in lengths])


def left_right_hmm(Z: np.ndarray, lengths: list[int], n_states: int,
                    n_iter: int) -> LeftRightHMM:
    """Left-right diagonal HMM initialised from the uniform segmentation, then EM."""
    labels = uniform_segmentation(lengths, n_states)
    means = np.stack([Z[labels == k].mean(axis=0) for k in range(n_states)])
    covars = np.stack([Z[labels == k].var(axis=0) for k in range(n_states)]) + EM_MIN_COVAR
    stay = 1.0 - n_states / np.mean(lengths)  # expected segment length = mean length / states
    transmat = np.diag(np.full(n_states, stay)) + np.diag(np.full(n_states - 1, 1 - stay), 1)
    transmat[-1, -1] = 1.0
    startprob = np.zeros(n_states)
    startprob[0] = 1.0
    # init_params="" keeps this initialisation; "s" is not re-estimated so the model starts
    # in state 0; Baum-Welch never turns a zero transition non-zero, so it stays left-right.
    hmm = LeftRightHMM(n_components=n_states, covariance_type="diag",
                       min_covar=EM_MIN_COVAR, n_iter=n_iter, tol=0.0,
                       init_params="", params="tmc")
    hmm.startprob_, hmm.transmat_, hmm.means_, hmm.covars_ = startprob, transmat, means, covars
    initial = (transmat.copy(), means.copy(), covars.copy())
    if n_iter > 0:
        with quiet_em():
            hmm.fit(Z, lengths)
    if not all(np.all(np.isfinite(a)) for a in (hmm.transmat_, hmm.means_, hmm.covars_)) \
            or not np.allclose(hmm.transmat_.sum(axis=1), 1.0):
        # A state left with no posterior mass makes hmmlearn divide 0 by 0; the
        # segmentation estimate is then the honest answer.
        hmm.transmat_, hmm.means_, hmm.covars_ = initial
    return hmm
