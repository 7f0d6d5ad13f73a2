r"""Time-varying weights W(t): the task constraints phase by phase (the paper's Sec. 5).

"Because the relative importance of each task constraint is computed over the whole
demonstration, it blurs out changes [...] These changes could, easily, be determined, by
looking at the variability of each state of the HMM separately." This module does that.

**Phases.** The task is cut into as many phases as the left-right HMM of Sec. 2.1 has states
(:func:`~oc_imitation.hmm.left_right.left_right_states`, 20), on the reference
demonstration (the one the left-right HMM explains best), in equal parts of its time;
every other demonstration is aligned to the reference by dynamic time warping
(dtaidistance, on the standardised signals of Sec. 2.1) and each of its samples gets the phase
of the reference samples it is matched to (:func:`aligned_phases`). The left-right HMM's own
Viterbi paths are not used for this: with holds (the hand resting on a pad) its states are
ambiguous: one demonstration may put its whole rest on a pad in one state while the others
cross that state in a sample of their approach, and a phase would then mix rest and motion.

**Per-phase variability.** Within phase k, the spread :math:`\sigma_{k,i}` of signal i across
the demonstrations (:func:`phase_spread`): the motion every demonstration makes during the
phase is removed, the sensor's own noise (estimated from the data,
:func:`~oc_imitation.preprocessing.noise.noise_variance`) is not counted as the gesture's,
and the demonstrations far from the tightest majority of them are left out
(:func:`majority_inliers`), so that one or two demonstrations of five that did not reach a pad
do not free a constraint the three others keep. The transfer function f of
Fig. 6 turns it into a per-phase weight,

    w_{k,i} = f(\sigma_{k,i}),

and W(t) is retrieved as the trajectories are (Sec. 2.2, Fig. 9) but on the phases: one
key-point per phase, at its mid-time on the reference, valued w_{k,i}, PCHIP in between
(:func:`phase_keypoints`). Interpolating W(t) through the few states BIC gives the
fully-connected HMM would average a phase where a pad matters with the
approach where it does not.

With time-varying weights the trajectories are retrieved on the same phases
(:func:`phase_means`): a model that weighs the hand relative to a pad at 1 where it rests there
must also retrieve where it rests, and the mean of a fully-connected state that also covers
the approach stops short of the pad. The constant-weight model keeps the
paper's retrieval, and the constant weights of Eq. 5 are untouched (d_i keeps the left-right
HMM's state covariances, Eq. 2).

Each phase's covariance across the demonstrations (:func:`phase_covariance`) says, in
its joint block, how the posture moved with the objects; with W(t) the retrieved posture is
conditioned on the hand target through it
(:func:`~oc_imitation.imitate.posture.conditioned_posture`).

A phase with fewer than :data:`MIN_STATE_DEMOS` demonstrations or :data:`MIN_STATE_SAMPLES`
samples has no measurable spread; it falls back to the constant weight w_i = f(d_i)
(``measured`` is False there, and the model reports it).
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..demonstrations.dataset import Signal
from ..preprocessing.noise import noise_variance
from ..preprocessing.transfer import DEFAULT_CUTOFF_FRACTION, DROP_THRESHOLD, transfer

if TYPE_CHECKING:  # the core layer and task configs import this module without hmmlearn
    from ..encoding.retrieval import KeyPoints
    from ..preprocessing.variability import Variability

#: A phase needs this many demonstrations visiting it ...
MIN_STATE_DEMOS = 2
#: ... and this many samples in all to measure its spread.
MIN_STATE_SAMPLES = 5
#: Significance of Grubbs' test for one demonstration unlike the others in a phase
#: (:func:`grubbs_critical`).
OUTLIER_ALPHA = 0.05
#: Significance of the test that a majority of the demonstrations agree to the tracker's noise
#: (:func:`majority_inliers`): a hold spans about five phases, and at 1 % per phase a majority
#: resting on a pad is called tight in all five 95 % of the time.
MAJORITY_ALPHA = 0.01
#: Free points drawn per spread to calibrate :func:`free_point_level`.
LEVEL_DRAWS = 10000


class Phases(NamedTuple):
    """The demonstrations cut into phases (:func:`task_phases`).

    Attributes
    ----------
    labels : list of array of int, shape (n_k,)
        Phase of every sample of each demonstration (non-decreasing).
    spread : array, shape (n_phases, n_signals)
        sigma_{k,i} (:func:`phase_spread`), signal units, floored at the resolution.
    samples : array of int, shape (n_phases,)
        Samples of all demonstrations in each phase.
    demos : array of int, shape (n_phases,)
        Demonstrations with a sample in each phase.
    reference : int
        The demonstration the phases are cut on.
    """

    labels: list[np.ndarray]
    spread: np.ndarray
    samples: np.ndarray
    demos: np.ndarray
    reference: int


def aligned_phases(Z: list[np.ndarray], reference: int, n_phases: int) -> list[np.ndarray]:
    """Phase of every sample.

    The reference cut into ``n_phases`` equal parts, the other demonstrations matched to it by
    dynamic time warping (dtaidistance, squared Euclidean local cost on all columns).

    Parameters
    ----------
    Z : list of array, shape (n_k, n_signals)
        The demonstrations, standardised.
    reference : int
        Index of the reference demonstration in ``Z``.

    Returns
    -------
    list of array of int, shape (n_k,)
        Non-decreasing phases in [0, n_phases).
    """
    from ..encoding.aligned import warping_path  # dtaidistance only when W(t) is learnt

    ref = np.asarray(Z[reference], dtype=float)
    ref_phase = np.arange(len(ref)) * n_phases // len(ref)
    out = []
    for j, X in enumerate(Z):
        if j == reference:
            out.append(ref_phase)
            continue
        path = warping_path(ref, np.asarray(X, dtype=float))
        samples = np.arange(len(X))
        first = np.searchsorted(path[:, 1], samples, side="left")
        last = np.searchsorted(path[:, 1], samples, side="right") - 1
        out.append(ref_phase[(path[first, 0] + path[last, 0]) // 2])  # its middle match
    return out


def phase_spread(Z: np.ndarray, lengths: list[int], labels: list[np.ndarray],
                 n_phases: int, groups: np.ndarray | None = None) -> np.ndarray:
    r"""Variance of each signal across the demonstrations within each phase.

    A phase is a part of the task, and the signal may move during it in every demonstration
    alike (the hand carrying the cube); that shared motion is not variability. Each
    demonstration's samples in phase k are put on their own time :math:`\tau \in [0, 1]`, the
    shared motion :math:`a_k + b_k \tau` is fitted by least squares over the demonstrations
    (each counted once), and with :math:`m_{j}`, :math:`v_{j}`, :math:`n_j` the mean, variance
    and count of demonstration j's residuals and :math:`\sigma_n^2` the signal's white-noise
    variance (:func:`~oc_imitation.preprocessing.noise.noise_variance`),

    .. math::
        \sigma_k^2 = \frac{1}{J} \sum_j \left(v_j - \sigma_n^2 \tfrac{n_j - 1}{n_j}\right)_+
        + \left( \frac{1}{J} \sum_j (m_j - \bar m)^2
        - \frac{J - 1}{J^2} \sum_j \tfrac{\sigma_n^2}{n_j} \right)_+ :

    the spread within and between the demonstrations, each demonstration counting once
    however long it stays in the phase, and the tracker's noise taken out (a hand resting on
    an object measured to 10 mm is as invariant as the hand, not as the tracker). The
    demonstrations whose means lie far from the majority's (:func:`majority_inliers`) are
    left out, per signal, so that up to half the demonstrations unlike the others (pads out
    of the demonstrator's reach) do not make the phase look free.

    Parameters
    ----------
    Z : array, shape (sum(lengths), n_signals)
    labels : list of array of int
        Each demonstration's phase sequence.
    groups : array of int, shape (n_signals,), optional
        The coordinates of one point, whose outliers are decided together
        (:func:`point_groups`); default: every signal alone.

    Returns
    -------
    array, shape (n_phases, n_signals)
        0 for a phase no demonstration visits.
    """
    bounds = np.cumsum([0, *lengths])
    noise = noise_variance(Z, lengths)
    out = np.zeros((n_phases, Z.shape[1]))
    for k in range(n_phases):
        parts = [Z[a:b][lab == k] for a, b, lab in zip(bounds[:-1], bounds[1:], labels,
                                                               strict=True)]
        parts = [P for P in parts if len(P)]
        if not parts:
            continue
        residuals = shared_motion_residuals(parts)
        n = np.array([len(R) for R in residuals], dtype=float)[:, None] * np.ones(Z.shape[1])
        means = np.array([R.mean(axis=0) for R in residuals])
        within = np.maximum(np.array([R.var(axis=0) for R in residuals])
                            - noise * (n - 1.0) / n, 0.0)
        keep = majority_inliers(means, noise / n, groups)
        J = keep.sum(axis=0)
        centre = np.where(keep, means, 0.0).sum(axis=0) / J
        between = np.where(keep, (means - centre) ** 2, 0.0).sum(axis=0) / J
        noise_of_means = np.where(keep, noise / n, 0.0).sum(axis=0) * (J - 1.0) / J ** 2
        out[k] = (np.where(keep, within, 0.0).sum(axis=0) / J
                  + np.maximum(between - noise_of_means, 0.0))
    return out


def point_groups(signals: tuple[Signal, ...]) -> np.ndarray:
    """Which signals are coordinates of one point.

    A hand's position, absolute or relative to one object (same group, end effector and object,
    one per axis); every other signal is a group of its own.

    Returns
    -------
    array of int, shape (n_signals,)
    """
    keys: dict[tuple, int] = {}
    out = np.empty(len(signals), dtype=int)
    for i, sig in enumerate(signals):
        key = ((sig.group, sig.end_effector, sig.relative_to, sig.object_name)
               if sig.axis is not None else ("signal", i))
        out[i] = keys.setdefault(key, len(keys))
    return out


def majority_inliers(means: np.ndarray, noise_of_means: np.ndarray,
                     groups: np.ndarray | None = None) -> np.ndarray:
    r"""Which demonstrations' means a phase's spread counts, per signal.

    **A majority on the spot to the tracker's accuracy.** The coordinates of one point (a
    hand relative to one object, ``groups``) are decided together: resting on a pad is a fact
    about the point, and three of five demonstrations that agree in one coordinate by chance
    (the pads moved independently) seldom agree in all three. With each coordinate divided by
    its mean noise :math:`\bar\sigma` (the means' noise variances :math:`\sigma_n^2 / n_j`
    averaged), the :math:`h = \lceil (J + 1) / 2 \rceil` means nearest the coordinate-wise
    median, then the h nearest their own mean :math:`\mu_h` (one concentration step of the
    MCD, Rousseeuw & Van Driessen 1999), are tested against the noise alone: if their
    scatter :math:`\sum_{j \in h} \lVert (m_j - \mu_h)/\bar\sigma \rVert^2` is within the
    :math:`1 -` :data:`MAJORITY_ALPHA` quantile of :math:`\chi^2_{(h-1)d}` (d coordinates)
    and "the means within the noise of :math:`\mu_h` (below) at one place, the rest
    elsewhere" explains the J means better than one Gaussian of their spread by more than free
    points do by chance in 1 % of draws (:func:`majority_evidence` above
    :func:`free_point_level`: picking the tightest h of J, three of five free means pass the
    noise test alone in 33 % of draws at three times the noise), a
    majority put the point at one place as well as it can be measured, and a demonstration
    farther from :math:`\mu_h` than the noise allows (:math:`\sum_d (m_j - \mu_h)^2 /
    (\sigma_n^2 / n_j + \bar\sigma^2 / h)` above the :math:`\chi^2_d` quantile at
    :math:`1 - \alpha / J`, :math:`\alpha` = :data:`OUTLIER_ALPHA`, Bonferroni over the J) is
    left out: "3 of 5 demonstrations put the hand on B" is a constraint, however far the two
    others stopped. Grubbs' single removal could not say so: two outliers of five mask each
    other, and with J = 5 its statistic cannot exceed :math:`(J - 1)/\sqrt J` = 1.79 against a
    critical value of 1.72, so the tracker noise of the four others can hide a pad missed by
    several times that noise in some phases of a hold and not others. The noise test makes the decision a
    property of the hold (the majority rests as tightly in each phase of it) rather than of
    each phase's few samples.

    **Otherwise**, no majority agrees to the noise or its evidence stays below the level (a
    free signal, or a spread the gesture's own), and at most one demonstration is left out per signal: the farthest, if Grubbs' test
    (two-sided, :func:`grubbs_critical`) calls it an outlier. Five means drawn from one
    distribution much wider than the noise keep all five 95 % of the time: their spread is
    measured as it is.

    Parameters
    ----------
    means : array, shape (J, n_signals)
        Each demonstration's mean residual in the phase.
    noise_of_means : array, shape (J, n_signals)
        The white-noise variance of each mean (sigma_n^2 / n_j).
    groups : array of int, shape (n_signals,), optional
        :func:`point_groups`; default: every signal alone.

    Returns
    -------
    array of bool, shape (J, n_signals)
        All True for J < 3 (no majority to speak of).
    """
    J, S = means.shape
    keep = np.ones(means.shape, dtype=bool)
    if J < 3:
        return keep
    deviation = np.abs(means - means.mean(axis=0))
    farthest = np.argmax(deviation, axis=0)
    outlier = deviation.max(axis=0) > grubbs_critical(J) * means.std(axis=0, ddof=1)
    keep[farthest[outlier], np.flatnonzero(outlier)] = False
    groups = np.arange(S) if groups is None else np.asarray(groups)
    tiny = np.finfo(float).tiny
    by_size: dict[int, list[np.ndarray]] = {}
    for g in np.unique(groups):
        cols = np.flatnonzero(groups == g)
        by_size.setdefault(len(cols), []).append(cols)
    for d, members in by_size.items():  # the points of d coordinates as one batch of sets
        cols = np.array(members)  # (n_points, d)
        point_means, point_noise = means[:, cols], noise_of_means[:, cols]  # (J, n_points, d)
        # noiseless (constant) signals: a floor at rounding, so that u stays finite
        floor = np.maximum((np.finfo(float).eps * np.abs(point_means).max(axis=0)) ** 2, tiny)
        noise = np.maximum(point_noise.mean(axis=0), floor)
        inliers, evidence = majority_evidence(np.swapaxes(point_means / np.sqrt(noise), 0, 1),
                                              np.swapaxes(point_noise / noise, 0, 1))
        for p in np.flatnonzero(evidence > free_point_level(J, d)):
            keep[:, cols[p]] = inliers[p][:, None]
    return keep


def majority_evidence(u: np.ndarray, ratio: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    r"""Return the demonstrations at the majority's place, and the evidence for it.

    The evidence: how much better "they at one place to the noise, the rest elsewhere"
    explains the means of one point than "all from one Gaussian of the spread seen".

    In units of the noise (each mean ~ N(., r_j I), r_j its noise relative to the mean noise,
    ``ratio``), the :math:`h = \lceil (J + 1) / 2 \rceil` means of the majority (nearest the
    coordinate-wise median, then nearest their own mean :math:`\mu_h`: one concentration step
    of the MCD, Rousseeuw & Van Driessen 1999) must fit the noise alone, their scatter within
    the :math:`1 -` :data:`MAJORITY_ALPHA` quantile of :math:`\chi^2_{(h-1)d}`. The inliers are
    the means within the noise of :math:`\mu_h` (:math:`\sum_d (u_j - \mu_h)^2 / (r_j + 1/h)`
    within the :math:`\chi^2_d` quantile at :math:`1 - \alpha / J`, :math:`\alpha` =
    :data:`OUTLIER_ALPHA`, Bonferroni over the J), m of them, and the evidence is the
    log-likelihood ratio of the two models, each at its maximum (unit noise):

    - *majority*: the m inliers ~ :math:`N(\mu, I)` (:math:`\mu` their mean, :math:`S_m`
      their squares about it), the J - m others ~ :math:`N(\mu, s_o^2 I)` (a demonstration
      that missed the spot, anywhere around it), :math:`s_o^2 = \max(1, S_o / ((J - m) d))`;
    - *one Gaussian*: all J ~ :math:`N(\bar u, s^2 I)`, :math:`s^2 = \max(1, S / (J d))`,

    :math:`\log\Lambda = \tfrac12 [S / s^2 + J d \log s^2 - S_m - S_o / s_o^2
    - (J - m) d \log s_o^2]`; :math:`-\infty` when the majority's scatter fails the noise or
    fewer than h are inliers. Both models have d + 1 free parameters; the majority's extra
    freedom is which of the J it picks, and that choice is what makes three of five free means
    agree by chance: it is paid for by the level of :func:`free_point_level`, calibrated on
    free points.

    Parameters
    ----------
    u : array, shape (n_sets, J, d)
        Each set's means, divided by the mean noise's standard deviation, J >= 3.
    ratio : array, shape (n_sets, J, d), optional
        Each mean's noise variance over the mean noise's; default 1.

    Returns
    -------
    inliers : array of bool, shape (n_sets, J)
        All True when the majority's scatter fails the noise (no majority to outvote with).
        The caller leaves out the others only where the evidence passes the level.
    evidence : array, shape (n_sets,)
        :math:`\log\Lambda`.
    """
    n_sets, J, d = u.shape
    ratio = np.ones(u.shape) if ratio is None else ratio
    h = (J + 2) // 2
    centre = np.median(u, axis=1)
    for _ in range(2):  # the h nearest the median, then the h nearest their own mean
        square = np.sum((u - centre[:, None]) ** 2, axis=2)
        nearest = np.argsort(square, axis=1, kind="stable")[:, :h]
        centre = np.take_along_axis(u, nearest[:, :, None], axis=1).mean(axis=1)
    offset = (u - centre[:, None]) ** 2
    tight = (np.take_along_axis(offset.sum(axis=2), nearest, axis=1).sum(axis=1)
             <= chi2_quantile(1.0 - MAJORITY_ALPHA, (h - 1) * d))
    inliers = (np.sum(offset / (ratio + 1.0 / h), axis=2)
               <= chi2_quantile(1.0 - OUTLIER_ALPHA / J, d))
    m = inliers.sum(axis=1)
    mu = np.where(inliers[:, :, None], u, 0.0).sum(axis=1) / np.maximum(m, 1)[:, None]
    square = np.sum((u - mu[:, None]) ** 2, axis=2)
    inner = np.where(inliers, square, 0.0).sum(axis=1)
    outer = square.sum(axis=1) - inner
    s_o = np.maximum(outer / (np.maximum(J - m, 1) * d), 1.0)
    total = np.sum((u - u.mean(axis=1, keepdims=True)) ** 2, axis=(1, 2))
    s = np.maximum(total / (J * d), 1.0)
    evidence = 0.5 * (total / s + J * d * np.log(s) - inner - outer / s_o
                      - (J - m) * d * np.log(s_o))
    majority = tight & (m >= h)
    return inliers | ~tight[:, None], np.where(majority, evidence, -np.inf)


@cache
def chi2_quantile(p: float, df: int) -> float:
    """Return the ``p`` quantile of chi^2 with ``df`` degrees of freedom (SciPy's ``chi2.ppf``).

    Cached: a phase's tests ask for the same few (p, df) for every point of every phase.
    """
    from scipy.stats import chi2

    return float(chi2.ppf(p, df))


@cache
def free_point_level(J: int, d: int) -> float:
    r"""Return the evidence above which J means of a d-coordinate point are a majority at one place.

    The evidence is :func:`majority_evidence`'s. Free points, J means drawn from
    :math:`N(0, \sigma^2 I)` in noise units, exceed it in at most :data:`MAJORITY_ALPHA` of
    draws at every spread :math:`\sigma` from the noise's (1) to 30 times it, by simulation
    (:data:`LEVEL_DRAWS` draws a spread, fixed seed). Without it (the noise test alone) the
    tightest majority of a few free means agrees to the noise by chance in a large share of
    draws at spreads a few times the noise. For one coordinate the quantile still rises at
    30 times the noise, so a free single signal wider than that may pass slightly more often
    than :data:`MAJORITY_ALPHA`.
    """
    rng = np.random.default_rng(0)
    level = -np.inf
    for sigma in np.geomspace(1.0, 30.0, 16):
        inliers, evidence = majority_evidence(sigma * rng.standard_normal((LEVEL_DRAWS, J, d)))
        # a majority that leaves no one out says nothing false; "higher": an order statistic,
        # defined with the -inf of majorities failing the noise
        evidence = np.where(inliers.all(axis=1), -np.inf, evidence)
        level = max(level, float(np.quantile(evidence, 1.0 - MAJORITY_ALPHA, method="higher")))
    return level


def shared_motion_residuals(parts: list[np.ndarray]) -> list[np.ndarray]:
    r"""Each demonstration's samples in a phase less the motion they all make there.

    Each part is put on its own time :math:`\tau \in [0, 1]` and :math:`a + b \tau` is
    fitted by least squares over all parts, each demonstration counted once (its samples
    weighted 1/n_j).

    Parameters
    ----------
    parts : list of array, shape (n_j, n_signals)
        One demonstration's samples in the phase each (n_j >= 1).

    Returns
    -------
    list of array, shape (n_j, n_signals)
    """
    tau = [(np.arange(len(P)) + 0.5) / len(P) for P in parts]
    weight = np.concatenate([np.full(len(P), 1.0 / len(P)) for P in parts])
    A = np.column_stack([np.ones(len(weight)), np.concatenate(tau)])
    sw = np.sqrt(weight)[:, None]
    trend, *_ = np.linalg.lstsq(A * sw, np.concatenate(parts) * sw, rcond=None)
    return [P - np.column_stack([np.ones(len(P)), t]) @ trend for P, t in zip(parts, tau, strict=True)]


@cache
def grubbs_critical(n: int, alpha: float = OUTLIER_ALPHA) -> float:
    """Critical value of Grubbs' two-sided test for one outlier among ``n`` >= 3 values.

    Max |x - mean| / std (ddof 1) above it is an outlier at significance ``alpha``; cached
    (one value per number of demonstrations).
    """
    from scipy.stats import t as student

    q = float(student.ppf(1.0 - alpha / (2 * n), n - 2)) ** 2
    return (n - 1) / np.sqrt(n) * np.sqrt(q / (n - 2 + q))


def task_phases(variability: Variability, demos: list[np.ndarray],
                resolution: np.ndarray, groups: np.ndarray | None = None) -> Phases:
    """Return the phases of the demonstrations and their spreads (see the module docstring).

    Parameters
    ----------
    variability : Variability
        The left-right HMM of Sec. 2.1: its number of states and its standardisation.
    demos : list of array, shape (n_k, n_signals)
        The demonstrations, all signals, signal units.
    resolution : array, shape (n_signals,)
        Sensor resolutions, the floor of a measurable spread.
    groups : array of int, shape (n_signals,), optional
        :func:`point_groups` of the signals (:func:`phase_spread`).
    """
    from ..encoding.retrieval import reference_demonstration

    reference = reference_demonstration(variability.hmm, variability.scaling, demos)
    Z = [variability.scaling.apply(X) for X in demos]
    n_phases = variability.n_states
    labels = aligned_phases(Z, reference, n_phases)
    scale = variability.scaling.scale
    spread = phase_spread(np.concatenate(Z), [len(X) for X in Z], labels, n_phases, groups)
    spread = np.maximum(spread, (resolution / scale) ** 2)
    return Phases(labels, np.sqrt(spread) * scale,
                  np.bincount(np.concatenate(labels), minlength=n_phases),
                  np.sum([np.bincount(np.unique(lab), minlength=n_phases) for lab in labels],
                         axis=0), reference)


def state_weights(phases: Phases, d: np.ndarray, signals: tuple[Signal, ...],
                  cutoff_fraction: float = DEFAULT_CUTOFF_FRACTION) -> tuple[np.ndarray, np.ndarray]:
    """Per-phase weights w_{k,i} = f(sigma_{k,i}) and which phases were measurable.

    Parameters
    ----------
    phases : Phases
    d : array, shape (n_signals,)
        The constant d_i of Eq. 2, for the phases too short to measure.

    Returns
    -------
    state_weight : array, shape (n_phases, n_signals)
    measured : array of bool, shape (n_phases,)
    """
    resolution = np.array([s.resolution for s in signals])
    range_ = np.array([s.range for s in signals])
    w = transfer(phases.spread, resolution, range_, cutoff_fraction)
    measured = (phases.demos >= MIN_STATE_DEMOS) & (phases.samples >= MIN_STATE_SAMPLES)
    constant = transfer(d, resolution, range_, cutoff_fraction)
    return np.where(measured[:, None], w, constant[None, :]), measured


def phase_means(phases: Phases, demos: list[np.ndarray]) -> np.ndarray:
    """Each phase's value: the median over the demonstrations of each one's mean there.

    Every demonstration counts once, however long it stays in the phase, and the median
    keeps one demonstration unlike the others (a pad it could not reach) from pulling the
    retrieved path off where the others rest.

    Returns
    -------
    array, shape (n_phases, n_signals)
        Signal units.
    """
    n_phases = len(phases.samples)
    out = np.zeros((n_phases, demos[0].shape[1]))
    for k in range(n_phases):
        parts = [X[lab == k].mean(axis=0) for X, lab in zip(demos, phases.labels, strict=True)
                 if np.any(lab == k)]
        out[k] = np.median(parts, axis=0) if parts else np.concatenate(demos).mean(axis=0)
    return out


def phase_covariance(demos: list[np.ndarray], labels: list[np.ndarray], n_phases: int
                     ) -> np.ndarray:
    r"""Covariance of the signals across the demonstrations within each phase.

    The multivariate :func:`phase_spread`: in phase k, the motion every demonstration makes
    during the phase (:math:`a_k + b_k \tau`, fitted by least squares) is removed, and the
    residuals of all demonstrations are pooled with each demonstration counted once,

    .. math::
        S_k = \frac1J \sum_j C_j, \qquad C_j = \frac{1}{n_j} \sum_{t \in k} r_{j,t} r_{j,t}^T,

    and its correlations are shrunk towards 0 (:func:`correlation_shrinkage`): the variances
    stay, the covariances are :math:`(1 - \lambda_k)` of S_k's. The J demonstrations are the
    samples of this estimate, and a sample covariance of a handful of postures is far too
    tight in the directions they happened to line up in: a posture putting the hand exactly
    on a moved object (one an IK of the hand alone reaches) then lies far, in Mahalanobis
    distance, from the retrieved one, and the posture conditioned on the hand target stops
    short of it. Shrunk, the directions the demonstrations did not explore stay open.

    Its joint block says how the posture varied between the demonstrations in the phase, and
    in which joints together: :func:`~oc_imitation.imitate.imitation.desired_at` uses it to
    condition the retrieved posture on a hand target moved to a new object (W(t) only).

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
        Signal units.
    labels : list of array of int
        Each demonstration's phase sequence.

    Returns
    -------
    array, shape (n_phases, n_signals, n_signals)
        Signal units squared; 0 for a phase no demonstration visits.
    """
    K = demos[0].shape[1]
    out = np.zeros((n_phases, K, K))
    for k in range(n_phases):
        parts = [D[lab == k] for D, lab in zip(demos, labels, strict=True) if np.any(lab == k)]
        if not parts:
            continue
        C = np.array([R.T @ R / len(R) for R in shared_motion_residuals(parts)])
        S = C.mean(axis=0)
        diagonal = np.diag(np.diag(S))
        out[k] = diagonal + (1.0 - correlation_shrinkage(C)) * (S - diagonal)
    return out


def correlation_shrinkage(contributions: np.ndarray) -> float:
    r"""Return the shrinkage intensity of a covariance's correlations towards 0.

    Schäfer & Strimmer 2005, target D (the variances kept), with the J demonstrations as its
    samples.

    With :math:`r_{ab}` the correlations of the pooled covariance (the mean of the J
    contributions) and :math:`\widehat{\mathrm{Var}}(r_{ab})` their jackknife variance over
    the demonstrations (each left out in turn),

    .. math::
        \lambda = \min\Big(1, \frac{\sum_{a \ne b} \widehat{\mathrm{Var}}(r_{ab})}
        {\sum_{a \ne b} r_{ab}^2}\Big),

    the estimate of the intensity that minimises the expected squared error of the shrunk
    correlations. The jackknife counts the variances' own sampling error, which Schäfer &
    Strimmer's variance of standardised products leaves out: drawn 1,000 times with J = 5 from
    the test's correlations, theirs averages 0.76, this 0.68, the best intensity is 0.58.
    Few demonstrations: large; many agreeing ones: towards 0.

    Parameters
    ----------
    contributions : array, shape (J, n_signals, n_signals)
        Each demonstration's share :math:`C_j` of the pooled covariance (their mean).

    Returns
    -------
    float
        In [0, 1]; 1 with fewer than three demonstrations (two residuals about their mean are
        opposite, their correlations are +-1 whatever the posture's, and the jackknife sees
        no spread in them) or no correlation at all.
    """
    C = np.asarray(contributions, dtype=float)
    J = len(C)
    varied = np.diagonal(C.mean(axis=0)) > 0
    if J < 3 or varied.sum() < 2:
        return 1.0
    C = C[:, varied][:, :, varied]
    off = ~np.eye(int(varied.sum()), dtype=bool)
    total = C.sum(axis=0)
    r = _correlation(total)[off]
    left_out = np.array([_correlation(total - c)[off] for c in C])
    variance = (J - 1) / J * np.sum((left_out - left_out.mean(axis=0)) ** 2, axis=0)
    power = float(np.sum(r**2))
    return 1.0 if power <= 0.0 else float(min(1.0, np.sum(variance) / power))


def _correlation(S: np.ndarray) -> np.ndarray:
    """Return the correlation matrix of the covariance (or a multiple of it) ``S``.

    0 in the rows and columns of a variance of 0.
    """
    d = np.sqrt(np.maximum(np.diagonal(S), 0.0))
    scale = np.outer(d, d)
    return np.divide(S, scale, out=np.zeros_like(S), where=scale > 0)


def phase_keypoints(phases: Phases) -> KeyPoints:
    """Key-points of the phases on the reference demonstration (Fig. 9 on the phases)."""
    from ..encoding.retrieval import keypoints

    return keypoints(phases.labels[phases.reference])


def kept_over_time(state_weight: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """Signals that matter in at least one measured phase: max_k w_{k,i} >= 0.1.

    With W(t), a signal strict in one phase and free in the others is encoded and reproduced
    even where its constant weight of Eq. 5 would drop it.

    Returns
    -------
    array of bool, shape (n_signals,)
    """
    rows = state_weight[measured] if measured.any() else state_weight
    return rows.max(axis=0) >= DROP_THRESHOLD


#: How long a change of description takes (Gaussian sigma, fraction of the task): three
#: quarters of a phase of the left-right HMM at its 20 states. An empirical trade-off, not a
#: derived value: the weights cross between a hold's first (or last) phase and the approach's,
#: half a phase from the hold's key-point, which keeps Phi(0.5 / sigma) of its own description.
#: Slower, the desired hand path leaks the approach's description into the hold and misses the
#: object at grasp and release; faster, it moves faster than the arm follows. The trade-off is
#: measured by ``oc-imitation run pick-place`` (its ``summary.json``: errors at the pads).
SWITCH_FRACTION = 0.0375


def description_shares(weight: np.ndarray, switch_fraction: float = SWITCH_FRACTION) -> np.ndarray:
    r"""Which description of a hand is reproduced at each instant (Sec. 3 with W(t)).

    Sec. 3 reproduces, for each hand, the description (absolute, or relative to an object)
    "with maximal weights". With W(t) the same rule is applied at each instant (and, Eq. 6
    being diagonal, to each hand coordinate), so the description changes as the task goes on
    (relative to the cube while reaching it, to the place while going there); which object's
    description is a candidate at each instant is :func:`object_over_time`'s (the others come
    in with weight -1, never chosen). A hard switch
    would make the desired path jump by the distance between the two descriptions' targets;
    the choice is therefore smoothed in time by a Gaussian of ``switch_fraction`` of the task
    (scipy.ndimage), and the desired path is the share-weighted mean of the descriptions.
    Away from a switch one description has share 1: the paper's choice exactly.

    Parameters
    ----------
    weight : array, shape (n_samples, n_descriptions)
        Each description's weight over time; ties go to the first.
    switch_fraction : float
        Sigma of the smoothing, as a fraction of the task (0: hard switches).

    Returns
    -------
    array, shape (n_samples, n_descriptions)
        Shares in [0, 1], each row summing to 1.
    """
    from scipy.ndimage import gaussian_filter1d

    weight = np.asarray(weight, dtype=float)
    n = weight.shape[0]
    choice = np.zeros_like(weight)
    choice[np.arange(n), np.argmax(weight, axis=1)] = 1.0
    sigma = switch_fraction * max(n - 1, 1)
    if sigma > 0:
        choice = gaussian_filter1d(choice, sigma, axis=0, mode="nearest")
    return choice / choice.sum(axis=1, keepdims=True)


#: Mean weights closer than this to the largest tie in :func:`object_over_time`: with five
#: demonstrations a phase's spread is known to about 1 / sqrt(2 (J - 1)) = 35 % of itself, and
#: near f's knee that is a few hundredths of weight; W(t)'s interpolation between phases
#: leaves two saturated descriptions 1e-4-1e-2 apart.
WEIGHT_TIE = 0.05


def object_over_time(weight: list[np.ndarray],
                     variance: list[np.ndarray] | None = None) -> np.ndarray:
    r"""Which object a hand's relative description is relative to, at each instant.

    A relative description is the hand in one object's frame, and Sec. 3 chooses between
    representations by their weights taken together ("the representation with maximal
    weights"; :func:`~oc_imitation.metric.weights.representations` takes the mean over the
    coordinates). The same rule is applied at each instant: the object whose description has
    the largest mean weight over its coordinates. Taken coordinate by coordinate instead, a
    coordinate in which the two objects' offset hardly varied between the demonstrations is
    as invariant relative to the one as to the other (both saturate f at the resolution)
    and the desired path there becomes a mix of two frames the other coordinates tell apart.
    The choice between this object's description and the absolute one is still made per
    coordinate (:func:`description_shares`).

    Where two descriptions tie (mean weights within :data:`WEIGHT_TIE` of the largest: f
    gives 1 to every spread below its knee, so both are as strict as f can say), the one whose coordinates
    varied less across the demonstrations (``variance``, summed over its coordinates) wins: a
    majority of demonstrations whose cube-to-place offset happened to be alike makes the hand
    relative to the cube look strict at the release (weight 1, the majority rule of
    :func:`majority_inliers`), and only the spread of all of them says which object the hand
    rests on.

    Parameters
    ----------
    weight : list of array, shape (n_samples, n_axes_o)
        Each object's description's weights over time, one column per coordinate it has.
    variance : list of array, shape (n_samples, n_axes_o), optional
        The same descriptions' variance across the demonstrations over time (the diagonal of
        :attr:`~oc_imitation.imitate.imitation.Imitation.covariance`); without it ties go to
        the first.

    Returns
    -------
    array of int, shape (n_samples,)
        Index into ``weight`` (remaining ties go to the first: the config's order); all 0
        without objects.
    """
    if not weight:
        return np.zeros(0, dtype=int)
    mean = np.column_stack([np.mean(w, axis=1) for w in weight])
    if variance is None:
        return np.argmax(mean, axis=1)
    spread = np.column_stack([np.sum(v, axis=1) for v in variance])
    tied = mean >= mean.max(axis=1, keepdims=True) - WEIGHT_TIE
    return np.argmin(np.where(tied, spread, np.inf), axis=1)
