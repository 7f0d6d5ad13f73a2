r"""Recognition (Sec. 2.2): which task a demonstration is, and does it belong to this one?

Score: the log-likelihood of the demonstration in signal units
------------------------------------------------------------------
The forward algorithm (hmmlearn's ``score``) gives the HMM's log p(z_1 .. z_N) of the latent
coordinates :math:`z_t` (:class:`~oc_imitation.encoding.space.GestureSpace`). Each model has
its own principal components, ranges and kept signals, so that number alone is a density in
a space of the model's own: models could not be compared. :func:`log_likelihood` completes it
into a density of everything the demonstration records, in the signals' own units, the same
variables for every model that reads these signals. With :math:`\bar x` the demonstration's
mean and :math:`c_t = x_t - \bar x`:

.. math::
    \log p(X) = \log p_{\mathrm{HMM}}(z_{1..N})
      + (N - 1)\,J
      + \sum_t \log \mathcal N(e_t;\, 0,\, s^2 I_{D-L})
      + \sum_{i \notin \mathrm{kept}} \Bigl[-\tfrac{N-1}{2} \log(2\pi v_i)
                                     - \sum_t \frac{c_{t,i}^2}{2 v_i}\Bigr]
      + \sum_i \log t_{K-1}\bigl(\bar x_i;\, m_i,\, q_i\bigr),

* :math:`J` = :meth:`~oc_imitation.encoding.space.GestureSpace.log_jacobian`: the change of
  variables from the kept signals (range-scaled) to the whitened components;
* :math:`e_t`: the kept signals' part off the L principal components, isotropic with the
  mean variance :math:`s^2` of the D - L directions left out (probabilistic PCA,
  :meth:`~oc_imitation.encoding.space.GestureSpace.residual_log_pdf`);
* the signals dropped by f < 0.1 (Sec. 2.1): independent Gaussians about the
  demonstration's mean, :math:`v_i` their within-demonstration variance in training;
* where the demonstration is made: each signal's mean is Student-t distributed with K - 1
  degrees of freedom, location :math:`m_i` and scale :math:`q_i^2 = (1 + 1/K)\,S_i^2`, the
  posterior predictive of a Gaussian whose mean and variance are unknown, given the K
  training demonstrations' means (sample variance :math:`S_i^2`). Where the demonstrator
  varied the context on purpose (a displaced pan) the spread is wide and costs little.

The centred samples have N - 1 degrees of freedom per signal (they sum to 0), so the change
of variables and the dropped signals' normalisation count N - 1 samples: for independent
Gaussian samples that is their exact density on that subspace, up to a constant common to
every model, and with the mean's own term the total changes with the unit of a signal as a
density of N samples must (recorded in mm instead of m: -log 1000 per sample and signal, for
every model alike).

Every variance is floored at the signal's resolution squared (below it the sensor cannot
tell values apart). :meth:`~oc_imitation.model.TaskModel.score` divides by N: nats per sample,
comparable across lengths, and the argmax over models of the same signals is the
maximum-likelihood task whatever their number of components, states or kept signals.

Belongs: a threshold calibrated on held-out demonstrations
-----------------------------------------------------------
:func:`leave_one_out_scores` scores each training demonstration with a model learnt on the
others (components, HMM with the chosen number of states, and the densities above: every
part re-estimated), so a new demonstration of the task is compared with how well unseen
demonstrations of the task are explained, not with the over-fitted training scores. A
demonstration belongs if its per-sample log-likelihood is at least

.. math::
    \mathrm{threshold} = \operatorname{median}_k \mathrm{LOO}_k - k_{\mathrm{out}}\,
    \max\bigl(1.4826\,\operatorname{MAD}_k \mathrm{LOO}_k,\ \sqrt{D_x / 2}\bigr),

:data:`OUTLIER_SIGMAS` robust standard deviations below the median: the usual outlier rule,
with the median and the median absolute deviation so that one outlying demonstration moves
the threshold by little. The floor is the spread of a per-sample log-likelihood in
:math:`D_x` dimensions (the signals scored) when the samples of a demonstration are not
independent: one Gaussian sample's log-density varies by :math:`D_x/2` (half a chi-square's
variance), and a mean over perfectly correlated samples varies as much. Five to seven
held-out scores often happen to lie closer together than that.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from hmmlearn.hmm import GaussianHMM
from scipy.special import gammaln

from ..preprocessing.hmmlearn_compat import quiet_em
from ..preprocessing.scaling import Scaling
from .hmm import fit_full_hmm
from .space import GestureSpace, fit_gesture_space

#: Robust standard deviations below the median held-out score at which a demonstration
#: stops belonging (the 3-sigma outlier rule).
OUTLIER_SIGMAS = 3.0
#: MAD -> standard deviation of a Gaussian.
_MAD_TO_SIGMA = 1.4826


class Complement(NamedTuple):
    """The densities of what the HMM does not encode (see module doc), signal units.

    Attributes
    ----------
    kept : array of bool, shape (n_signals,)
        The signals the HMM encodes (through the gesture space).
    dropped_std : array, shape (n_dropped,)
        sqrt(v_i): within-demonstration standard deviation of each dropped signal (kept as
        a deviation: squares of signals near 1e-300 underflow).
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
    spread = ((means - means.mean(axis=0)) / res).std(axis=0, ddof=1) if K > 1 else 0.0
    between = np.maximum(spread, 1.0) * res
    return Complement(kept=kept, dropped_std=within, offset_loc=means.mean(axis=0),
                      offset_scale=between * np.sqrt(1.0 + 1.0 / K),
                      offset_dof=float(max(K - 1, 1)))


def _student_t_logpdf(x: np.ndarray, loc: np.ndarray, scale: np.ndarray, dof: float) -> float:
    r = (x - loc) / scale
    return float(np.sum(gammaln((dof + 1) / 2) - gammaln(dof / 2)
                        - 0.5 * np.log(dof * np.pi) - np.log(scale)
                        - (dof + 1) / 2 * np.log1p(r ** 2 / dof)))


def log_likelihood(hmm: GaussianHMM, space: GestureSpace, complement: Complement,
                   X: np.ndarray) -> float:
    """log p(X) of one demonstration in signal units, nats (formula in the module doc).

    Parameters
    ----------
    X : array, shape (n_samples, n_signals)
        Every signal of the demonstration, in the model's column order.
    """
    X = np.asarray(X, dtype=float)
    kept = complement.kept
    Xk = X[:, kept]
    with quiet_em():
        total = hmm.score(space.apply(Xk))
    dof = X.shape[0] - 1  # free samples of a centred demonstration, per signal
    total += dof * space.log_jacobian() + space.residual_log_pdf(Xk).sum()
    if not kept.all():
        sd = complement.dropped_std
        r = (X[:, ~kept] - X[:, ~kept].mean(axis=0)) / sd
        total += float(-np.sum((0.5 * np.log(2 * np.pi) + np.log(sd)) * dof)
                       - 0.5 * np.sum(r ** 2))
    total += _student_t_logpdf(X.mean(axis=0), complement.offset_loc, complement.offset_scale,
                               complement.offset_dof)
    return float(total)


def per_sample_log_likelihood(hmm: GaussianHMM, scaling: Scaling | GestureSpace,
                              X: np.ndarray) -> float:
    """The HMM's own forward log-likelihood per sample, of the kept signals only.

    Comparable between demonstrations under one model (retrieval picks its reference
    demonstration with it), not between models: see :func:`log_likelihood` for that.

    Parameters
    ----------
    X : array, shape (n_samples, n_features)
        The demonstration's kept signals.
    """
    with quiet_em():
        total = hmm.score(scaling.apply(X))
    return float(total / X.shape[0] + scaling.log_jacobian())


def leave_one_out_scores(demos: list[np.ndarray], kept: np.ndarray, ranges: np.ndarray,
                         resolutions: np.ndarray, n_states: int) -> np.ndarray:
    """Per-sample :func:`log_likelihood` of each demonstration under a model of the others.

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
        Every signal of each training demonstration, signal units.
    kept : array of bool, shape (n_signals,)
    ranges, resolutions : array, shape (n_signals,)
    n_states : int
        States of the model chosen on all demonstrations (capped by the data left).

    Returns
    -------
    array, shape (K,)
    """
    kept = np.asarray(kept, dtype=bool)
    scores = []
    for k in range(len(demos)):
        rest = [d for j, d in enumerate(demos) if j != k]
        rest_kept = [d[:, kept] for d in rest]
        lengths = [d.shape[0] for d in rest]
        space = fit_gesture_space(rest_kept, ranges[kept], resolutions[kept])
        K = max(1, min(n_states, min(lengths) // 2))
        hmm = fit_full_hmm(space.apply(np.concatenate(rest_kept), lengths), lengths, K)
        complement = fit_complement(rest, kept, resolutions)
        scores.append(log_likelihood(hmm, space, complement, demos[k]) / demos[k].shape[0])
    return np.array(scores)


def belongs_threshold(loo_scores: np.ndarray, n_signals: int) -> float:
    """Threshold on the per-sample log-likelihood (formula in the module docstring).

    Parameters
    ----------
    loo_scores : array, shape (K,)
        :func:`leave_one_out_scores`.
    n_signals : int
        D_x, the signals the score is a density of.
    """
    finite = loo_scores[np.isfinite(loo_scores)]
    if finite.size == 0:
        return -np.inf
    median = float(np.median(finite))
    spread = _MAD_TO_SIGMA * float(np.median(np.abs(finite - median)))
    return median - OUTLIER_SIGMAS * max(spread, float(np.sqrt(n_signals / 2.0)))
