r"""Recognition (Sec. 2.2): which task a demonstration is, and whether it belongs to one.

What the recognition HMM reads: every signal, its velocity and its acceleration
------------------------------------------------------------------------------------
Sec. 2.2 runs the forward algorithm of the task's HMM. Here that HMM is one of its own
(:class:`Recognizer`) on :func:`~.motion.motion_features` of **every** signal, the ones the weights
dropped (f < 0.1, Sec. 2.1) included: a signal that varies across the demonstrations still
says what the gesture is not. Each signal comes with its velocity and acceleration with
respect to the phase t / T of the demonstration (rate-independent), the delta and
delta-delta features of HMM speech recognisers: positions alone say where the hand is, not
which way it goes nor where it turns. Its gesture space (:mod:`.space`) gives each
derivative block the same total variance as the positions (:func:`derivative_scales`) and
keeps every principal direction the sensors resolve: the small directions are what tells
two similar gestures apart. The derivatives are Savitzky-Golay fits over half a Sec. 2.1 phase
(:func:`~.motion.velocity_window`, :func:`~.motion.acceleration_window`), so that sensor noise is not
amplified and no two phases are blurred together.

The recognition HMM: left-right, Sec. 2.1's phases, learnt dwell times
------------------------------------------------------------------------
A gesture is an ordered sequence of phases, so the recognition HMM is the left-right HMM of
Sec. 2.1 (and of speech recognisers' word models), with full covariances
(:func:`fit_recognizer`): every path starts in the first phase, moves only to the same or
the next one, and ends in the last
(:class:`~oc_imitation.hmm.left_right.LeftRightHMM`), from the uniform time
segmentation, with the EM budget of the retrieval HMM (:mod:`.hmm`). It has at most
:data:`RECOGNITION_PHASES` phases (half Sec. 2.1's 20; two samples each in the shortest
demonstration) whatever the number of signals: each phase's covariance is the posterior
mean under an inverse-Wishart prior centred on the phases' pooled covariance
(:func:`shrunk_covariances`), so a phase seen in few independent samples (those of one
velocity window share its derivative) borrows the pooled shape instead of losing phases or
directions.

Why at most ten: the count is a default found on real recordings, not derived. A fit
criterion prefers more phases (BIC and the held-out likelihood of one gesture keep improving
up to 20), but recognition compares models: a phase of a tenth of the gesture holds a
segment of it, its full covariance tying where the hand is to which way it goes there,
while a phase of a few samples holds little more than a point of the mean path. On the
recordings of ``scripts/recognition_bench.py``, GunPoint's argmax depends on the count and is
best near ten phases; BasicMotions' and LASA's barely change between 6 and 20 (on a
synthetic pair of gestures that differ by a brief dip, 20 phases do better: the count is a
trade-off, not a law). The same count for every model keeps the scores comparable: with
more phases a model explains any recording better, its own gesture's and the others' alike.

How long each phase lasts is learnt too (:mod:`.dwell`): each phase is a chain of stages
sharing its Gaussian whose negative-binomial dwell time matches the mean and variance of the
phase's durations on the training demonstrations' Viterbi paths. A geometric dwell time (one
stage) makes one sample the most likely stay; a recording that rushes through a phase the
demonstrations held, or lingers where they hurried, is then less likely. A recording
shorter than the chain's stages cannot pass through them all: its log-likelihood is -inf,
and it belongs to no model.

Modes: a gesture demonstrated in more than one way
----------------------------------------------------
A task may be demonstrated in distinct ways (reached from the left or from the right). One
left-right HMM then averages them: its phases are wide enough for both, and a recording of
either way is explained no better than a similar gesture of another task. With
``n_modes`` > 1 (:func:`fit_recognizer`), the demonstrations are grouped
(:func:`mode_labels`: Ward's clustering of the demonstrations resampled in phase) and the HMM
is a mixture of left-right HMMs, one per group, in the one gesture space of every
demonstration: :math:`p_{\mathrm{HMM}}(z) = \sum_m \pi_m\, p_m(z)`, :math:`\pi_m` the
group's share of the demonstrations. It is stored as one HMM whose parallel left-right
branches start where the start probability is :math:`\pi_m` (:func:`modes`); each branch
has its own dwell laws, and the recording ends as its branch's last phase is left
(:func:`mode_log_likelihoods`). The modes share the model's phases: each has
``n_phases // n_modes``, so that every model spends the same number of Gaussians, as above.
How many modes a model has is chosen by the held-out likelihood of its demonstrations
(:func:`~oc_imitation.encoding.belongs.held_out_modes`).

Score: the log-likelihood of the whole recording in signal units
-------------------------------------------------------------------
The forward algorithm (:func:`~.dwell.forward_log_likelihoods`) gives log p(z_1 .. z_N) of the
latent coordinates :math:`z_t` (:class:`~oc_imitation.encoding.space.GestureSpace` of the
motion features), the recording ending as the last phase is left. Each model has its own
principal components and ranges, so that number alone is a density in a space of the
model's own. :func:`log_likelihood` completes it into a density of everything the
demonstration records, in the signals' own units (derivatives: signal units per phase, per phase squared), the
same variables for every model of these signals. With :math:`\bar x` the demonstration's
mean:

.. math::
    \log p(X) = \log p_{\mathrm{HMM}}(z_{1..N})
      + (N - 1)\,J
      + \sum_t \log \mathcal N(e_t;\, 0,\, s^2 I_{D-L})
      + \sum_i \log t_{K-1}\bigl(\bar x_i;\, m_i,\, q_i\bigr),

* :math:`J` = :meth:`~oc_imitation.encoding.space.GestureSpace.log_jacobian`: the change of
  variables from the motion features (range-scaled) to the whitened components;
* :math:`e_t`: the features' part off the L principal components, isotropic with the
  mean variance :math:`s^2` of the D - L directions left out (probabilistic PCA,
  :meth:`~oc_imitation.encoding.space.GestureSpace.residual_log_pdf`);
* where the demonstration is made: each signal's mean is Student-t distributed with K - 1
  degrees of freedom, location :math:`m_i` and scale :math:`q_i^2 = (1 + 1/K)\,S_i^2`, the
  posterior predictive of a Gaussian whose mean and variance are unknown, given the K
  training demonstrations' means (sample variance :math:`S_i^2`). Where the demonstrator
  varied the context on purpose (a displaced pan) the spread is wide and costs little.

The centred samples have N - 1 degrees of freedom per feature (they sum to 0), so the change
of variables counts N - 1 samples, and with the mean's own term the total changes with the
unit of a signal as a density of N samples must (recorded in mm instead of m: -log 1000 per
sample and signal, for every model alike).

Every variance is floored at the signal's resolution squared (below it the sensor cannot
tell values apart). :meth:`~oc_imitation.model.TaskModel.score` divides by N: nats per sample,
and the argmax over models of the same signals is the maximum-likelihood task whatever their
number of components, phases or stages.

The belongs decision (the thresholds these scores are held to) is :mod:`.belongs`.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import NamedTuple, cast

import numpy as np
from hmmlearn.hmm import GaussianHMM
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.linalg import block_diag

from ..hmm.dwell import DwellChain, fit_dwell, forward_log_likelihoods, viterbi_durations
from ..hmm.engine import quiet_em
from ..hmm.floor import floor_covariances, gaussian_factors, log_gaussian_full
from ..hmm.full import MIN_COVAR, N_ITER, as_gaussian_hmm, baum_welch
from ..hmm.left_right import (
    MAX_STATES,
    LeftRightHMM,
    left_right_states,
    uniform_segmentation,
)
from ..preprocessing.scaling import Scaling
from ..preprocessing.timenorm import resample
from .motion import MOTION_BLOCKS, motion_features, velocity_window
from .offset import Complement, student_t_logpdf
from .space import GestureSpace, fit_gesture_space

#: Variance the recognition HMM's components keep (None: every resolved direction).
RECOGNITION_VARIANCE: float | None = None


#: Most phases of the recognition HMM (:func:`fit_recognizer`): half Sec. 2.1's count, so
#: that each phase's Gaussian over position, velocity and acceleration spans a segment of
#: the gesture (module doc, "The recognition HMM").
RECOGNITION_PHASES = MAX_STATES // 2


class Recognizer(NamedTuple):
    """The left-right HMM recognition scores, with each phase's dwell law.

    On the gesture space of :func:`~.motion.motion_features` (every signal, its velocity and
    acceleration).

    Attributes
    ----------
    hmm : LeftRightHMM
        :func:`recognition_hmm`: one Gaussian (full covariance) a phase.
    space : GestureSpace
        Over ``MOTION_BLOCKS n_signals`` features: the signals, their velocities, their
        accelerations.
    dwell : DwellChain
        How long each phase lasts (:func:`~oc_imitation.hmm.dwell.fit_dwell`).
    """

    hmm: GaussianHMM
    space: GestureSpace
    dwell: DwellChain


def derivative_scales(motion: list[np.ndarray], ranges: np.ndarray) -> np.ndarray:
    """Measure how much more the velocities and accelerations vary than the signals.

    In range units: the units the derivative blocks are measured in before the principal
    components are taken.

    Positions, velocities and accelerations per phase are in different units (signal,
    signal per phase, per phase squared); a joint PCA would let those units decide which
    block the components keep. On LASA a velocity per phase varies some 6 times more than
    its position, so the components that explain 95 % of the variance were nearly all
    velocity and the shape itself went to the isotropic residual. Dividing each derivative
    by its range times this factor gives every block the same total variance, so each keeps
    its own principal directions.

    Parameters
    ----------
    motion : list of array, shape (n_k, MOTION_BLOCKS n_signals)
        :func:`~.motion.motion_features` of each demonstration.
    ranges : array, shape (n_signals,)

    Returns
    -------
    array, shape (MOTION_BLOCKS - 1,)
        sqrt(total derivative variance / total signal variance), both centred per
        demonstration and range-scaled; 1 where either is 0 (constant demonstrations).
    """
    D = len(ranges)
    C = np.concatenate([m - m.mean(axis=0) for m in motion])
    var = [float(np.mean(np.sum((C[:, b * D:(b + 1) * D] / ranges) ** 2, axis=1)))
           for b in range(MOTION_BLOCKS)]
    ok = [v > 0 and np.isfinite(v) for v in var]
    return np.array([np.sqrt(v / var[0]) if ok[0] and ok[b + 1] else 1.0
                     for b, v in enumerate(var[1:])])


def recognition_hmm(startprob: np.ndarray, transmat: np.ndarray, means: np.ndarray,
                    covars: np.ndarray) -> LeftRightHMM:
    """Build the left-right, full-covariance HMM recognition scores with.

    Every path starts in the first state and ends in the last
    (:class:`~oc_imitation.hmm.left_right.LeftRightHMM`); parameters as in
    :func:`.hmm.as_gaussian_hmm`.
    """
    return cast(LeftRightHMM, as_gaussian_hmm(startprob, transmat, means, covars, LeftRightHMM))


def _fit_left_right(Z: np.ndarray, lengths: list[int], n_states: int,
                    n_iter: int) -> LeftRightHMM:
    """Baum-Welch of a left-right full-covariance HMM from the uniform time segmentation.

    As Sec. 2.1's: start in state 0, self and next transitions, end in the last state.
    """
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


#: Recognition reads a sample at most this many ranges from its demonstration's median
#: (:func:`bounded`).
MAX_RANGES = 100.0


def bounded(X: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    """Clip each signal of the demonstration to its median +- :data:`MAX_RANGES` ranges.

    A value a hundred times the sensor's span away is no reading (a glitch the loader
    reported and left in); clipped, it costs the score what the bound does, and the
    covariances stay finite in double precision.

    Parameters
    ----------
    X : array, shape (n_samples, n_signals)
    ranges : array, shape (n_signals,)
    """
    return np.clip(X, *_bounds(np.median(X, axis=0), ranges))


def _bounds(median: np.ndarray, ranges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the lowest and highest values :func:`bounded` keeps, each shape (n_signals,)."""
    return median - MAX_RANGES * ranges, median + MAX_RANGES * ranges


#: Pseudo-samples of the pooled covariance in each phase's covariance, per latent dimension
#: (:func:`shrunk_covariances`).
SHRINKAGE_PER_DIMENSION = 1.0


def shrunk_covariances(covars: np.ndarray, occupancy: np.ndarray, n_dims: int) -> np.ndarray:
    r"""Pull each phase's covariance towards the pooled one.

    The posterior mean under an inverse-Wishart prior centred on the pooled covariance,

    .. math::
        \hat\Sigma_k = \frac{n_k \Sigma_k + \lambda \bar\Sigma}{n_k + \lambda},
        \qquad \bar\Sigma = \frac{\sum_k n_k \Sigma_k}{\sum_k n_k},
        \qquad \lambda = L + 2,

    so that a phase seen in few independent samples still has a full covariance over every
    resolved direction (L of them), instead of fewer phases or fewer directions.

    Parameters
    ----------
    covars : array, shape (K, L, L)
        Baum-Welch's covariances.
    occupancy : array, shape (K,)
        Independent samples each phase explains (posterior mass over the velocity window).
    n_dims : int
        L.
    """
    n = np.maximum(np.asarray(occupancy, dtype=float), 0.0)
    pooled = np.einsum("k,kij->ij", n, covars) / max(float(n.sum()), 1e-12)
    lam = SHRINKAGE_PER_DIMENSION * n_dims + 2.0
    return (n[:, None, None] * covars + lam * pooled) / (n[:, None, None] + lam)


#: Fewest training demonstrations a mode of the recognition HMM is learnt from
#: (:func:`mode_labels`).
MIN_DEMOS_PER_MODE = 2
#: Fewest phases a mode has (:func:`fit_recognizer`): a mode of one phase would ignore the
#: order of the samples.
MIN_PHASES_PER_MODE = 2
#: Samples a demonstration is resampled to when the modes are clustered (:func:`mode_labels`).
MODE_SAMPLES = MAX_STATES


def mode_labels(demos: list[np.ndarray], ranges: np.ndarray, n_modes: int) -> np.ndarray:
    """Group the demonstrations into ``n_modes`` ways of making the gesture (Ward).

    Each demonstration resampled to :data:`MODE_SAMPLES` instants of its phase t / T, in
    range units, is one point; Ward's agglomerative clustering (SciPy) cuts their tree
    into ``n_modes`` groups: each merge is the one that least increases the
    within-group sum of squares, k-means' criterion, deterministic and without restarts.
    One group (every label 0) when a group would have fewer than
    :data:`MIN_DEMOS_PER_MODE` demonstrations.

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
    ranges : array, shape (n_signals,)
    n_modes : int

    Returns
    -------
    array of int, shape (n_demos,)
        Each demonstration's mode, modes numbered by their first demonstration.
    """
    K = len(demos)
    if n_modes <= 1 or K < n_modes * MIN_DEMOS_PER_MODE:
        return np.zeros(K, dtype=int)
    points = np.stack([(resample(bounded(D, ranges), MODE_SAMPLES) / ranges).ravel()
                       for D in demos])
    labels = fcluster(linkage(points, method="ward"), n_modes, criterion="maxclust") - 1
    if np.bincount(labels, minlength=n_modes).min() < MIN_DEMOS_PER_MODE:
        return np.zeros(K, dtype=int)
    _, first = np.unique(labels, return_index=True)
    order = np.argsort(np.argsort(first))  # mode of the first demonstration is 0, ...
    return order[labels]


def recognition_phases(lengths: list[int], n_states: int) -> int:
    """Phases of the recognition HMM of demonstrations of ``lengths`` samples (all modes).

    Sec. 2.1's count capped at ``n_states`` and :data:`RECOGNITION_PHASES`
    (:func:`~oc_imitation.hmm.left_right.left_right_states`).
    """
    return left_right_states(lengths, min(n_states, RECOGNITION_PHASES))


def mode_groups(demos: list[np.ndarray], ranges: np.ndarray, n_modes: int,
                n_phases: int) -> np.ndarray:
    """Return each demonstration's mode (n_demos,): :func:`mode_labels`, checked against phases.

    One group where a mode of the ``n_phases`` the modes share would have fewer than
    :data:`MIN_PHASES_PER_MODE`.
    """
    groups = mode_labels(demos, ranges, n_modes)
    if n_phases // (int(groups.max()) + 1) < MIN_PHASES_PER_MODE:
        return np.zeros_like(groups)
    return groups


def _fit_mode(Z: np.ndarray, lengths: list[int], n_states: int,
              n_iter: int) -> tuple[LeftRightHMM, DwellChain]:
    """One mode: the left-right HMM, its shrunk covariances and its phases' dwell laws."""
    hmm = _fit_left_right(Z, lengths, n_states, n_iter)
    # Samples within one velocity window share its derivative: 1 / w of them are independent.
    w = float(np.mean([velocity_window(n) for n in lengths]))
    with quiet_em():
        occupancy = hmm.predict_proba_scaled(Z, lengths).sum(axis=0) / w
    covars = floor_covariances(shrunk_covariances(hmm.covars_, occupancy, Z.shape[1]), "full",
                               MIN_COVAR)
    hmm = recognition_hmm(hmm.startprob_, hmm.transmat_, hmm.means_, covars)
    with quiet_em():
        labels = hmm.predict(Z, lengths)  # Viterbi, each demonstration ending in the last phase
    paths = np.split(labels, np.cumsum(lengths)[:-1])
    return hmm, fit_dwell(viterbi_durations(paths, n_states))


def fit_recognizer(demos: list[np.ndarray], ranges: np.ndarray, resolutions: np.ndarray,
                   n_states: int, n_iter: int = N_ITER, n_modes: int = 1) -> Recognizer:
    """Gesture space, left-right HMM and dwell laws of every signal of the demonstrations.

    With ``n_modes`` > 1, the HMM is a mixture of left-right HMMs, one per
    :func:`mode_labels` group, in one gesture space, sharing the phases: each mode has
    ``n_phases // n_modes`` of them (module doc, "Modes").

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
        Every signal of each training demonstration, signal units.
    ranges, resolutions : array, shape (n_signals,)
        The derivatives get the same, times :func:`derivative_scales`.
    n_states : int
        Most phases: Sec. 2.1's count
        (:func:`~oc_imitation.hmm.left_right.left_right_states`), at most one per
        :data:`~oc_imitation.hmm.left_right.MIN_SAMPLES_PER_STATE` samples of the
        shortest demonstration.
    n_iter : int
        Baum-Welch iterations from the uniform time segmentation.
    n_modes : int
        Ways of making the gesture to look for; one mode when a group would have too few
        demonstrations, or a mode fewer than :data:`MIN_PHASES_PER_MODE` phases.
    """
    M = [motion_features(bounded(D, ranges)) for D in demos]
    lengths = [len(m) for m in M]
    c = np.r_[1.0, derivative_scales(M, ranges)]
    scale, res = np.outer(c, ranges).ravel(), np.outer(c, resolutions).ravel()
    space = fit_gesture_space(M, scale, res, variance_kept=RECOGNITION_VARIANCE)
    K = recognition_phases(lengths, n_states)
    Z = np.split(space.apply(np.concatenate(M), lengths), np.cumsum(lengths)[:-1])
    groups = mode_groups(demos, ranges, n_modes, K)
    n_groups = int(groups.max()) + 1
    K //= n_groups  # the modes share the phases (module doc, "Modes")
    fits = []
    for g in range(n_groups):
        members = np.flatnonzero(groups == g).tolist()
        fits.append(_fit_mode(np.concatenate([Z[i] for i in members]),
                              [lengths[i] for i in members], K, n_iter))
    if len(fits) == 1:
        hmm, dwell = fits[0]
        return Recognizer(hmm, space, dwell)
    weight = np.bincount(groups) / len(groups)
    startprob = np.concatenate([w * h.startprob_ for w, (h, _) in zip(weight, fits, strict=True)])
    hmm = recognition_hmm(startprob, block_diag(*[h.transmat_ for h, _ in fits]),
                          np.concatenate([h.means_ for h, _ in fits]),
                          np.concatenate([h.covars_ for h, _ in fits]))
    return Recognizer(hmm, space, DwellChain(np.concatenate([d.stages for _, d in fits]),
                                             np.concatenate([d.stay for _, d in fits])))


class Mode(NamedTuple):
    """One left-right branch of a recognition HMM: its phases and its weight.

    Attributes
    ----------
    phases : slice
        Its phases among the HMM's states.
    log_weight : float
        log of its prior probability, the HMM's start probability of its first phase.
    """

    phases: slice
    log_weight: float


def modes(recognizer: Recognizer) -> list[Mode]:
    """Split a recognition HMM into its left-right branches.

    A branch starts at every phase with a start probability > 0 and runs to the next one.
    """
    start = recognizer.hmm.startprob_
    first = np.flatnonzero(start > 0)
    ends = np.r_[first[1:], len(start)]
    return [Mode(slice(int(a), int(b)), float(np.log(start[a])))
            for a, b in zip(first, ends, strict=True)]


def mode_log_likelihoods(log_emissions: list[np.ndarray], recognizer: Recognizer) -> np.ndarray:
    r"""Return log p_HMM(z_1..N) of each recording under the mixture of its modes, nats.

    :math:`\log \sum_m \pi_m\, p_m(z_{1..N})`, each :math:`p_m` the forward algorithm on
    its own branch (:func:`~oc_imitation.hmm.dwell.forward_log_likelihoods`).

    Parameters
    ----------
    log_emissions : list of array, shape (n_samples_r, n_phases)
        :func:`phase_log_density` of each recording under every phase of every mode.

    Returns
    -------
    array, shape (n_recordings,)
    """
    dwell = recognizer.dwell
    per_mode = [m.log_weight + forward_log_likelihoods(
        [B[:, m.phases] for B in log_emissions],
        DwellChain(dwell.stages[m.phases], dwell.stay[m.phases])) for m in modes(recognizer)]
    return np.logaddexp.reduce(np.stack(per_mode), axis=0)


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


#: Share of a recording's samples each phase expects off its Gaussian (:func:`phase_log_density`).
CONTAMINATION = 0.01
#: Variance of those samples, in multiples of the phase's covariance (10 standard deviations).
OUTLIER_VARIANCE = 100.0


def phase_log_density(Z: np.ndarray, means: np.ndarray, covars: np.ndarray) -> np.ndarray:
    r"""Log p(z_t | phase k) of every sample under every phase, nats.

    Huber's :math:`\varepsilon`-contaminated Gaussian

    .. math::
        p(z \mid k) = (1 - \varepsilon)\, \mathcal N(z;\, \mu_k,\, \Sigma_k)
                     + \varepsilon\, \mathcal N(z;\, \mu_k,\, \kappa \Sigma_k),

    :math:`\varepsilon` = :data:`CONTAMINATION`, :math:`\kappa` = :data:`OUTLIER_VARIANCE`.
    A few samples the demonstrations never showed (a glitch, a twitch of a still hand) cost
    a recording of the task log-linearly in their distance instead of quadratically, so that
    they cannot hand the argmax to a broader model of another gesture. The wide term is the
    narrow one's Mahalanobis distance over :math:`\kappa` (no second factorisation):
    :math:`\log \mathcal N_\kappa = (\log \mathcal N - c_k) / \kappa + c_k
    - \tfrac{L}{2} \log \kappa`, :math:`c_k = -\tfrac12 (L \log 2\pi + \log|\Sigma_k|)`.
    The Gaussians are :func:`~oc_imitation.hmm.floor.log_gaussian_full`, the covariances'
    factors cached: every recording a model scores needs the same.

    Parameters
    ----------
    Z : array, shape (n_samples, L)
    means : array, shape (K, L)
    covars : array, shape (K, L, L)

    Returns
    -------
    array, shape (n_samples, K)
    """
    covars = np.ascontiguousarray(covars, dtype=float)
    inv_chol, log_det = _factors(covars.tobytes(), covars.shape)
    narrow = log_gaussian_full(Z, means, inv_chol, log_det)
    L = means.shape[1]
    c = -0.5 * (L * np.log(2.0 * np.pi) + log_det)
    wide = (narrow - c) / OUTLIER_VARIANCE + c - 0.5 * L * np.log(OUTLIER_VARIANCE)
    return np.logaddexp(np.log1p(-CONTAMINATION) + narrow, np.log(CONTAMINATION) + wide)


@functools.lru_cache(maxsize=256)
def _factors(covars: bytes, shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    return gaussian_factors(np.frombuffer(covars).reshape(shape))


class Recordings(NamedTuple):
    """Recordings to score, with what every model reads of them computed once.

    :func:`recordings` builds it; :func:`log_likelihoods` reads it.

    Attributes
    ----------
    values : list of array, shape (n_r, n_signals)
        Every signal of each recording, in the models' column order.
    median : array, shape (n_recordings, n_signals)
        Each recording's median (:func:`bounded`).
    motion : list of array, shape (n_r, MOTION_BLOCKS n_signals)
        :func:`~.motion.motion_features` of each recording as recorded: a model whose
        :func:`bounded` leaves it unchanged reads these.
    """

    values: list[np.ndarray]
    median: np.ndarray
    motion: list[np.ndarray]


def recordings(values: Sequence[np.ndarray]) -> Recordings:
    """Prepare recordings for :func:`log_likelihoods` (any number of models).

    Parameters
    ----------
    values : sequence of array, shape (n_r, n_signals)
    """
    X = [np.asarray(v, dtype=float) for v in values]
    median = np.stack([np.median(v, axis=0) for v in X]) if X else np.empty((0, 0))
    return Recordings(X, median, [motion_features(v) for v in X])


def _features(prepared: Recordings, ranges: np.ndarray) -> list[np.ndarray]:
    """:func:`~.motion.motion_features` of :func:`bounded` of each recording, under ``ranges``.

    The prepared features where the bound changes no sample (its clip is the identity),
    else computed from the clipped recording.
    """
    out = []
    for X, median, M in zip(prepared.values, prepared.median, prepared.motion, strict=True):
        low, high = _bounds(median, ranges)
        inside = bool(np.all((X >= low) & (X <= high)))
        out.append(M if inside else motion_features(np.clip(X, low, high)))
    return out


def log_likelihood(recognizer: Recognizer, complement: Complement,
                   X: np.ndarray) -> LogLikelihood:
    """Log p(X) of one demonstration in signal units and its offset part, nats.

    The formula is in the module doc; :func:`log_likelihoods` of one recording.

    Parameters
    ----------
    X : array, shape (n_samples, n_signals)
        Every signal of the demonstration, in the model's column order.
    """
    return log_likelihoods(recognizer, complement, recordings([X]))[0]


def log_likelihoods(recognizer: Recognizer, complement: Complement,
                    prepared: Recordings) -> list[LogLikelihood]:
    """:func:`log_likelihood` of each of many recordings, in one pass of each stage.

    The emissions of all recordings in one product, their forward recursions in one
    (:func:`~oc_imitation.hmm.dwell.forward_log_likelihoods`), and the features shared
    with every other model of the same signals (:class:`Recordings`).

    Parameters
    ----------
    prepared : Recordings
        :func:`recordings` of every signal of each recording, in the model's column order.
    """
    if not prepared.values:
        return []
    space, hmm = recognizer.space, recognizer.hmm
    n_signals = prepared.values[0].shape[1]
    M = _features(prepared, space.scale[:n_signals])
    lengths = [len(m) for m in M]
    cuts = np.cumsum(lengths)[:-1]
    features = np.concatenate(M)
    B = phase_log_density(space.apply(features, lengths), hmm.means_, hmm.covars_)
    totals = mode_log_likelihoods(np.split(B, cuts), recognizer)
    residual = np.split(space.residual_log_pdf(features, lengths), cuts)
    jacobian = space.log_jacobian()
    offsets = student_t_logpdf(np.stack([X.mean(axis=0) for X in prepared.values]),
                                complement.offset_loc, complement.offset_scale,
                                complement.offset_dof)
    # The centred samples have N - 1 degrees of freedom per feature (module doc).
    return [LogLikelihood(float(total + ((n - 1) * jacobian + e.sum()) + offset), float(offset))
            for total, n, e, offset in zip(totals, lengths, residual, offsets, strict=True)]


def per_sample_log_likelihood(hmm: GaussianHMM, scaling: Scaling | GestureSpace,
                              X: np.ndarray) -> float:
    """Return the HMM's own forward log-likelihood per sample, of the kept signals only.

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
