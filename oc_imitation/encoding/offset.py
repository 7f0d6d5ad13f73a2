r"""Where a demonstration is made: the law of its mean, and the spread of dropped signals.

The recognition HMM (:mod:`.recognition`) reads each recording centred on its mean. This
module holds what that leaves out: each signal's mean is Student-t distributed with K - 1
degrees of freedom about the K training demonstrations' means (the posterior predictive of a
Gaussian whose mean and variance are unknown), the term
:math:`\sum_i \log t_{K-1}(\bar x_i; m_i, q_i)` of :func:`.recognition.log_likelihood`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.special import gammaln


class Complement(NamedTuple):
    """Where the demonstrations are made, and the spread of the signals the weights dropped.

    The offset is what the HMM's centred space leaves out, in signal units.

    Attributes
    ----------
    kept : array of bool, shape (n_signals,)
        The signals the weights keep (Sec. 2.1); the recognition HMM reads every signal.
    dropped_std : array, shape (n_dropped,)
        Within-demonstration standard deviation of each dropped signal (a field of the
        model file; the score reads these signals through the HMM).
    offset_loc, offset_scale : array, shape (n_signals,)
        m_i, q_i: Student-t location and scale of a demonstration's mean.
    offset_dof : float
        K - 1 degrees of freedom (1 when K = 1: a Cauchy about the one mean, at the
        resolution's scale).
    """

    kept: np.ndarray
    dropped_std: np.ndarray
    offset_loc: np.ndarray
    offset_scale: np.ndarray
    offset_dof: float


def between_spread(means: np.ndarray, res: np.ndarray) -> np.ndarray:
    """Sample standard deviation (ddof 1) of the demonstrations' means, in resolutions.

    0 with one demonstration.
    """
    if len(means) < 2:
        return np.zeros(means.shape[1])
    return ((means - means.mean(axis=0)) / res).std(axis=0, ddof=1)


def fit_complement(demos: list[np.ndarray], kept: np.ndarray,
                   resolutions: np.ndarray) -> Complement:
    """Estimate :class:`Complement` from K demonstrations.

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
        Every signal of each training demonstration, signal units.
    kept : array of bool, shape (n_signals,)
    resolutions : array, shape (n_signals,)
        Each signal's resolution (> 0), the floor of every spread.
    """
    kept = np.asarray(kept, dtype=bool)
    res = np.asarray(resolutions, dtype=float)
    means = np.stack([D.mean(axis=0) for D in demos])
    K = len(demos)
    centred = np.concatenate([D - D.mean(axis=0) for D in demos])
    # Spreads in units of the resolution: squares of signals far from unit scale would
    # under- or overflow in their own units.
    within = np.maximum((centred[:, ~kept] / res[~kept]).std(axis=0), 1.0) * res[~kept]
    between = np.maximum(between_spread(means, res), 1.0) * res
    return Complement(kept=kept, dropped_std=within, offset_loc=means.mean(axis=0),
                      offset_scale=between * np.sqrt(1.0 + 1.0 / K),
                      offset_dof=float(max(K - 1, 1)))


def student_t_logpdf(x: np.ndarray, loc: np.ndarray, scale: np.ndarray,
                      dof: float) -> np.ndarray:
    """Return the Student-t log-density summed over the last axis (the signals) of ``x``."""
    r = (x - loc) / scale
    return np.sum(gammaln((dof + 1) / 2) - gammaln(dof / 2)
                  - 0.5 * np.log(dof * np.pi) - np.log(scale)
                  - (dof + 1) / 2 * np.log1p(r ** 2 / dof), axis=-1)


def offset_log_density(complement: Complement, X: np.ndarray) -> float:
    """Log p(offset): the Student-t term of where the demonstration is made, nats.

    Parameters
    ----------
    X : array, shape (n_samples, n_signals)
    """
    return float(student_t_logpdf(np.asarray(X, dtype=float).mean(axis=0),
                                   complement.offset_loc, complement.offset_scale,
                                   complement.offset_dof))
