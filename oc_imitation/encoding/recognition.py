r"""Recognition (Sec. 2.2): which task a demonstration is, and does it belong to this one?

What the recognition HMM reads: the kept signals and their velocity
----------------------------------------------------------------------
Sec. 2.2 runs the forward algorithm of the task's fully-connected HMM. Here that HMM is one
of its own (:class:`Recognizer`) on :func:`motion_features`: each kept signal and its
velocity with respect to the phase t / T of the demonstration (rate-independent), the delta
features of HMM speech recognisers. Positions alone say where the hand is, not which way it
goes: a gesture drawn backwards, or two that cross the same places in another order, are
told apart only by the transitions. Its gesture space (:mod:`.space`) gives the velocity
block the same total variance as the positions (:func:`velocity_scale`) and keeps every
principal direction the sensors resolve. The HMM retrieval reads keeps 95 % of the variance,
enough to regenerate the gesture; the small directions are what tells two similar gestures
apart, and in an isotropic residual they were lost. The velocity is a Savitzky-Golay
derivative over 1/20 of the gesture (:func:`velocity_window`), so that sensor noise is not
amplified.

The recognition HMM: left-right, as many phases as its states can estimate
----------------------------------------------------------------------------
A gesture is an ordered sequence of phases, so the recognition HMM is the left-right HMM of
Sec. 2.1 (and of speech recognisers' word models), with full covariances
(:func:`fit_recognizer`): every path starts in the first state, moves only to the same or
the next state, and ends in the last
(:class:`~oc_imitation.preprocessing.variability.LeftRightHMM`), from the uniform time
segmentation, with the EM budget of the retrieval HMM (:mod:`.hmm`). A fully
connected HMM lets a demonstration of another gesture borrow the states in any order and
stop half way; here it must pass through the whole gesture in order, and a time-warped
demonstration of the same gesture only stays longer or shorter in each state (one with
fewer samples than states cannot pass through them all: its log-likelihood is -inf, and it
belongs to no model). The states
are Sec. 2.1's phases (up to 20, two samples each in the shortest demonstration), fewer when
the data cannot estimate them: a state's full covariance over the L resolved directions has
L (L + 3) / 2 free parameters, and each state must have at least that many independent
samples. Samples inside one velocity window share its derivative, so a demonstration of N
samples gives N / w independent ones (w = :func:`velocity_window`). Fewer phases, not fewer
directions: the directions are what tell similar gestures apart (on 6 signals of 6
demonstrations of ~100 samples, 20 states could afford 6 of the 12 directions, and a
look-alike was accepted). BIC's count (Eq. 3) still chooses the HMM retrieval reads; it
counts every sample as an independent draw. Measured on LASA (leave one demonstration out,
210 trials, ``scripts/recognition_bench.py``): fully connected with BIC's 7-13 states, top-1
207, true accept 206, false accept 44 of 6090; left-right with these 7 states, 209, 204 and
35. With few demonstrations of many signals (the paper's tasks: 5 of 26-46 features) the
count falls to one state, a single Gaussian of the motion features: that is all 5
demonstrations can estimate over every direction.

Score: the log-likelihood of the demonstration in signal units
------------------------------------------------------------------
The forward algorithm (hmmlearn's ``score``) gives the HMM's log p(z_1 .. z_N) of the latent
coordinates :math:`z_t` (:class:`~oc_imitation.encoding.space.GestureSpace` of the motion
features). Each model has its own principal components, ranges and kept signals, so that
number alone is a density in a space of the model's own: models could not be compared.
:func:`log_likelihood` completes it into a density of everything the demonstration records,
in the signals' own units (velocities: signal units per phase), the same variables for
every model that reads these signals. With :math:`\bar x` the demonstration's mean and
:math:`c_t = x_t - \bar x`:

.. math::
    \log p(X) = \log p_{\mathrm{HMM}}(z_{1..N})
      + (N - 1)\,J
      + \sum_t \log \mathcal N(e_t;\, 0,\, s^2 I_{D-L})
      + \sum_{i \notin \mathrm{kept}} \Bigl[-\tfrac{N-1}{2} \log(2\pi v_i)
                                     - \sum_t \frac{c_{t,i}^2}{2 v_i}\Bigr]
      + \sum_i \log t_{K-1}\bigl(\bar x_i;\, m_i,\, q_i\bigr),

* :math:`J` = :meth:`~oc_imitation.encoding.space.GestureSpace.log_jacobian`: the change of
  variables from the motion features (range-scaled) to the whitened components;
* :math:`e_t`: the features' part off the L principal components, isotropic with the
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
every model alike, and as much per velocity on the N - 1 free samples).

Every variance is floored at the signal's resolution squared (below it the sensor cannot
tell values apart). :meth:`~oc_imitation.model.TaskModel.score` divides by N: nats per sample,
comparable across lengths, and the argmax over models of the same signals is the
maximum-likelihood task whatever their number of components, states or kept signals.

Belongs: two thresholds, the shape's from held-out demonstrations, the offset's from its law
---------------------------------------------------------------------------------------------
The score is two statistics of different scales: log p(X) = log p(shape | offset) +
log p(offset), where the offset (the Student-t term, where the demonstration is made) is one
draw per demonstration and the shape N correlated draws. Per sample, the offset weighs 1/N: a
task whose other arm holds one posture in every demonstration would accept demonstrations
holding it anywhere (the paper's hammer-static and hammer-random tasks differ only there).
So each statistic gets its own test, at half the rejection rate :math:`\alpha` = 0.5 % each
(:data:`PREDICTION_LEVEL` = 1 - :math:`\alpha`): a new demonstration of the task is rejected
by either in at most :math:`\alpha`.

*The shape.* :func:`leave_one_out_scores` scores each training demonstration with a model
learnt on the others (components, HMM with the chosen number of states, and the densities
above: every part re-estimated), so a new demonstration of the task is compared with how
well unseen demonstrations of the task are explained, not with the over-fitted training
scores. Its per-sample shape score (the per-sample log-likelihood without the offset term)
must be at least the lower bound of a prediction interval for a new held-out value:

.. math::
    \mathrm{threshold} = \bar\ell - t_{K-1}(1 - \alpha / 2)\; \max(s_\ell,\ \sqrt{D_x / (2N)})\;
                         \sqrt{1 + 1/K},

with :math:`\ell_k = \max(\mathrm{LOO}_k,\ \operatorname{median} - 3.5 \cdot 1.4826\,
\operatorname{MAD})` and :math:`\bar\ell, s_\ell` their mean and standard deviation: if the
held-out values of the task's demonstrations are Gaussian with unknown mean and spread, a
new one falls below it in :math:`\alpha / 2` of the cases (the same posterior predictive as
the offset term above). One outlying demonstration (a modified z-score below -3.5,
:data:`OUTLIER_Z`) is clipped at that bound first, so that it cannot drag the threshold down
to let other gestures in; values that are only spread out widen the threshold as they
should. The floor is the smallest spread a log-likelihood of N samples in :math:`D_x`
dimensions can have per sample, that of independent samples (half a chi-square's variance,
over N; :math:`D_x` counts the variables scored: kept signals, their velocities, the dropped
signals). With two demonstrations (1 degree of freedom) the bound is wide: two scores say
little about a third.

*The offset.* Its law is known: the model's own posterior predictive. With
:math:`r_i = (\bar x_i - m_i) / q_i` the log-density is :math:`c - \tfrac{\nu+1}{2} \sum_i
\log(1 + r_i^2/\nu)`, :math:`\nu = K - 1`, and for a new demonstration of the task
:math:`r_i = \rho_i t_i` with :math:`t_i \sim t_\nu`, where :math:`\rho_i \le 1` is the
spread of the training means over its floored value (:func:`offset_spread_ratio`: the floor
widens the density the demonstration is scored with, not the spread the means were seen to
have). :func:`offset_distribution` integrates this law numerically (each signal's term is
binned from its exact CDF, the D terms convolved), deterministic and exact up to the grid.
The shape's kind of bound on five held-out offsets was a loose test (:math:`t_4(0.9975)` =
5.6 of their standard deviations below their mean; in the paper's tasks it let other tasks
in). The law's own :math:`\alpha / 2` quantile is
the threshold, as far into its tail as the held-out demonstrations demand: the law treats
the signals as independent, and correlated signals (one motion seen in several frames) add
their terms coherently, spreading the sum wider. Each held-out offset has its probability
:math:`p_k` under its own held-out model's law (:attr:`HeldOutScores.offset_p`, uniform if
the law is right) and :math:`z_k = \Phi^{-1}(p_k)`. The m values below the law's median
(:math:`z_k < 0`) say how far its lower tail reaches: under the law their squares sum to a
:math:`\chi^2_m`, and the spread they prove beyond it, at the same level, is the lower
confidence bound :math:`\phi = \max(1,\ \sum_{z_k < 0} z_k^2 / \chi^2_m(1 - \alpha / 2))`
(folds treated as independent; :math:`\phi = 1` when m = 0). Then

.. math::
    \mathrm{offset\ threshold} = F^{-1}\bigl(\Phi(\sqrt{\phi}\; \Phi^{-1}(\alpha / 2))\bigr),

F the law's CDF (:func:`offset_threshold`). With five demonstrations it moves the threshold
only when they contradict the law; with many the bound approaches the spread they show, but
slowly: 6 signals driven by 2 common factors, 30 demonstrations, reject 2.8 % of new ones
(the shape's kind of bound on the same held-out values: 4.4 %; nominal 0.25 %).
The argmax over models (which task it is) still compares the whole per-sample
log-likelihood.
"""

from __future__ import annotations

import functools
from typing import NamedTuple, cast

import numpy as np
from hmmlearn.hmm import GaussianHMM
from scipy.signal import savgol_coeffs
from scipy.special import gammaln
from scipy.stats import chi2, norm
from scipy.stats import t as student_t

from ..preprocessing.hmmlearn_compat import quiet_em
from ..preprocessing.scaling import Scaling
from ..preprocessing.floor import floor_covariances
from ..preprocessing.variability import (MAX_STATES, MIN_SAMPLES_PER_STATE, LeftRightHMM,
                                         uniform_segmentation)
from .hmm import MIN_COVAR, N_ITER, as_gaussian_hmm, baum_welch
from .space import GestureSpace, fit_gesture_space

#: One-sided level of the prediction bound on a new demonstration's score (the lower end
#: of a two-sided 99 % prediction interval).
PREDICTION_LEVEL = 0.995
#: Held-out scores more than this many robust standard deviations below their median are
#: outliers (the modified z-score rule of Iglewicz & Hoaglin) and are clipped there.
OUTLIER_Z = 3.5
#: Variance the recognition HMM's components keep (None: every resolved direction).
RECOGNITION_VARIANCE: float | None = None
#: MAD -> standard deviation of a Gaussian.
_MAD_TO_SIGMA = 1.4826


@functools.lru_cache(maxsize=64)
def _savgol_matrices(w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Savitzky-Golay first-derivative weights (quadratic, window w, unit spacing): the
    centred ones, and those of the first and last w // 2 samples, which SciPy's
    ``mode="interp"`` takes from the polynomial fitted to the first and last window."""
    order = min(2, w - 1)
    half = w // 2
    centre = savgol_coeffs(w, order, deriv=1, use="dot")
    head = np.stack([savgol_coeffs(w, order, deriv=1, pos=i, use="dot") for i in range(half)])
    tail = np.stack([savgol_coeffs(w, order, deriv=1, pos=w - half + i, use="dot")
                     for i in range(half)])
    return centre, head, tail


def _savgol_derivative(X: np.ndarray, w: int) -> np.ndarray:
    """``scipy.signal.savgol_filter(X, w, 2, deriv=1, axis=0, mode="interp")``, the same
    numbers from cached weights (the filter refits the edge polynomials on every call, 4 times
    the cost of the rest, and recognition differentiates every demonstration for every model)."""
    centre, head, tail = _savgol_matrices(w)
    half = w // 2
    out = np.empty_like(X)
    windows = np.lib.stride_tricks.sliding_window_view(X, w, axis=0)  # (N - w + 1, D, w)
    out[half:len(X) - half] = windows @ centre
    out[:half] = head @ X[:w]
    out[len(X) - half:] = tail @ X[-w:]
    return out


def velocity_window(n_samples: int) -> int:
    """Samples (odd, >= 3) of the Savitzky-Golay window :func:`motion_features` takes each
    velocity over: 1/20 of the demonstration."""
    return max(3, 2 * (n_samples // (2 * MAX_STATES)) + 1)


def motion_features(X: np.ndarray) -> np.ndarray:
    """Each sample's signals and their velocity, the features recognition scores.

    The velocity is the derivative with respect to the phase s = t / T in [0, 1] of the
    demonstration: centred finite differences (``numpy.gradient``) times the N - 1 sampling
    intervals, in the signals' own units. Per phase rather than per sample or per second, so
    that it does not vanish at high sampling rates and a slower demonstration of the same
    shape has the same velocities; the same range as the signal then bounds it up to a
    small factor. A fixed map of the demonstration, the same for every model, so that
    densities of it compare across models as densities of the signals do.

    Parameters
    ----------
    X : array, shape (n_samples, n_signals)

    Returns
    -------
    array, shape (n_samples, 2 n_signals)
    """
    X = np.asarray(X, dtype=float)
    N = len(X)
    if N < 3:
        return np.hstack([X, np.zeros_like(X)])
    # One recognition state spans 1/20 of the gesture (Sec. 2.1's 20 phases): a quadratic fit
    # over that window averages sensor noise out of the derivative without blurring any
    # phase the HMM tells apart.
    w = velocity_window(N)
    V = _savgol_derivative(X, w) * (N - 1)
    return np.hstack([X, V])


class Recognizer(NamedTuple):
    """The left-right HMM recognition scores, on the gesture space of
    :func:`motion_features` (kept signals and their velocity).

    Attributes
    ----------
    hmm : LeftRightHMM
        :func:`recognition_hmm`: full covariances, scored with the end-state constraint.
    space : GestureSpace
        Over ``2 n_kept`` features: the kept signals, then their velocities.
    """

    hmm: GaussianHMM
    space: GestureSpace


def velocity_scale(motion: list[np.ndarray], ranges: np.ndarray) -> float:
    """How much more the velocities vary than the signals, range units: the unit the
    velocity block is measured in before the principal components are taken.

    Positions and velocities per phase are in different units (signal, signal per phase);
    a joint PCA would let that unit decide which block the components keep. On LASA a
    velocity per phase varies some 6 times more than its position, so the components that
    explain 95 % of the variance were nearly all velocity and the shape itself went to the
    isotropic residual. Dividing each velocity by its range times this factor gives both
    blocks the same total variance, so each keeps its own principal directions.

    Parameters
    ----------
    motion : list of array, shape (n_k, 2 n_kept)
        :func:`motion_features` of each demonstration.
    ranges : array, shape (n_kept,)

    Returns
    -------
    float
        sqrt(total velocity variance / total signal variance), both centred per
        demonstration and range-scaled; 1 when either is 0 (constant demonstrations).
    """
    D = len(ranges)
    C = np.concatenate([m - m.mean(axis=0) for m in motion])
    v_pos = float(np.mean(np.sum((C[:, :D] / ranges) ** 2, axis=1)))
    v_vel = float(np.mean(np.sum((C[:, D:] / ranges) ** 2, axis=1)))
    if not (v_pos > 0 and v_vel > 0 and np.isfinite(v_pos) and np.isfinite(v_vel)):
        return 1.0
    return float(np.sqrt(v_vel / v_pos))


def estimable_components(samples_per_state: float) -> int:
    """Most latent dimensions L whose full-covariance Gaussian a state can estimate: no more
    free parameters, L (L + 3) / 2 (mean and covariance), than the samples it explains on
    average (at least 1).

    Parameters
    ----------
    samples_per_state : float
        Training samples over states, T / K.
    """
    L = int(np.floor((np.sqrt(9.0 + 8.0 * max(samples_per_state, 0.0)) - 3.0) / 2.0))
    return max(L, 1)


def recognition_hmm(startprob: np.ndarray, transmat: np.ndarray, means: np.ndarray,
                    covars: np.ndarray) -> LeftRightHMM:
    """The left-right, full-covariance HMM recognition scores with (log implementation, which
    never underflows on a far-off demonstration): every path starts in the first state and
    ends in the last (:class:`~oc_imitation.preprocessing.variability.LeftRightHMM`).

    Parameters
    ----------
    startprob : array, shape (K,)
    transmat : array, shape (K, K)
    means : array, shape (K, D)
    covars : array, shape (K, D, D)
    """
    return cast(LeftRightHMM, as_gaussian_hmm(startprob, transmat, means, covars, LeftRightHMM))


def _fit_left_right(Z: np.ndarray, lengths: list[int], n_states: int,
                    n_iter: int) -> LeftRightHMM:
    """Baum-Welch of a left-right full-covariance HMM from the uniform time segmentation,
    as Sec. 2.1's (start in state 0, self and next transitions, end in the last state)."""
    labels = uniform_segmentation(lengths, n_states)
    means = np.stack([Z[labels == k].mean(axis=0) for k in range(n_states)])
    covars = floor_covariances(np.stack([np.atleast_2d(np.cov(Z[labels == k].T, bias=True))
                                         for k in range(n_states)]), "full", MIN_COVAR)
    stay = max(0.0, 1.0 - n_states / float(np.mean(lengths)))  # mean stay = N / K samples
    transmat = np.diag(np.full(n_states, stay)) + np.diag(np.full(n_states - 1, 1.0 - stay), 1)
    transmat[-1, -1] = 1.0
    startprob = np.zeros(n_states)
    startprob[0] = 1.0
    # "s" is not re-estimated (every path starts in state 0); Baum-Welch never turns a zero
    # transition non-zero, so the model stays left-right.
    return cast(LeftRightHMM, baum_welch(LeftRightHMM, Z, lengths,
                                         (startprob, transmat, means, covars), "tmc", n_iter))


def fit_recognizer(demos: list[np.ndarray], ranges: np.ndarray, resolutions: np.ndarray,
                   n_states: int, n_iter: int = N_ITER) -> Recognizer:
    """Gesture space and left-right HMM (``n_states``, capped by the data) of the kept
    signals' motion.

    Parameters
    ----------
    demos : list of array, shape (n_k, n_kept)
        The kept signals of each demonstration, signal units.
    ranges, resolutions : array, shape (n_kept,)
        The signals'. A velocity's are its signal's times :func:`velocity_scale` (the
        same ratio of resolution to range: a difference of two samples is resolved as
        finely as a sample).
    n_states : int
        Most phases: Sec. 2.1's count
        (:func:`~oc_imitation.preprocessing.variability.left_right_states`); fewer when the
        independent samples cannot estimate that many states' full covariances over every
        resolved direction (module doc).
    n_iter : int
        Baum-Welch iterations from the uniform time segmentation.
    """
    M = [motion_features(D) for D in demos]
    lengths = [len(m) for m in M]
    c = velocity_scale(M, ranges)
    scale, res = np.r_[ranges, c * ranges], np.r_[resolutions, c * resolutions]
    space = fit_gesture_space(M, scale, res, variance_kept=RECOGNITION_VARIANCE)
    # Fewer phases rather than fewer directions: each state's full covariance must be
    # estimable over every direction the sensors resolve (estimable_components).
    L = space.projection.shape[1]
    T = sum(lengths)
    # Samples within one velocity window share its derivative: T / w of them are independent.
    independent = sum(n // velocity_window(n) for n in lengths)
    K = max(1, min(n_states, min(lengths) // MIN_SAMPLES_PER_STATE,
                   independent // (L * (L + 3) // 2)))
    if estimable_components(T / K) < L:  # too few samples even for one state
        space = fit_gesture_space(M, scale, res, variance_kept=RECOGNITION_VARIANCE,
                                  max_components=estimable_components(T / K))
    return Recognizer(_fit_left_right(space.apply(np.concatenate(M), lengths), lengths, K, n_iter),
                      space)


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


def _between_spread(means: np.ndarray, res: np.ndarray) -> np.ndarray:
    """Sample standard deviation (ddof 1) of the demonstrations' means, in resolutions;
    0 with one demonstration."""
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
    between = np.maximum(_between_spread(means, res), 1.0) * res
    return Complement(kept=kept, dropped_std=within, offset_loc=means.mean(axis=0),
                      offset_scale=between * np.sqrt(1.0 + 1.0 / K),
                      offset_dof=float(max(K - 1, 1)))


def offset_spread_ratio(demos: list[np.ndarray], resolutions: np.ndarray) -> np.ndarray:
    """rho_i: the spread of the demonstrations' means over the floored one of
    :func:`fit_complement` (1 where the floor did not bind, or with one demonstration).

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
    resolutions : array, shape (n_signals,)

    Returns
    -------
    array, shape (n_signals,)
        In [0, 1].
    """
    means = np.stack([np.asarray(D, dtype=float).mean(axis=0) for D in demos])
    if len(means) < 2:  # no spread measured: the floor is all there is
        return np.ones(means.shape[1])
    return np.minimum(_between_spread(means, np.asarray(resolutions, dtype=float)), 1.0)


def _student_t_logpdf(x: np.ndarray, loc: np.ndarray, scale: np.ndarray, dof: float) -> float:
    r = (x - loc) / scale
    return float(np.sum(gammaln((dof + 1) / 2) - gammaln(dof / 2)
                        - 0.5 * np.log(dof * np.pi) - np.log(scale)
                        - (dof + 1) / 2 * np.log1p(r ** 2 / dof)))


class LogLikelihood(NamedTuple):
    """log p(X) of one demonstration and its part log p(offset), nats.

    Attributes
    ----------
    total : float
        log p(X) = log p(shape | offset) + log p(offset) (formula in the module doc).
    offset : float
        log p(offset): the Student-t density of the demonstration's mean, one draw per
        demonstration (not per sample).
    """

    total: float
    offset: float


def offset_log_density(complement: Complement, X: np.ndarray) -> float:
    """log p(offset): the Student-t term of where the demonstration is made, nats.

    Parameters
    ----------
    X : array, shape (n_samples, n_signals)
    """
    return _student_t_logpdf(np.asarray(X, dtype=float).mean(axis=0), complement.offset_loc,
                             complement.offset_scale, complement.offset_dof)


#: Bins of each signal's term in :func:`offset_distribution`.
_OFFSET_BINS = 2048


class OffsetDistribution(NamedTuple):
    """:func:`offset_distribution`: the law of a new demonstration's
    :func:`offset_log_density`, on a grid.

    Attributes
    ----------
    log_density : array, shape (n_edges,)
        Increasing grid of log p(offset) values, nats, up to its maximum.
    cdf : array, shape (n_edges,)
        P(log p(offset) <= log_density), increasing from 0 to 1 (the mass beyond the grid,
        ``tail`` a signal, sits in its lowest bin), summed from the low tail so that small
        probabilities keep their precision.
    """

    log_density: np.ndarray
    cdf: np.ndarray


def offset_distribution(complement: Complement, spread_ratio: np.ndarray,
                        tail: float = 1e-9) -> OffsetDistribution:
    r"""The law of :func:`offset_log_density` of a new demonstration of the task, under the
    posterior predictive of the training demonstrations' means (module doc, "Belongs").

    With :math:`r_i = (\bar x_i - m_i) / q_i`, the log-density is
    :math:`c - \tfrac{\nu + 1}{2} \sum_i u_i`, :math:`u_i = \log(1 + r_i^2 / \nu)`, and for
    a new demonstration :math:`r_i = \rho_i t_i`, :math:`t_i \sim t_\nu` independent,
    :math:`\rho_i` = ``spread_ratio``: :math:`P(u_i \le c) = 2 F_\nu(\sqrt{\nu (e^c - 1)}
    / \rho_i) - 1` exactly. Each term's law is binned and the D terms convolved (FFT), a
    deterministic numerical integration.

    Parameters
    ----------
    complement : Complement
    spread_ratio : array, shape (n_signals,)
        :func:`offset_spread_ratio`; 0 for a signal that is the same in every
        demonstration (its term is then always 0; if every one is, all count as 1).
    tail : float
        Mass per signal left beyond the grid.
    """
    nu = float(complement.offset_dof)
    q = np.asarray(complement.offset_scale, dtype=float)
    rho = np.asarray(spread_ratio, dtype=float)
    const = float(np.sum(gammaln((nu + 1) / 2) - gammaln(nu / 2)
                         - 0.5 * np.log(nu * np.pi) - np.log(q)))
    if not np.any(rho > 0):  # no spread measured (every mean the same): only the floor
        rho = np.ones_like(rho)
    rho = rho[rho > 0]  # a signal the same in every demonstration adds 0
    top = float(np.log1p((rho.max() * student_t.isf(tail / (2 * rho.size), nu)) ** 2 / nu))
    h = top / (_OFFSET_BINS - 1)
    edges = (np.arange(_OFFSET_BINS + 1) - 0.5) * h  # bin j holds u in [(j - 1/2) h, (j + 1/2) h)
    edges[0] = 0.0
    n = rho.size * _OFFSET_BINS
    nfft = 1 << int(np.ceil(np.log2(n)))
    spectrum = np.ones(nfft // 2 + 1, dtype=complex)
    # Signals of the same ratio (every unfloored one: 1) share one term's law.
    for r, count in zip(*np.unique(rho, return_counts=True)):
        cdf = 2.0 * student_t.cdf(np.sqrt(nu * np.expm1(edges)) / r, nu) - 1.0
        pmf = np.diff(cdf)
        pmf[-1] += 1.0 - cdf[-1]
        spectrum *= np.fft.rfft(pmf, nfft) ** count
    pmf = np.clip(np.fft.irfft(spectrum, nfft)[:n], 0.0, None)
    beyond = np.cumsum(pmf[::-1])[::-1]  # P(sum of u in bin j or above)
    # P(sum of u >= the upper edge (j + 1/2) h of bin j) = mass of the bins above j.
    u = np.r_[0.0, (np.arange(n) + 0.5) * h]
    sf = np.r_[beyond[0], beyond[1:], 0.0] / beyond[0]
    return OffsetDistribution((const - (nu + 1) / 2 * u)[::-1], sf[::-1])


def offset_cdf(distribution: OffsetDistribution, value: float) -> float:
    """P(log p(offset) <= value) for a new demonstration of the task (linear between the
    grid's values)."""
    return float(np.interp(value, distribution.log_density, distribution.cdf,
                           left=0.0, right=1.0))


def offset_quantile(distribution: OffsetDistribution, probability: float) -> float:
    """The value a new demonstration's log p(offset) falls below with ``probability``."""
    x, F = distribution.log_density, distribution.cdf
    # F rises from 0 at the grid's lowest value; its last point at 0 starts the inverse.
    first = max(int(np.searchsorted(F, 0.0, side="right")) - 1, 0)
    return float(np.interp(probability, F[first:], x[first:]))


def log_likelihood(recognizer: Recognizer, complement: Complement,
                   X: np.ndarray) -> LogLikelihood:
    """log p(X) of one demonstration in signal units, nats (formula in the module doc), and
    its offset part.

    Parameters
    ----------
    X : array, shape (n_samples, n_signals)
        Every signal of the demonstration, in the model's column order.
    """
    X = np.asarray(X, dtype=float)
    kept = complement.kept
    Mk = motion_features(X[:, kept])
    space = recognizer.space
    with quiet_em():
        total = recognizer.hmm.score(space.apply(Mk))
    dof = X.shape[0] - 1  # free samples of a centred demonstration, per signal
    total += dof * space.log_jacobian() + space.residual_log_pdf(Mk).sum()
    if not kept.all():
        sd = complement.dropped_std
        r = (X[:, ~kept] - X[:, ~kept].mean(axis=0)) / sd
        total += float(-np.sum((0.5 * np.log(2 * np.pi) + np.log(sd)) * dof)
                       - 0.5 * np.sum(r ** 2))
    offset = offset_log_density(complement, X)
    return LogLikelihood(float(total + offset), offset)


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


class HeldOutScores(NamedTuple):
    """:func:`leave_one_out_scores`: each training demonstration under a model of the others.

    Attributes
    ----------
    score : array, shape (K,)
        Per-sample log p(X), nats per sample.
    shape : array, shape (K,)
        Per-sample log p(shape | offset): ``score`` without the offset term, nats per sample.
    offset : array, shape (K,)
        log p(offset), nats (not divided by N).
    offset_p : array, shape (K,)
        P(log p(offset) <= ``offset``) under the held-out model's own predictive
        (:func:`offset_cdf`): uniform on (0, 1) if the predictive is right.
    """

    score: np.ndarray
    shape: np.ndarray
    offset: np.ndarray
    offset_p: np.ndarray


def leave_one_out_scores(demos: list[np.ndarray], kept: np.ndarray, ranges: np.ndarray,
                         resolutions: np.ndarray, n_states: int) -> HeldOutScores:
    """:func:`log_likelihood` of each demonstration under a model of the others.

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
    HeldOutScores
    """
    kept = np.asarray(kept, dtype=bool)
    scores, offsets, offset_p = [], [], []
    for k in range(len(demos)):
        rest = [d for j, d in enumerate(demos) if j != k]
        rest_kept = [d[:, kept] for d in rest]
        recognizer = fit_recognizer(rest_kept, ranges[kept], resolutions[kept], n_states)
        complement = fit_complement(rest, kept, resolutions)
        ll = log_likelihood(recognizer, complement, demos[k])
        scores.append(ll.total / demos[k].shape[0])
        offsets.append(ll.offset)
        law = offset_distribution(complement, offset_spread_ratio(rest, resolutions))
        offset_p.append(offset_cdf(law, ll.offset))
    score, offset = np.array(scores), np.array(offsets)
    return HeldOutScores(score, score - offset / np.array([len(d) for d in demos]), offset,
                         np.array(offset_p))


def belongs_threshold(loo_scores: np.ndarray, n_dims: int, n_samples: float,
                      level: float = PREDICTION_LEVEL) -> float:
    """Lower prediction bound of a held-out score (formula in the module docstring).

    Parameters
    ----------
    loo_scores : array, shape (K,)
        :func:`leave_one_out_scores`.
    n_dims : int
        D_x, the variables the score is a density of (the kept signals, their velocities
        and the dropped signals).
    n_samples : float
        N, the demonstrations' mean number of samples (1 for the offset's log-density, a
        single draw of ``n_dims`` signals).
    level : float
        One-sided level of the bound: a new held-out score falls below it with
        probability 1 - level.
    """
    finite = np.asarray(loo_scores, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return -np.inf
    median = float(np.median(finite))
    spread = _MAD_TO_SIGMA * float(np.median(np.abs(finite - median)))
    x = np.maximum(finite, median - OUTLIER_Z * spread)
    K = x.size
    floor = float(np.sqrt(n_dims / (2.0 * max(n_samples, 1.0))))
    sd = max(float(x.std(ddof=1)) if K > 1 else 0.0, floor)
    quantile = float(student_t.ppf(level, max(K - 1, 1)))
    return float(x.mean() - quantile * sd * np.sqrt(1.0 + 1.0 / K))


#: Held-out probabilities are kept this far from 0 and 1 (the grid's own precision).
_P_CLIP = 1e-9
#: Lowest tail probability the offset threshold is read at (the grid's precision).
_ALPHA_MIN = 1e-12


def offset_threshold(complement: Complement, spread_ratio: np.ndarray, held_p: np.ndarray,
                     level: float = PREDICTION_LEVEL) -> float:
    """Lowest log p(offset) of a demonstration that belongs (formula in the module doc):
    the 1 - ``level`` quantile of :func:`offset_distribution`, moved further into its tail
    by as much extra spread as the held-out demonstrations prove.

    Parameters
    ----------
    complement : Complement
        The model's, learnt on every demonstration.
    spread_ratio : array, shape (n_signals,)
        :func:`offset_spread_ratio` of the same demonstrations.
    held_p : array, shape (K,)
        :attr:`HeldOutScores.offset_p`.
    level : float
        A new demonstration of the task falls below the threshold with probability
        1 - level when the predictive is right.

    Returns
    -------
    float
        Nats.
    """
    p = np.asarray(held_p, dtype=float)
    z = norm.ppf(np.clip(p[np.isfinite(p)], _P_CLIP, 1.0 - _P_CLIP))
    # Only values below the law's median say how far its lower tail reaches; given how many
    # there are, their squares are chi-square with as many degrees of freedom.
    low = z[z < 0]
    inflation = (max(1.0, float(np.sum(low ** 2) / chi2.ppf(level, low.size)))
                 if low.size else 1.0)
    alpha = max(float(norm.cdf(np.sqrt(inflation) * norm.ppf(1.0 - level))), _ALPHA_MIN)
    law = offset_distribution(complement, spread_ratio, tail=min(1e-9, 1e-3 * alpha))
    return offset_quantile(law, alpha)
