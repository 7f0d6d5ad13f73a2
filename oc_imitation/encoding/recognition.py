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

The belongs decision (the thresholds these scores are held to) is :mod:`.belongs`.
"""

from __future__ import annotations

import functools
from typing import NamedTuple, cast

import numpy as np
from hmmlearn.hmm import GaussianHMM
from scipy.signal import savgol_coeffs
from scipy.special import gammaln

from ..preprocessing.floor import floor_covariances
from ..preprocessing.hmmlearn_compat import quiet_em
from ..preprocessing.scaling import Scaling
from ..preprocessing.variability import MAX_STATES, MIN_SAMPLES_PER_STATE, LeftRightHMM, uniform_segmentation
from .hmm import MIN_COVAR, N_ITER, as_gaussian_hmm, baum_welch
from .space import GestureSpace, fit_gesture_space

#: Variance the recognition HMM's components keep (None: every resolved direction).
RECOGNITION_VARIANCE: float | None = None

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
    """The left-right, full-covariance HMM recognition scores with: every path starts in the
    first state and ends in the last
    (:class:`~oc_imitation.preprocessing.variability.LeftRightHMM`); parameters as in
    :func:`.hmm.as_gaussian_hmm`."""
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


def between_spread(means: np.ndarray, res: np.ndarray) -> np.ndarray:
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
    between = np.maximum(between_spread(means, res), 1.0) * res
    return Complement(kept=kept, dropped_std=within, offset_loc=means.mean(axis=0),
                      offset_scale=between * np.sqrt(1.0 + 1.0 / K),
                      offset_dof=float(max(K - 1, 1)))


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
