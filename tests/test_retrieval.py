"""Retrieval: the demonstrations' mean in aligned time keeps the demonstrated shape.

Demonstrations of a known path (:mod:`oc_imitation.tasks.known_path`: 1.5 turns of a 25 mm
circle, then a 40 mm lift, five demonstrations warped in pace by up to +-45 %, 60-90 samples
at 15 Hz) at seeds 21-23, compared after DTW alignment with DTW barycentre averaging
(tslearn) and with the clock-time mean of the time-normalised demonstrations.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.signal import savgol_filter
from tslearn.barycenters import dtw_barycenter_averaging

from oc_imitation.demonstrations import Demonstration, DemonstrationSet, Signal
from oc_imitation.encoding.aligned import (
    POLYORDER,
    WIDTHS,
    aligned_mean,
    aligned_parts,
    cross_validated_width,
    smooth,
)
from oc_imitation.encoding.retrieval import generalised_trajectory, reference_demonstration
from oc_imitation.imitate import desired_at, imitate
from oc_imitation.kinematics.robot import Robot
from oc_imitation.model import TaskModel
from oc_imitation.preprocessing.scaling import Scaling
from oc_imitation.preprocessing.timenorm import resample, resampled_stack
from oc_imitation.preprocessing.variability import hmm_variability
from oc_imitation.resources import robot_path
from oc_imitation.tasks.known_path import KnownPath, known_path_set, path_error

SEEDS = (21, 22, 23)
SHAPE = KnownPath()


def _fit(noise_mm: float, seed: int, **params):
    known = known_path_set(SHAPE, noise_mm / 1000.0, seed)
    return known, TaskModel(random_state=seed, **params).fit(known.demos)


@pytest.fixture(scope="module")
def runs() -> dict:
    """(noise [mm], seed) -> PathError of the aligned retrieval, DBA and the clock-time mean."""
    out = {}
    for noise in (1.0, 3.0, 10.0):
        for seed in SEEDS:
            known, model = _fit(noise, seed)
            values = [d.values for d in known.demos.demos]
            n = int(round(np.mean(known.demos.lengths)))
            clock = resampled_stack(values, n).mean(axis=0)
            dba = dtw_barycenter_averaging(values, barycenter_size=n, init_barycenter=clock,
                                           max_iter=30, tol=1e-5)
            out[noise, seed] = {"aligned": path_error(model.retrieve(n), SHAPE),
                                "dba": path_error(dba, SHAPE),
                                "clock": path_error(clock, SHAPE)}
    return out


@pytest.mark.parametrize("noise", [1.0, 3.0, 10.0])
def test_at_least_as_close_as_dba_and_the_clock_time_mean(runs, noise):
    """In every seed; at 1 mm, where DBA follows the shape closely, on average over the seeds
    (in a seed it can be closer by a few micrometres)."""
    rms = {m: np.array([runs[noise, s][m].rms for s in SEEDS]) for m in ("aligned", "dba", "clock")}
    assert np.all(rms["aligned"] <= rms["clock"])
    if noise < 3:
        assert rms["aligned"].mean() <= rms["dba"].mean()
    else:
        assert np.all(rms["aligned"] <= rms["dba"])


@pytest.mark.parametrize("noise", [1.0, 3.0])
def test_circle_and_lift_keep_their_size(runs, noise):
    """The circle's radius within 5 % in every seed; the lift within 5 % on average over the
    seeds and 6 % in each."""
    errors = [runs[noise, seed]["aligned"] for seed in SEEDS]
    assert all(0.95 <= e.radius <= 1.05 for e in errors)
    assert all(0.94 <= e.lift <= 1.06 for e in errors)
    assert 0.95 <= np.mean([e.lift for e in errors]) <= 1.05


def test_residual_falls_as_the_noise_falls(runs):
    mean_rms = [np.mean([runs[noise, s]["aligned"].rms for s in SEEDS]) for noise in (1, 3, 10)]
    assert mean_rms[0] < mean_rms[1] < mean_rms[2]
    # ... and the noise is averaged out: well below one demonstration's 10 mm
    assert mean_rms[2] < 0.5 * 0.010


def test_does_not_follow_one_demonstrations_noise():
    """The path runs on the reference demonstration's time; its error against that
    demonstration's clean path is not that demonstration's noise."""
    known, model = _fit(10.0, SEEDS[0])
    values = [d.values for d in known.demos.demos]
    lr = hmm_variability(known.demos, model.preprocess_states, model.preprocess_iter)
    ref = reference_demonstration(lr.hmm, lr.scaling, values)
    path = model.retrieve(len(values[ref]))
    error = (path - known.clean[ref]).ravel()
    noise = (values[ref] - known.clean[ref]).ravel()
    assert np.sqrt(np.mean(error ** 2)) < 0.5 * np.sqrt(np.mean(noise ** 2))
    assert abs(np.corrcoef(error, noise)[0, 1]) < 0.3


def test_the_controller_and_w_t_read_the_retrieved_path():
    """W(t), the weights and the reproduction's desired hand path come with one retrieved
    path: every signal's, kept or not, is the aligned mean, and the controller's target is it."""
    known, model = _fit(3.0, SEEDS[1], weights="time-varying")
    n = 60
    path = model.retrieve(n)
    np.testing.assert_array_equal(path, resample(model.mean_curve_, n))
    robot = Robot.from_urdf(robot_path("hoap2"), ["r_hand"])
    imitation = imitate(model, robot, n, 1 / 15)
    np.testing.assert_array_equal(imitation.retrieved, path)
    W = imitation.weights_over_time  # W(t) on the same normalised time, sample for sample
    assert W is not None and W.shape == path.shape
    np.testing.assert_array_equal(W, model.retrieve_weights(n) * model.kept_)
    desired, _ = desired_at(imitation)
    np.testing.assert_allclose(desired.x_d, path, atol=1e-12)  # the absolute hand path


def test_phases_of_w_t_keep_their_meaning():
    """At each phase's key-point (its mid-time on the reference, where W(t) takes the phase's
    weight) the retrieved path is where the demonstrations were in that phase."""
    for seed in SEEDS:
        known, model = _fit(1.0, seed, weights="time-varying")
        keys = model.phase_keypoints_
        path = model.retrieve(401)
        at_keys = path[np.rint(keys.s * 400).astype(int)]
        gap = np.linalg.norm(at_keys - model.phase_means_[keys.state], axis=1)
        assert np.median(gap) < 0.1 * SHAPE.radius, seed
        assert np.max(gap) < 0.3 * SHAPE.radius, seed


def test_keypoints_option_is_the_papers_retrieval():
    """retrieval="keypoints": kept signals through the state means at the key-points of the
    reference's Viterbi path, PCHIP between (Fig. 9)."""
    known, model = _fit(3.0, SEEDS[0], retrieval="keypoints")
    n = 101
    expected = generalised_trajectory(model.state_means_, model.keypoints_[0], n)
    np.testing.assert_array_equal(model.retrieve(n)[:, model.kept_], expected)
    with pytest.raises(ValueError, match="retrieval must be one of"):
        TaskModel(retrieval="spline").fit(known.demos)


def test_inspect_json_gives_the_retrieved_path_at_the_demonstrations_rate():
    known, model = _fit(3.0, SEEDS[2])
    summary = json.loads(json.dumps(model.summary()))
    retrieved = summary["retrieved"]
    t = np.array(retrieved["t"])
    assert summary["retrieval"] == "aligned"
    np.testing.assert_allclose(np.diff(t), 1 / known.demos.rate_hz, atol=1e-6)
    durations = [d.t[-1] - d.t[0] for d in known.demos.demos]
    assert t[0] == 0 and abs(t[-1] - np.mean(durations)) <= 0.5 / known.demos.rate_hz
    assert list(retrieved["signals"]) == known.demos.names
    values = np.column_stack([retrieved["signals"][n] for n in known.demos.names])
    np.testing.assert_array_equal(values, model.retrieve(len(t)))


def test_smooth_keeps_polynomials_and_reduces_noise():
    """The Savitzky-Golay filter reproduces a polynomial of its degree exactly (closed form)
    wherever its window lies inside the curve, and shrinks white noise; a window of 0 leaves
    the column as it is."""
    rng = np.random.default_rng(0)
    x = np.linspace(-1, 1, 80)
    poly = np.polynomial.polynomial.polyval(x, rng.normal(size=POLYORDER + 1))
    noise = rng.normal(size=80)
    out = smooth(np.column_stack([poly, noise, noise]), np.array([15, 15, 0]))
    np.testing.assert_allclose(out[7:-7, 0], poly[7:-7], atol=1e-9)
    np.testing.assert_allclose(out[:, 1], savgol_filter(noise, 15, POLYORDER, mode="nearest"))
    assert out[:, 1].std() < 0.7 * noise.std()
    np.testing.assert_array_equal(out[:, 2], noise)


def test_cross_validation_smooths_noise_and_not_an_agreed_shape():
    """Identical demonstrations need no smoothing (window 0); pure noise one of the widest."""
    rng = np.random.default_rng(1)
    shape = np.sin(np.linspace(0, 6 * np.pi, 90))[:, None]
    same = np.repeat(shape[None], 5, axis=0)
    noise = rng.normal(size=(5, 90, 1))
    width = cross_validated_width(np.concatenate([same, noise], axis=2), np.ones(2))
    assert width[0] == 0 and width[1] >= 0.75 * WIDTHS.max()


def test_a_warped_copy_aligns_onto_its_target():
    """A demonstration that is the target at another pace is interpolated back onto it."""
    s = np.linspace(0, 1, 120)
    target = np.column_stack([np.sin(2 * np.pi * s), np.cos(3 * np.pi * s)])
    u = np.linspace(0, 1, 90) ** 1.4
    demo = np.column_stack([np.sin(2 * np.pi * u), np.cos(3 * np.pi * u)])
    part = aligned_parts([demo], [demo], target, 2.0)[0]
    assert np.sqrt(np.mean((part - target) ** 2)) < 0.03
    clock = resample(demo, 120)
    assert np.sqrt(np.mean((clock - target) ** 2)) > 3 * np.sqrt(np.mean((part - target) ** 2))


def test_degenerate_demonstrations_give_a_finite_path():
    """Constant, three-sample and identical demonstrations: no NaN, the constant kept."""
    const = [np.full((3, 2), 7.0), np.full((4, 2), 7.0)]
    result = aligned_mean(const, Scaling(np.zeros(2), np.ones(2)), 0, 1.0)
    np.testing.assert_allclose(result.values, 7.0)
    demos = [Demonstration(np.arange(3) / 15.0, np.c_[np.arange(3.0), np.full(3, 2.0)])
             for _ in range(2)]
    ds = DemonstrationSet((Signal("a", "other", 5.0, 0.01), Signal("b", "other", 5.0, 0.01)),
                          demos, 15.0)
    model = TaskModel(random_state=0).fit(ds)
    path = model.retrieve(5)
    assert np.all(np.isfinite(path))
    np.testing.assert_allclose(path[:, 1], 2.0, atol=1e-9)


def test_bic_skips_a_candidate_whose_covariance_floors_to_singular():
    """On these demonstrations one BIC candidate's fitted covariance is singular once floored;
    BIC leaves it out, as Baum-Welch's own failures, and the model is learnt."""
    known = known_path_set(SHAPE, 0.001, 1)
    model = TaskModel(random_state=1).fit(known.demos)
    assert np.all(np.isfinite(model.retrieve(50)))


def test_docs_tables_are_the_recorded_bench_run():
    """docs/retrieval_bench.md (included by docs/retrieval.md) is scripts/retrieval_bench.py's
    tables of docs/retrieval.json, and
    in that run the aligned retrieval is on average at least as close as DBA and the
    clock-time mean at every noise level, and in every seed from 3 mm on."""
    import sys

    from tests.support import REPO
    sys.path.insert(0, str(REPO / "scripts"))
    try:
        from retrieval_bench import markdown
    finally:
        sys.path.pop(0)
    result = json.loads((REPO / "docs" / "retrieval.json").read_text())
    assert markdown(result).strip() == (REPO / "docs" / "retrieval_bench.md").read_text().strip()
    assert "{include} retrieval_bench.md" in (REPO / "docs" / "retrieval.md").read_text()
    rms = {(r["noise_mm"], r["method"]): r["rms_mm"] for r in result["known_path"]}
    for row in result["known_path"]:
        if row["method"] in ("dba", "clock mean"):
            assert rms[row["noise_mm"], "aligned"] <= row["rms_mm"], row
            assert row["noise_mm"] < 3 or row["aligned_at_most"] == row["of"], row
