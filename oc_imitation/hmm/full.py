"""Probabilistic encoding (Sec. 2.2): a fully-connected, full-covariance HMM chosen by BIC.

For every number of states K = 1 .. max_states (capped by the data, see
:func:`max_supported_states`), hmmlearn's Baum-Welch is run from ``n_restarts`` seeded
initialisations; each fit is scored by Eq. 3,

    BIC = -2 L + n_p log(T),   T = total number of samples (the paper's K N),

and the K of least BIC is kept. To keep learning fast, the scan over K stops once BIC has
risen for ``patience`` consecutive K past the best so far (BIC is close to convex in K on
trajectory data; ``patience=None`` scans every K). L is the log-likelihood of the data in the
signals' own units (the model itself works in the gesture space of :mod:`.space`: each
demonstration centred, in range units, on its whitened principal components).

BIC is hmmlearn's own ``bic()`` in the gesture space (by the scaled forward pass:
:meth:`~.engine.FlooredGaussianHMM.bic_scaled`), minus twice the log-Jacobian of the map
from signal units (a constant of the data, the same for every K). Its parameter count
(``BaseGaussianHMM._get_n_fit_scalars_per_param``, every parameter whatever ``params``
says) is Eq. 3's n_p for a fully-connected full-covariance HMM in D dimensions (the
gesture space's components),

    n_p = (K - 1) + K (K - 1) + K D + K D (D + 1) / 2,

start probabilities, transition rows, means and covariances, as the paper's HMM has every
one of them free (``params="stmc"``; ``tests/test_encoding.py`` checks the two agree). It
would over-count a model with fixed or structurally zero parameters, such as the left-right
HMM of Sec. 2.1 (start fixed in state 0, upper-bidiagonal transitions); that model's K is
set by the data (:func:`~oc_imitation.hmm.left_right.left_right_states`), never by
BIC.

Initialisations: restart 0 cuts every demonstration into K equal time segments (the natural
start for trajectories); the others cut at random points drawn from ``random_state``. Means
and covariances come from the segments, transitions favour the next segment but every
transition stays possible (fully connected).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
from hmmlearn.hmm import GaussianHMM

from .engine import FlooredGaussianHMM, quiet_em
from .floor import floor_covariances
from .left_right import uniform_segmentation

#: Variance floor in the whitened gesture space (a state never narrower than 1% of a signal's spread).
MIN_COVAR = 1e-4
#: EM budget per fit; trajectories converge in a few iterations from segment initialisations.
N_ITER = 10
#: EM stops when the log-likelihood gains less than this per sample.
TOL_PER_SAMPLE = 1e-4
#: Share of each transition row spread over all states at initialisation (fully connected).
_CONNECT = 0.05


class ModelSpace(Protocol):
    """The map from signal units into the space an HMM is fitted in (a scaling, a projection)."""

    def apply(self, X: np.ndarray, lengths: list[int]) -> np.ndarray:
        """Map the concatenated demonstrations ``X``, shape (n_samples, n_signals)."""
        ...

    def log_jacobian(self) -> float:
        """Log of the map's Jacobian determinant per sample (BIC in signal units)."""
        ...


class BicSelection(NamedTuple):
    """Result of :func:`select_by_bic`.

    Attributes
    ----------
    hmm : hmmlearn.hmm.GaussianHMM
        The chosen model, in the gesture space.
    n_states : int
    bic : dict of int -> float
        Candidate K -> BIC (Eq. 3).
    log_likelihood : float
        Total log-likelihood of the training data under the chosen model, signal units.
    """

    hmm: GaussianHMM
    n_states: int
    bic: dict[int, float]
    log_likelihood: float


def max_supported_states(lengths: list[int], n_features: int, max_states: int = 20) -> int:
    """Most states the data supports.

    At most ``max_states``, at least 2 samples per state in the shortest demonstration, and
    on average at least 2 (D + 1) samples per state so that a full covariance is estimable.
    """
    T = int(np.sum(lengths))
    return max(1, min(max_states, min(lengths) // 2, T // (2 * (n_features + 1))))


def _segment_labels(lengths: list[int], n_states: int, rng: np.random.Generator | None) -> np.ndarray:
    if rng is None:
        return uniform_segmentation(lengths, n_states)
    labels = []
    for n in lengths:
        cuts = np.sort(rng.choice(np.arange(1, n), size=n_states - 1, replace=False))
        labels.append(np.searchsorted(cuts, np.arange(n), side="right"))
    return np.concatenate(labels)


def fit_full_hmm(Z: np.ndarray, lengths: list[int], n_states: int,
                 rng: np.random.Generator | None = None) -> FlooredGaussianHMM:
    """One Baum-Welch fit of a fully-connected full-covariance HMM (hmmlearn).

    Parameters
    ----------
    Z : array, shape (n_samples, n_features)
        Concatenated demonstrations in the space the model works in (the gesture space).
    lengths : list of int
    n_states : int
    rng : numpy Generator, optional
        None: uniform time segmentation; else random segment cuts drawn from it.
    """
    D = Z.shape[1]
    labels = _segment_labels(lengths, n_states, rng)
    # Each segment's mean and (biased) covariance, all segments at once.
    counts = np.bincount(labels, minlength=n_states).astype(float)
    onehot = np.zeros((len(Z), n_states))
    onehot[np.arange(len(Z)), labels] = 1.0
    means = (onehot.T @ Z) / np.maximum(counts, 1.0)[:, None]
    C = Z - means[labels]
    covars = np.tensordot(onehot[:, :, None] * C[:, None, :], C, axes=(0, 0))
    covars = np.where((counts > 1)[:, None, None], covars / np.maximum(counts, 1.0)[:, None, None],
                      np.eye(D))
    stay = max(0.0, 1.0 - n_states / float(np.mean(lengths)))
    lr: np.ndarray = np.diag(np.full(n_states, stay)) + np.diag(np.full(n_states - 1, 1.0 - stay), 1)
    lr[-1, -1] = 1.0
    transmat = (1 - _CONNECT) * lr + _CONNECT / n_states
    startprob = np.full(n_states, _CONNECT / n_states)
    startprob[0] += 1 - _CONNECT
    covars = floor_covariances(covars, "full", MIN_COVAR)
    return baum_welch(FlooredGaussianHMM, Z, lengths, (startprob, transmat, means, covars),
                      "stmc")


def baum_welch(model: type[FlooredGaussianHMM], Z: np.ndarray, lengths: list[int],
               initial: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], params: str,
               n_iter: int = N_ITER) -> FlooredGaussianHMM:
    """Baum-Welch (hmmlearn) of a full-covariance ``model`` from ``initial`` parameters.

    The scaled forward-backward is ~3x faster than the log one; it can underflow on extreme
    data, where the log implementation takes over. If both fail, the initial estimate itself
    is returned. The result scores with the log implementation (:func:`as_gaussian_hmm`).

    Parameters
    ----------
    model : FlooredGaussianHMM or a subclass (the left-right one of recognition)
    Z : array, shape (n_samples, n_features)
    initial : (startprob, transmat, means, covars)
        Shapes (K,), (K, K), (K, D), (K, D, D); zeros stay zeros (Baum-Welch never turns a
        zero transition non-zero).
    params : str
        What EM re-estimates (hmmlearn's letters).
    """
    for implementation in ("scaling", "log"):
        hmm = model(n_components=len(initial[0]), covariance_type="full", min_covar=MIN_COVAR,
                    n_iter=n_iter, tol=TOL_PER_SAMPLE * len(Z), init_params="", params=params,
                    implementation=implementation)
        try:
            hmm.set_parameters(*initial)
            with quiet_em():
                hmm.fit(Z, lengths)
            if _finite(hmm) and np.allclose(hmm.transmat_.sum(axis=1), 1.0):
                return as_gaussian_hmm(hmm.startprob_, hmm.transmat_, hmm.means_, hmm.covars_,
                                       model)
        except ValueError:
            # An emptied state's covariance can blow up (~1e17) so that its floored
            # eigenvalues vanish in round-off: hmmlearn rejects it as not positive-definite.
            continue
    return as_gaussian_hmm(*initial, model)


def as_gaussian_hmm(startprob: np.ndarray, transmat: np.ndarray, means: np.ndarray,
                    covars: np.ndarray,
                    model: type[FlooredGaussianHMM] = FlooredGaussianHMM) -> FlooredGaussianHMM:
    """Build a full-covariance hmmlearn model for scoring and decoding.

    Its log implementation never underflows on a far-off demonstration.

    Parameters
    ----------
    startprob : array, shape (K,)
    transmat : array, shape (K, K)
    means : array, shape (K, D)
    covars : array, shape (K, D, D)
    model : FlooredGaussianHMM or a subclass
    """
    hmm = model(n_components=len(startprob), covariance_type="full", implementation="log")
    hmm.set_parameters(startprob, transmat, means, covars)
    return hmm


def _finite(hmm: GaussianHMM) -> bool:
    return all(np.all(np.isfinite(a)) for a in (hmm.startprob_, hmm.transmat_, hmm.means_,
                                                 hmm.covars_))


def select_by_bic(X: np.ndarray, lengths: list[int], scaling: ModelSpace,
                  max_states: int = 20, n_restarts: int = 2, random_state: int | None = None,
                  patience: int | None = 3) -> BicSelection:
    """Fit K = 1 .. max_states (capped by the data) and keep the least BIC (Eq. 3).

    Parameters
    ----------
    X : array, shape (n_samples, n_signals)
        Concatenated demonstrations of the kept signals, signal units.
    lengths : list of int
    scaling : ModelSpace
        The map into the space the model works in (the task model uses
        :class:`~oc_imitation.encoding.space.GestureSpace`).
    max_states, n_restarts : int
    random_state : int, optional
        Seed of the random segment cuts of restarts 1 .. n_restarts - 1.
    patience : int or None
        Stop after this many consecutive K without a better BIC; None: try every K.
    """
    Z = scaling.apply(X, lengths)
    T, D = Z.shape
    rng = np.random.default_rng(random_state)
    log_jac = T * scaling.log_jacobian()
    bic: dict[int, float] = {}
    best: FlooredGaussianHMM | None = None
    for K in range(1, max_supported_states(lengths, D, max_states) + 1):
        fits = []
        for r in range(n_restarts if K > 1 else 1):
            hmm = fit_full_hmm(Z, lengths, K, None if r == 0 else rng)
            if _finite(hmm):
                try:
                    with quiet_em():
                        fits.append((hmm.bic_scaled(Z, lengths) - 2.0 * log_jac, hmm))
                except ValueError:  # a covariance that floors to singular (see baum_welch)
                    continue
        if not fits:
            continue
        bic[K], hmm = min(fits, key=lambda f: f[0])  # for one K: the most likely fit
        if best is None or bic[K] < bic[best.n_components]:
            best = hmm
        elif patience is not None and K - best.n_components >= patience:
            break
    if best is None:
        raise RuntimeError("no HMM fit produced finite parameters")
    with quiet_em():
        L = best.score_scaled(Z, lengths) + log_jac
    return BicSelection(hmm=best, n_states=best.n_components, bic=bic, log_likelihood=float(L))
