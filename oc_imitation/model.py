"""The *what to imitate* stage as one estimator (the left half of the paper's Fig. 3).

:class:`TaskModel` chains preprocessing (left-right HMM, d_i of Eq. 2, f of Fig. 6, drop
f < 0.1), encoding (fully-connected HMM chosen by BIC, Eq. 3, on the gesture space of
:mod:`oc_imitation.encoding.space`), recognition (forward
algorithm), retrieval (the demonstrations' mean in aligned time,
:mod:`oc_imitation.encoding.aligned`, or the paper's Viterbi + key-points + PCHIP of Fig. 9)
and the weights w_i = f(d_i) of
Eq. 5, and saves it all to one versioned, checksummed file.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from .demonstrations.dataset import Demonstration, DemonstrationSet
from .demonstrations.layout import demonstrated_objects, end_effectors, start_samples
from .encoding.aligned import aligned_mean
from .encoding.belongs import (
    PREDICTION_LEVEL,
    belongs_among,
    belongs_threshold,
    held_out_modes,
    offset_spread_ratio,
    offset_threshold,
)
from .encoding.motion import MOTION_BLOCKS
from .encoding.recognition import Recordings, log_likelihoods, recordings
from .encoding.retrieval import RETRIEVALS, generalised_trajectory, reference_demonstration, viterbi_keypoints
from .encoding.space import fit_gesture_space, state_means, state_posteriors
from .exceptions import DemonstrationError
from .hmm.engine import single_threaded
from .hmm.full import select_by_bic
from .metric.schedule import WeightMode, weight_mode
from .metric.timevarying import (
    kept_over_time,
    phase_covariance,
    phase_keypoints,
    phase_means,
    point_groups,
    state_weights,
    task_phases,
)
from .metric.weights import ABSOLUTE, descriptions, representations, reproduced_signal_weights, signal_weights
from .modelfields import load_model, save_model
from .preprocessing.noise import noise_variance
from .preprocessing.timenorm import normalised_time, resample
from .preprocessing.transfer import DEFAULT_CUTOFF_FRACTION
from .preprocessing.variability import MAX_STATES, hmm_variability, left_right_states, naive_variability


def _check_set(demo_set: DemonstrationSet) -> None:
    where = demo_set.source
    if len(demo_set.demos) < 2:
        raise DemonstrationError(where, f"{len(demo_set.demos)} demonstration(s); at least 2 are needed")
    for d in demo_set.demos:
        if d.values.ndim != 2 or d.values.shape[1] != demo_set.n_signals:
            raise DemonstrationError(d.source or where, "values do not match the set's signals")
        if d.n_samples < 3 or not np.all(np.isfinite(d.values)):
            raise DemonstrationError(d.source or where, "a demonstration needs at least 3 samples, "
                                     "all finite")


#: Samples of W(t) in the ``inspect --json`` summary (normalised time [0, 1]).
WEIGHTS_OVER_TIME_POINTS = 101


def object_motion(demo_set: DemonstrationSet) -> list[np.ndarray]:
    """Each object's displacement from where it started, in each demonstration.

    For every relative signal ``<hand>_rel_[<object>_]<axis>`` whose absolute partner
    ``<hand>_<axis>`` was recorded, the object is at ``absolute - relative``; its
    displacement is that minus its median over the first samples
    (:func:`~.demonstrations.layout.start_samples`). A tracked object that does not move is
    still jittered by the tracker (10 mm a sample in Sec. 4), and averages of that jitter would
    make the reproduced hand follow a pad that never moved: a column whose spread about its
    median, less the tracker's noise (:func:`~.preprocessing.noise.noise_variance`, from the
    data), stays within the signal's resolution is a still object, displacement 0.

    Returns
    -------
    list of array, shape (n_k, n_signals)
        Displacement [signal units] in the relative signals' columns, 0 elsewhere.
    """
    names = [s.name for s in demo_set.signals]
    out = []
    for demo in demo_set.demos:
        motion = np.zeros_like(demo.values)
        start = start_samples(demo)
        for by_object in descriptions(demo_set.signals).values():
            for obj, axes in by_object.items():
                for axis, name in axes.items() if obj != ABSOLUTE else ():
                    r = names.index(name)
                    track = demo.values[:, names.index(by_object[ABSOLUTE][axis])] - demo.values[:, r]
                    motion[:, r] = track - np.median(track[:start])
        out.append(motion)
    if out:
        resolution = np.array([s.resolution for s in demo_set.signals])
        spread = np.concatenate([m - np.median(m, axis=0) for m in out]) ** 2
        excess = spread.mean(axis=0) - noise_variance(np.concatenate(out), demo_set.lengths)
        out = [np.where(np.sqrt(np.maximum(excess, 0.0)) > resolution, m, 0.0) for m in out]
    return out


class RecognitionScore(NamedTuple):
    """:meth:`TaskModel.score_parts`: a demonstration's log-likelihood and its two parts.

    Attributes
    ----------
    total : float
        log p(X) / N, nats per sample (:meth:`TaskModel.score`, what the argmax compares).
    shape : float
        log p(shape | offset) / N: ``total`` without the offset term, nats per sample.
    offset : float
        log p(offset), nats: the density of where the demonstration is made (its mean).
    """

    total: float
    shape: float
    offset: float


class TaskModel(BaseEstimator):
    """What to imitate: weights, encoding, recognition and retrieval of one task.

    A scikit-learn estimator (``get_params``/``set_params``/``clone``); :meth:`score`,
    :meth:`retrieve` and :meth:`save` before :meth:`fit` raise
    :class:`sklearn.exceptions.NotFittedError`.

    Parameters
    ----------
    max_states : int
        Largest number of states tried by BIC (Sec. 2.2: 20), capped by the data.
    n_restarts : int
        Seeded Baum-Welch initialisations per number of states.
    random_state : int or None
        Seed of the restarts; the same data and seed give the same model, bit for bit.
    cutoff_fraction : float
        u / range of the transfer function f (see :mod:`oc_imitation.preprocessing.transfer`).
    preprocess_states, preprocess_iter : int
        States (<= 20) and EM iterations (<= 2) of the left-right HMM of Sec. 2.1.
    bic_patience : int or None
        Stop the BIC scan after this many K without improvement (None: try all).
    weights : WeightMode or {"constant", "time-varying"}
        What the controller weighs by (:mod:`oc_imitation.metric.schedule`, its name parsed
        by :func:`~oc_imitation.metric.schedule.weight_mode`): the constant w_i of Eq. 5 (the
        paper, the default) or W(t) (:mod:`oc_imitation.metric.timevarying`). With W(t) a
        signal is kept (encoded) when it matters in at least one phase; both are always
        reported.
    robot : str or None
        The URDF of the robot the demonstrations were recorded on (its joints named as the
        joint signals), recorded in ``robot_``; None: unknown.
    retrieval : {"aligned", "keypoints"}
        The generalised trajectory every reproduction follows: the demonstrations' mean in
        aligned time, smoothed at the scale they support (:mod:`~.encoding.aligned`, the
        default), or the paper's key-points of one Viterbi path joined by PCHIP (Fig. 9,
        :mod:`~.encoding.retrieval`). Either runs on the time W(t)'s phases are cut on with
        ``weights="time-varying"``.

    Attributes
    ----------
    signals_ : tuple of Signal
    variability_ : array, shape (n_signals,)
        d_i of Eq. 2, signal units.
    variability_naive_ : array, shape (n_signals,)
        The naive Euclidean d_i of Sec. 2.1 (no time alignment,
        :func:`~oc_imitation.preprocessing.variability.naive_variability`), for comparison;
        NaN when loaded from a file written before it was stored.
    weights_ : array, shape (n_signals,)
        w_i = f(d_i) (Eq. 5), reported for every signal, dropped or not.
    kept_ : array of bool, shape (n_signals,)
        The signals encoded by the fully-connected HMM: f(d_i) >= 0.1, or with
        ``weights="time-varying"`` w_{k,i} >= 0.1 in at least one measured phase.
    state_weights_ : array, shape (n_phases, n_signals)
        w_{k,i} of each state (phase) of the left-right HMM of Sec. 2.1, what
        :meth:`retrieve_weights` interpolates into W(t).
    phase_means_ : array, shape (n_phases, n_signals)
        Each phase's value across the demonstrations
        (:func:`~oc_imitation.metric.timevarying.phase_means`), what :meth:`retrieve`
        interpolates with ``weights="time-varying"``.
    phase_keypoints_ : KeyPoints
        Key-points of the reference demonstration's left-right path (phases, not states).
    state_measured_ : array of bool, shape (n_phases,)
        Phases with enough samples to measure; the others use the constant weight.
    phase_covariances_ : array, shape (n_phases, n_signals, n_signals)
        Each phase's covariance of the signals across the demonstrations
        (:func:`~oc_imitation.metric.timevarying.phase_covariance`); with W(t) the retrieved
        posture is conditioned on the hand target through it.
    representations_ : list of Representation
        Absolute vs relative hand description chosen (Sec. 3).
    controller_weights_ : array, shape (n_signals,)
        w_i for kept signals of the chosen representations, 0 otherwise.
    space_ : GestureSpace
        The centred, range-scaled principal components the HMM encodes
        (:mod:`oc_imitation.encoding.space`).
    hmm_ : hmmlearn.hmm.GaussianHMM
        The fully-connected HMM, on the latent coordinates ``space_.apply``.
    state_means_ : array, shape (n_states, n_kept)
        Each state's value in signal units (posterior-weighted mean of the training data),
        what retrieval interpolates.
    object_motion_means_ : array, shape (n_states, n_signals)
        Each state's mean displacement of the task's object from where it started
        (:func:`object_motion`), in the relative signals' columns; see
        :meth:`retrieve_object_motion`.
    n_states_ : int
    bic_ : dict of int -> float
        Candidate states -> BIC (Eq. 3).
    recognizer_ : Recognizer
        The HMM :meth:`score` runs the forward algorithm of: left-right, with Sec. 2.1's
        number of phases (``preprocess_states``, capped by the data) and a dwell law each,
        on the gesture space of every signal, its velocity and acceleration
        (:func:`~oc_imitation.encoding.recognition.fit_recognizer`); a mixture of
        left-right branches sharing those phases where the held-out likelihood shows the
        task made in distinct ways (:func:`~oc_imitation.encoding.belongs.held_out_modes`);
        ``hmm_`` (positions only) is what retrieval reads.
    complement_ : Complement
        The density of where a demonstration is made, which the HMM's centred space does
        not encode, so that :meth:`score` is a density in signal units.
    log_likelihood_ : float
        Mean :meth:`score` of the training demonstrations.
    loo_scores_ : array, shape (n_demos,)
        :meth:`score` of each training demonstration under a model learnt without it.
    threshold_ : float
        :meth:`accepts` requires the per-sample shape score (:meth:`score` without the
        offset term) ``>= threshold_``: the 99.75 % Student-t lower prediction bound of the
        held-out shape scores, an outlier clipped first (see
        :mod:`oc_imitation.encoding.belongs`).
    offset_threshold_ : float
        ... and the offset's log-density (nats, not per sample) ``>= offset_threshold_``:
        the 0.25 % quantile of its law under the model's own posterior predictive, further
        into the tail when the held-out offsets prove a wider spread
        (:func:`~oc_imitation.encoding.belongs.offset_threshold`).
    end_effectors_ : tuple of str
        The end effectors the hand and relative signals describe (:func:`end_effectors`).
    objects_ : dict of str to array, shape (3,)
        Where the objects were in the demonstrations [m], the task's object first
        (:func:`demonstrated_objects`).
    rate_hz_ : float
        Sampling rate of the demonstrations [Hz].
    duration_ : float
        Mean duration of the demonstrations [s].
    robot_ : dict
        The robot the demonstrations were recorded on
        (:func:`~oc_imitation.kinematics.embodiment.robot_record` of ``robot``), {} when
        unknown.
    run_id_ : str
        The run id of the ``learn`` or ``run`` that fitted it (:mod:`~oc_imitation.provenance`;
        the one of that run's other outputs), "" when fitted in Python without one.
    mean_curve_ : array, shape (n_curve, n_signals)
        The demonstrations' mean in aligned time, smoothed
        (:func:`~oc_imitation.encoding.aligned.aligned_mean`), signal units, on the
        normalised time of W(t)'s reference demonstration: the retrieved trajectory of every
        signal with ``retrieval="aligned"``, of the dropped ones with ``"keypoints"``.
    keypoints_ : list of one KeyPoints
        Key-points of the reference demonstration's Viterbi path (the one the HMM explains
        best, :func:`~oc_imitation.encoding.retrieval.reference_demonstration`); retrieval
        regenerates the task from it alone, so cyclic gestures keep their amplitude.
    """

    # A scikit-learn estimator's hyper-parameters are its __init__'s keywords (get_params,
    # clone): they cannot travel as one dataclass.
    def __init__(self, max_states: int = 20, n_restarts: int = 2,  # noqa: PLR0913
                 random_state: int | None = 0,
                 cutoff_fraction: float = DEFAULT_CUTOFF_FRACTION,
                 preprocess_states: int = MAX_STATES, preprocess_iter: int = 2,
                 bic_patience: int | None = 3, weights: str | WeightMode = WeightMode.CONSTANT,
                 robot: str | None = None, retrieval: str = "aligned"):
        self.max_states = max_states
        self.n_restarts = n_restarts
        self.random_state = random_state
        self.cutoff_fraction = cutoff_fraction
        self.preprocess_states = preprocess_states
        self.preprocess_iter = preprocess_iter
        self.bic_patience = bic_patience
        self.weights = weights
        self.robot = robot
        self.retrieval = retrieval

    def fit(self, demo_set: DemonstrationSet, y: None = None, run_id: str = "") -> TaskModel:
        """Learn weights, the BIC-chosen HMM, the recognition threshold and key-points.

        Parameters
        ----------
        demo_set : DemonstrationSet
        y : None
            Ignored (scikit-learn's signature).
        run_id : str
            The run id of the command that learns (:mod:`~oc_imitation.provenance`), kept in
            ``run_id_``; "" when fitted without one.
        """
        # Every matrix of learning is small: one BLAS thread is faster than several, and far
        # faster on a busy machine (see single_threaded).
        with single_threaded():
            self._fit(demo_set)
        self.run_id_ = run_id
        return self

    def _fit(self, demo_set: DemonstrationSet) -> TaskModel:
        over_time = self.weight_mode.over_time
        if self.retrieval not in RETRIEVALS:
            raise ValueError(f"retrieval must be one of {RETRIEVALS}, got {self.retrieval!r}")
        _check_set(demo_set)
        self.signals_ = tuple(demo_set.signals)
        self.end_effectors_ = end_effectors(self.signals_)
        self.objects_ = demonstrated_objects(demo_set)
        self.rate_hz_ = float(demo_set.rate_hz)
        self.duration_ = float(np.mean([d.t[-1] - d.t[0] for d in demo_set.demos]))
        if self.robot is not None:
            from .kinematics.embodiment import robot_record  # Pinocchio only when it is given
            self.robot_ = robot_record(self.robot)
        else:
            self.robot_ = {}
        variability = hmm_variability(demo_set, self.preprocess_states, self.preprocess_iter)
        self.variability_ = variability.d
        self.variability_naive_ = naive_variability(demo_set)
        w = signal_weights(self.variability_, self.signals_, self.cutoff_fraction)
        all_demos = [d.values for d in demo_set.demos]
        resolutions = np.array([s.resolution for s in self.signals_])
        phases = task_phases(variability, all_demos, resolutions, point_groups(self.signals_))
        self.state_weights_, self.state_measured_ = state_weights(
            phases, variability.d, self.signals_, self.cutoff_fraction)
        encoded = (kept_over_time(self.state_weights_, self.state_measured_)
                   if over_time else w.kept)
        if not encoded.any():
            raise DemonstrationError(demo_set.source, "every signal varies too much across the "
                                     "demonstrations to be imitated (all weights < 0.1); check "
                                     "range/resolution in signals.toml")
        self.weights_, self.kept_ = w.weight, encoded
        self.representations_ = representations(self.signals_, self.weights_)
        self.controller_weights_ = reproduced_signal_weights(self.signals_, w, self.representations_)
        kept = demo_set.subset([s.name for s, k in zip(self.signals_, self.kept_, strict=True) if k])
        demos = [d.values for d in kept.demos]
        X = np.concatenate(demos)
        self.space_ = fit_gesture_space(demos, np.array([s.range for s in kept.signals]),
                                        np.array([s.resolution for s in kept.signals]))
        sel = select_by_bic(X, kept.lengths, self.space_, self.max_states, self.n_restarts,
                            self.random_state, self.bic_patience)
        self.hmm_, self.n_states_, self.bic_ = sel.hmm, sel.n_states, sel.bic
        # Recognition's left-right HMM has Sec. 2.1's phases, not BIC's count (see
        # oc_imitation.encoding.recognition): the LOO models below get the same.
        n_phases = left_right_states(kept.lengths, self.preprocess_states)
        ranges = np.array([s.range for s in self.signals_])
        modes = held_out_modes(all_demos, self.kept_, ranges, resolutions, n_phases)
        held, self.recognizer_, self.complement_ = modes.held, modes.recognizer, modes.complement
        self.log_likelihood_ = float(np.mean([self.score(D) for D in all_demos]))
        self.loo_scores_ = held.score
        # Two statistics, each at half the rejection rate: the false-reject rate of both
        # together stays 1 - PREDICTION_LEVEL.
        level = 1.0 - (1.0 - PREDICTION_LEVEL) / 2.0
        self.threshold_ = belongs_threshold(held.shape, MOTION_BLOCKS * len(self.signals_),
                                            float(np.mean(demo_set.lengths)), level)
        self.offset_threshold_ = offset_threshold(
            self.complement_, offset_spread_ratio(all_demos, resolutions), held.offset_p, level)
        gamma = state_posteriors(self.hmm_, self.space_, demos)
        self.state_means_ = state_means(gamma, demos)
        self.object_motion_means_ = state_means(gamma, object_motion(demo_set))
        reference = reference_demonstration(self.hmm_, self.space_, demos)
        self.keypoints_ = viterbi_keypoints(self.hmm_, self.space_, [demos[reference]])
        self.phase_keypoints_ = phase_keypoints(phases)
        self.phase_means_ = phase_means(phases, all_demos)
        self.phase_covariances_ = phase_covariance(all_demos, phases.labels,
                                                   len(phases.samples))
        # the warps are smoothed over one phase: W(t) cannot resolve a faster change
        self.mean_curve_ = aligned_mean(all_demos, variability.scaling, phases.reference,
                                        len(all_demos[phases.reference]) / len(phases.samples),
                                        self.kept_).values
        return self

    @property
    def weight_mode(self) -> WeightMode:
        """The ``weights`` parameter as a :class:`~oc_imitation.metric.schedule.WeightMode`."""
        return weight_mode(self.weights)

    def _check_fitted(self) -> None:
        check_is_fitted(self, "hmm_", msg="this TaskModel is not fitted yet; call fit(demo_set) "
                        "or TaskModel.load(path) first")

    def score(self, demo: Demonstration | np.ndarray) -> float:
        """Per-sample log-likelihood of ``demo`` in signal units, nats per sample.

        The forward algorithm of the HMM on the gesture space, completed into a density of
        every signal of ``signals_`` (:func:`~oc_imitation.encoding.recognition.log_likelihood`),
        so that scores of models of the same signals compare: the argmax is the most likely
        task.

        Parameters
        ----------
        demo : Demonstration or array, shape (n_samples, n_signals)
            Columns in the order of ``signals_``.
        """
        return self.score_parts(demo).total

    def score_parts(self, demo: Demonstration | np.ndarray) -> RecognitionScore:
        """:meth:`score`, and its parts :meth:`accepts` reads.

        Parameters
        ----------
        demo : Demonstration or array, shape (n_samples, n_signals)
            Columns in the order of ``signals_``.
        """
        values = demo.values if isinstance(demo, Demonstration) else np.asarray(demo, float)
        return self.score_many([values])[0]

    def score_many(self, prepared: Recordings | Sequence[np.ndarray]) -> list[RecognitionScore]:
        """:meth:`score_parts` of many recordings at once.

        One forward pass of the recognition HMM over all of them; prepared
        :class:`~oc_imitation.encoding.recognition.Recordings` (``recordings(values)``)
        share their features with every other model of the same signals.

        Parameters
        ----------
        prepared : Recordings or sequence of array, shape (n_samples, n_signals)
            Columns in the order of ``signals_``.
        """
        self._check_fitted()  # before hmm_ is read
        given = prepared.values if isinstance(prepared, Recordings) else prepared
        for values in given:
            if np.ndim(values) != 2 or np.shape(values)[1] != len(self.signals_):
                raise ValueError(f"expected values of shape (n_samples, {len(self.signals_)})")
        if not isinstance(prepared, Recordings):
            prepared = recordings(prepared)
        with single_threaded():
            lls = log_likelihoods(self.recognizer_, self.complement_, prepared)
        return [RecognitionScore(ll.total / len(values), (ll.total - ll.offset) / len(values),
                                 ll.offset) for ll, values in zip(lls, prepared.values, strict=True)]

    def belongs(self, demo: Demonstration | np.ndarray,
                rivals: Sequence[TaskModel] = ()) -> bool:
        """Whether ``demo`` is a demonstration of this task.

        Alone, ``accepts(score_parts(demo))``: a new demonstration of the task is rejected
        in at most 0.5 % of the cases, another gesture's is rejected only as far as its
        score falls below the task's held-out range. With the models of the other tasks
        the user learnt (``rivals``, the same signals), also the most likely of them all
        (:func:`~oc_imitation.encoding.belongs.belongs_among`): a demonstration of one of
        those tasks then belongs to at most one model.

        Parameters
        ----------
        demo : Demonstration or array, shape (n_samples, n_signals)
            Columns in the order of ``signals_``.
        rivals : sequence of TaskModel
            Models of other tasks over the same signals (this model among them is ignored).
        """
        parts = self.score_parts(demo)
        others = [m for m in rivals if m is not self]
        if any(tuple(s.name for s in m.signals_) != tuple(s.name for s in self.signals_)
               for m in others):
            raise ValueError("rivals must model the same signals, in the same order")
        scores = [parts.total] + [m.score(demo) for m in others]
        return bool(belongs_among(scores, [self.accepts(parts)] + [True] * len(others))[0])

    def accepts(self, score: RecognitionScore) -> bool:
        """Whether a :meth:`score_parts` is high enough to belong to this task alone.

        Its shape score must be at least ``threshold_`` and its offset log-density at least
        ``offset_threshold_``
        (:func:`~oc_imitation.encoding.belongs.belongs_threshold`,
        :func:`~oc_imitation.encoding.belongs.offset_threshold`).

        Two tests, because log p(X) = log p(shape | offset) + log p(offset) adds N
        correlated samples to one draw: per sample, the offset's term weighs 1/N, and a
        demonstration made where the task is never made would pass on its shape alone.
        """
        return bool(score.shape >= self.threshold_ and score.offset >= self.offset_threshold_)

    def retrieve(self, n_samples: int) -> np.ndarray:
        """Generalised trajectory of every signal, time-normalised.

        With ``retrieval="aligned"`` every signal is ``mean_curve_``, the demonstrations'
        mean in aligned time (:mod:`~.encoding.aligned`), resampled. With ``"keypoints"``
        (Fig. 9) the kept signals come from the HMM (Viterbi, key-points, PCHIP) and the
        dropped ones from ``mean_curve_``, since the controller needs a target for every
        joint and coordinate even at weight 0; with ``weights="time-varying"`` the kept
        signals are then interpolated through the phases of the left-right HMM that W(t) is
        measured on (:mod:`~.metric.timevarying`), not the fully-connected HMM's states.

        Returns
        -------
        array, shape (n_samples, n_signals)
        """
        self._check_fitted()
        over_time = self.weight_mode.over_time
        means = self.phase_means_[:, self.kept_] if over_time else self.state_means_
        keypoints = self.phase_keypoints_ if over_time else self.keypoints_[0]
        out = resample(self.mean_curve_, n_samples)
        if self.retrieval == "aligned":
            return out
        out[:, self.kept_] = generalised_trajectory(means, keypoints, n_samples)
        return out

    def retrieve_object_motion(self, n_samples: int) -> np.ndarray:
        """Retrieve the object's generalised path from its start (Sec. 4.3: the ball moves with the hands).

        Interpolated like :meth:`retrieve` from the object's displacement in the training
        demonstrations, and 0 at the start. A column whose motion stays within its signal's
        resolution is set to 0: the object is still (the pan, the nail), and what is left is
        the tracker's noise.

        Returns
        -------
        array, shape (n_samples, n_signals)
            Displacement [signal units] in the relative signals' columns, 0 elsewhere.
        """
        self._check_fitted()
        motion = generalised_trajectory(self.object_motion_means_, self.keypoints_[0], n_samples)
        motion -= motion[0]
        resolution = np.array([s.resolution for s in self.signals_])
        return np.where(np.ptp(motion, axis=0) > resolution, motion, 0.0)

    def retrieve_weights(self, n_samples: int) -> np.ndarray:
        """W(t) = w_i(t) on the time of :meth:`retrieve` (:mod:`~.metric.timevarying`).

        Reported for every signal, dropped or not, as ``weights_`` is.

        Returns
        -------
        array, shape (n_samples, n_signals)
            In [0, 1].
        """
        self._check_fitted()
        W = generalised_trajectory(self.state_weights_, self.phase_keypoints_, n_samples)
        return np.clip(W, 0.0, 1.0)  # PCHIP does not overshoot; this only removes rounding

    def retrieve_covariance(self, n_samples: int) -> np.ndarray:
        """Retrieve Sigma(t), the signals' covariance across the demonstrations at each instant.

        On the time of :meth:`retrieve` (:func:`~oc_imitation.metric.timevarying.phase_covariance`).

        Interpolated linearly between the phases' key-points, not by PCHIP: a convex
        combination of covariances is a covariance.

        Returns
        -------
        array, shape (n_samples, n_signals, n_signals)
            Signal units squared.
        """
        self._check_fitted()
        keys, K = self.phase_keypoints_, len(self.signals_)
        values = self.phase_covariances_[keys.state].reshape(len(keys.s), K * K)
        if len(keys.s) < 2:
            return np.repeat(values[:1], n_samples, axis=0).reshape(n_samples, K, K)
        t = normalised_time(n_samples)
        out = np.column_stack([np.interp(t, keys.s, v) for v in values.T])
        return out.reshape(n_samples, K, K)

    def summary(self) -> dict[str, object]:
        """Return the ``inspect --json`` object."""
        self._check_fitted()
        W = self.retrieve_weights(WEIGHTS_OVER_TIME_POINTS)
        # the retrieved path at the demonstrations' rate over their mean duration
        n = max(2, int(round(self.duration_ * self.rate_hz_)) + 1)
        path = self.retrieve(n)
        return {
            "signals": [{"name": s.name, "group": s.group, "variability": float(d),
                         "variability_naive": float(dn) if np.isfinite(dn) else None,
                         "weight": float(w), "kept": bool(k), "controller_weight": float(c)}
                        for s, d, dn, w, k, c in zip(self.signals_, self.variability_,
                                                     self.variability_naive_, self.weights_,
                                                     self.kept_, self.controller_weights_, strict=True)],
            "n_states": int(self.n_states_),
            "n_components": int(self.space_.projection.shape[1]),
            "bic": {str(k): float(v) for k, v in sorted(self.bic_.items())},
            "log_likelihood": float(self.log_likelihood_),
            # JSON has no infinity: a threshold of -inf (every LOO score non-finite) is null.
            "threshold": float(self.threshold_) if np.isfinite(self.threshold_) else None,
            "offset_threshold": (float(self.offset_threshold_)
                                 if np.isfinite(self.offset_threshold_) else None),
            "held_out_log_likelihood": [float(v) if np.isfinite(v) else None
                                        for v in self.loo_scores_],
            "representations": [r._asdict() for r in self.representations_],
            "weights_mode": self.weight_mode.value,
            "weights_over_time": {
                "t": [round(float(t), 6) for t in normalised_time(WEIGHTS_OVER_TIME_POINTS)],
                "weights": {s.name: [round(float(v), 6) for v in W[:, i]]
                            for i, s in enumerate(self.signals_)},
                "phases": int(len(self.state_measured_)),
                # phases too short to measure use the constant weight of Eq. 5
                "phases_with_constant_weight": [int(k) for k in
                                                np.flatnonzero(~self.state_measured_)]},
            "retrieval": self.retrieval,
            "retrieved": {"t": [round(float(t), 6) for t in np.arange(n) / self.rate_hz_],
                          "signals": {s.name: [float(v) for v in path[:, i]]
                                      for i, s in enumerate(self.signals_)}},
            "end_effectors": list(self.end_effectors_),
            "run_id": self.run_id_,
            "objects": {name: [float(a) if np.isfinite(a) else None for a in p]
                        for name, p in self.objects_.items()},
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write the fitted model to ``path``, atomically (see :mod:`oc_imitation.modelfile`).

        The entries of :data:`~oc_imitation.modelfields.FIELDS`.

        Besides the encoding it carries all a reproduction needs: the signals (groups,
        ranges, resolutions), the end effectors, the objects and where they were, the
        demonstrations' rate and duration.
        """
        self._check_fitted()
        save_model(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> TaskModel:
        """Read a model written by :meth:`save`; a bad file is a :class:`ModelFileError`."""
        return load_model(cls, path)


def learn(demo_set: DemonstrationSet, **params: Any) -> TaskModel:
    """Fit a :class:`TaskModel` (keyword arguments as its ``__init__``)."""
    return TaskModel(**params).fit(demo_set)
