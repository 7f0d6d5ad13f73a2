"""Time-varying weights W(t) (the paper's Sec. 5): per-phase variability -> w_i(t)."""

from __future__ import annotations

import numpy as np
import pytest

from oc_imitation.demonstrations import Demonstration, DemonstrationSet, Signal
from oc_imitation.metric.timevarying import (
    aligned_phases,
    description_shares,
    phase_spread,
    state_weights,
    task_phases,
)
from oc_imitation.metric.weights import representations, reproduced_signal_weights, signal_weights
from oc_imitation.model import TaskModel
from oc_imitation.preprocessing.transfer import transfer
from oc_imitation.preprocessing.variability import hmm_variability
from tests.support.synthetic_demos import warp

NAMES = ["a", "b", "c"]


def phased_set(warp_amount: float, seed: int = 0, n_demos: int = 5) -> DemonstrationSet:
    """``a`` the same in every demo in the first half of the task and a per-demo random
    offset in the second; ``b`` the reverse; ``c`` the same throughout. Each demo has its
    own length and its own time warp, so the phase change falls at another sample in each."""
    rng = np.random.default_rng(seed)
    demos = []
    for _ in range(n_demos):
        n = int(rng.integers(120, 180))
        u = np.linspace(0.0, 1.0, n)
        s = warp(u, rng.uniform(-warp_amount, warp_amount))
        first = s < 0.5
        a = np.where(first, np.cos(2 * np.pi * s), rng.uniform(-1, 1))
        b = np.where(first, rng.uniform(-1, 1), np.sin(2 * np.pi * s))
        c = np.cos(np.pi * s)
        values = np.column_stack([a, b, c]) + rng.normal(0.0, 0.005, (n, 3))
        demos.append(Demonstration(t=u * n / 15.0, values=values))
    signals = tuple(Signal(name, "other", 2.5, 0.02) for name in NAMES)
    return DemonstrationSet(signals=signals, demos=demos, rate_hz=15.0)


@pytest.fixture(scope="module", params=[(0.0, 3), (0.25, 1)])
def fitted(request):
    ds = phased_set(*request.param)
    return ds, TaskModel(random_state=0, weights="time-varying").fit(ds)


def test_a_signal_strict_in_one_phase_is_weighted_there_only(fitted):
    ds, model = fitted
    W = model.retrieve_weights(101)
    early, late = slice(0, 30), slice(71, 101)  # t <= 0.29 and t >= 0.71: clear of the change
    a, b, c = (W[:, ds.index(n)] for n in NAMES)
    assert a[early].min() > 0.9 and a[late].max() < 0.1
    assert b[early].max() < 0.1 and b[late].min() > 0.9
    assert c.min() > 0.95
    # the constant weights of Eq. 5 lose both phased constraints
    assert model.weights_[ds.index("a")] < 0.5 and model.weights_[ds.index("b")] < 0.5


def test_constant_weights_of_eq5_do_not_depend_on_the_per_phase_spreads(fitted, monkeypatch):
    ds, model = fitted
    v = hmm_variability(ds)
    constant = TaskModel(random_state=0).fit(ds)
    np.testing.assert_array_equal(constant.weights_, model.weights_)
    np.testing.assert_array_equal(constant.weights_, signal_weights(v.d, ds.signals).weight)
    # Eq. 2 from the HMM's own covariances along the Viterbi paths, recomputed here
    var = np.maximum(np.diagonal(v.hmm.covars_, axis1=1, axis2=2), (0.02 / v.scaling.scale) ** 2)
    d = np.sqrt(var[np.concatenate(v.paths)].mean(axis=0)) * v.scaling.scale
    np.testing.assert_allclose(v.d, d, rtol=1e-12)
    # garbage per-phase spreads change W(t) but not one bit of the constant weights
    import oc_imitation.metric.timevarying as timevarying
    monkeypatch.setattr(timevarying, "phase_spread",
                        lambda Z, lengths, labels, n_phases, groups=None:
                        np.full((n_phases, Z.shape[1]), 9.0))
    garbage = TaskModel(random_state=0).fit(ds)
    np.testing.assert_array_equal(garbage.weights_, constant.weights_)
    assert not np.allclose(garbage.retrieve_weights(50), model.retrieve_weights(50))
    assert constant.weights == "constant"  # the default stays the paper's


def test_a_phase_counts_each_demonstration_once_however_long_it_stays():
    """Two demos linger in a phase at 0 and 0.25, three pass through it at 0.5, 0.75, 1: the
    spread is that of the five demonstrations, not of the lingering two."""
    values = [0.0, 0.25, 0.5, 0.75, 1.0]
    lengths = [50, 50, 1, 1, 1]
    Z = np.concatenate([np.full(n, v) for n, v in zip(lengths, values, strict=True)])[:, None]
    spread = phase_spread(Z, lengths, [np.zeros(n, int) for n in lengths], 1)
    np.testing.assert_allclose(spread, [[np.var(values)]])  # 0.125
    assert Z.var() < 0.03  # the time-weighted variance would call it nearly invariant


def test_a_motion_shared_by_every_demonstration_is_not_spread():
    """Five demos go up the same ramp through the phase at their own pace: no spread; the
    same ramps shifted by per-demo offsets: the offsets' variance."""
    lengths = [10, 25, 40, 18, 33]
    ramps = [np.linspace(0.0, 1.0, n) for n in lengths]
    labels = [np.zeros(n, int) for n in lengths]
    same = phase_spread(np.concatenate(ramps)[:, None], lengths, labels, 1)
    assert same[0, 0] < 1e-3 < np.concatenate(ramps).var()
    offsets = np.array([-0.25, -0.1, 0.0, 0.1, 0.2])
    shifted = np.concatenate([r + o for r, o in zip(ramps, offsets, strict=True)])[:, None]
    spread = phase_spread(shifted, lengths, labels, 1)
    assert spread[0, 0] == pytest.approx(offsets.var(), rel=0.1)


def test_the_trackers_noise_is_not_the_gestures_spread():
    """Five demos hold the same value under white noise of 3x the resolution: the raw spread
    is the noise's, the phase spread (noise estimated from second differences) is ~0."""
    rng = np.random.default_rng(3)
    lengths = [40, 55, 47, 60, 38]
    noise = 0.06
    Z = np.concatenate([np.sin(np.linspace(0, 1, n)) * 0.5 + rng.normal(0, noise, n)
                        for n in lengths])[:, None]
    labels = [np.zeros(n, int) for n in lengths]
    spread = phase_spread(Z, lengths, labels, 1)
    assert spread[0, 0] < (0.5 * noise) ** 2  # the raw spread would be noise ** 2
    from oc_imitation.preprocessing.noise import noise_variance
    assert np.sqrt(noise_variance(Z, lengths))[0] == pytest.approx(noise, rel=0.15)


def test_one_demonstration_unlike_the_four_others_does_not_free_the_phase():
    """Four demos rest at 0 (noise 0.01), one stops 0.5 away (a pad out of reach): the
    spread leaves it out (Grubbs' test) and stays near the noise; with it, it would be 0.04."""
    rng = np.random.default_rng(4)
    lengths = [20] * 5
    rest = [rng.normal(0, 0.01, 20) + (0.5 if j == 2 else 0.0) for j in range(5)]
    Z = np.concatenate(rest)[:, None]
    spread = phase_spread(Z, lengths, [np.zeros(20, int)] * 5, 1)
    assert spread[0, 0] < 0.02 ** 2 < 0.04 * 0.9 < np.var([r.mean() for r in rest])


def test_grubbs_critical_values_match_the_published_table():
    from oc_imitation.metric.timevarying import grubbs_critical
    # Grubbs (1969) / NIST handbook, two-sided alpha = 0.05
    for n, g in ((3, 1.155), (5, 1.715), (10, 2.290), (20, 2.709)):
        assert grubbs_critical(n) == pytest.approx(g, abs=2e-3)


@pytest.mark.parametrize("p", [0.5, 0.95, 0.99, 1.0 - 0.05 / 5])
def test_the_cached_chi2_quantiles_are_the_closed_forms(p):
    """chi^2 with 2 degrees of freedom is exponential (mean 2), with 1 the square of a
    standard normal: the cached quantiles are theirs, on a second call as on the first."""
    from scipy.stats import norm

    from oc_imitation.metric.timevarying import chi2_quantile
    for _ in range(2):
        assert chi2_quantile(p, 2) == pytest.approx(-2.0 * np.log1p(-p), rel=1e-12)
        assert chi2_quantile(p, 1) == pytest.approx(norm.ppf(0.5 + p / 2.0) ** 2, rel=1e-10)


def test_demonstrations_are_matched_to_the_reference_phases_whatever_their_timing():
    """A step at 40 % of the reference and at 20 % / 70 % of two warped copies: after the
    alignment every sample before the step is in the reference's phases before it, every
    sample after it in those after (uniform phases would put the 20 % step in phase 2)."""
    u = [np.linspace(0, 1, n) for n in (100, 80, 120)]
    Z = [np.c_[(t > c).astype(float)] for t, c in zip(u, (0.4, 0.2, 0.7), strict=True)]
    labels = aligned_phases(Z, 0, 10)
    np.testing.assert_array_equal(labels[0], np.arange(100) // 10)
    for lab, X in zip(labels, Z, strict=True):
        assert np.all(np.diff(lab) >= 0)
        step = np.argmax(X[:, 0] > 0.5)  # the reference's step is at the start of phase 4
        assert lab[:step].max() == 3 and lab[step:].min() >= 4


def test_phases_too_short_to_measure_fall_back_to_the_constant_weight():
    ds = phased_set(0.1, seed=1)
    v = hmm_variability(ds)
    phases = task_phases(v, [d.values for d in ds.demos], np.full(3, 0.02))
    short = phases._replace(samples=np.where(np.arange(v.n_states) == 0, 1, phases.samples))
    w, measured = state_weights(short, v.d, ds.signals)
    constant = transfer(v.d, np.full(3, 0.02), np.full(3, 2.5))
    assert not measured[0] and measured[1:].all()
    np.testing.assert_array_equal(w[0], constant)
    assert not np.allclose(w[1], constant)


def test_time_varying_model_round_trips_through_its_file(fitted, tmp_path):
    _, model = fitted
    model.save(tmp_path / "m.npz")
    back = TaskModel.load(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.retrieve_weights(60), model.retrieve_weights(60))
    assert back.weights == "time-varying"
    summary = back.summary()["weights_over_time"]
    assert len(summary["t"]) >= 50 and summary["t"][0] == 0.0 and summary["t"][-1] == 1.0
    assert set(summary["weights"]) == set(NAMES)


def two_object_signals() -> tuple[Signal, ...]:
    return tuple(Signal(f"r_hand{rel}_{a}", "relative" if rel else "hand", 0.2, 0.01)
                 for rel in ("", "_rel_pick", "_rel_place") for a in "xyz")


def test_the_description_follows_the_larger_weight_at_each_instant():
    t = np.linspace(0, 1, 201)
    # absolute weak throughout, relative to pick strong early, to place strong late
    W = np.column_stack([np.full(201, 0.3), 1 - t, t])
    hard = description_shares(W, switch_fraction=0.0)
    np.testing.assert_array_equal(hard[:100], np.tile([0, 1, 0], (100, 1)))  # ties: first
    np.testing.assert_array_equal(hard[101:], np.tile([0, 0, 1], (100, 1)))
    soft = description_shares(W)
    np.testing.assert_allclose(soft.sum(axis=1), 1.0)
    np.testing.assert_allclose(soft[:60], hard[:60], atol=1e-6)  # the paper's choice away
    np.testing.assert_allclose(soft[141:], hard[141:], atol=1e-6)  # from the switch
    assert np.abs(np.diff(soft, axis=0)).max() < 0.1  # and no jump at it
    assert soft[100, 1] > 0.5 > soft[101, 1]  # half way through the switch at 100.5


def test_a_holds_key_point_half_a_phase_from_a_switch_keeps_its_own_description():
    """W(t) is known at the phases' key-points, one phase apart: the weights of a hold (relative,
    1) and of the approach next to it (absolute) cross between two key-points, and the switch's
    smoothing must leave the hold's key-point mostly to the relative description. At one phase
    (the former SWITCH_FRACTION) it kept 69 %, and pick-place's desired hand path was up to
    0.31 x the pad's displacement off the pad there."""
    n, n_phases = 201, 20
    phase = (n - 1) / n_phases
    t = np.arange(n)
    crossing = 100.5
    relative = np.where(t > crossing, 0.3, 1.0)  # the hold, then the approach away from it
    W = np.column_stack([1.3 - relative, relative])  # absolute first (ties go to it)
    share = description_shares(W)
    hold, approach = int(np.floor(crossing - phase / 2)), int(np.ceil(crossing + phase / 2))
    assert share[hold, 1] >= 0.74  # the hold's last key-point keeps the relative description
    assert share[approach, 0] >= 0.74  # the approach's first its absolute one
    assert np.abs(np.diff(share, axis=0)).max() < 0.1  # still no jump


def test_constant_choice_with_two_objects_picks_the_best_object():
    sig = two_object_signals()
    w = np.r_[np.full(3, 0.2), np.full(3, 0.3), np.full(3, 0.8)]
    (rep,) = representations(sig, w)
    assert rep.chosen == "relative" and rep.object == "place"
    assert rep.relative == ("r_hand_rel_place_x", "r_hand_rel_place_y", "r_hand_rel_place_z")
    weights = signal_weights(np.full(9, 0.0), sig)._replace(weight=w)
    cw = reproduced_signal_weights(sig, weights, [rep])
    np.testing.assert_array_equal(cw, np.r_[np.zeros(6), np.full(3, 0.8)])


def test_learn_and_inspect_report_w_of_t(tmp_path, capsys):
    import json

    from oc_imitation.cli import main
    from oc_imitation.demonstrations.io import save_demo_folder
    save_demo_folder(phased_set(0.2, seed=2), tmp_path / "demos")
    assert main(["learn", str(tmp_path / "demos"), "--out", str(tmp_path / "m.npz"),
                 "--weights", "time-varying"]) == 0
    capsys.readouterr()
    assert main(["inspect", str(tmp_path / "m.npz"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    over = summary["weights_over_time"]
    assert summary["weights_mode"] == "time-varying" and len(over["t"]) >= 50
    a = np.array(over["weights"]["a"])
    assert a[:20].min() > 0.85 and a[-20:].max() < 0.1  # the CLI shows what the model learnt
    assert main(["inspect", str(tmp_path / "m.npz")]) == 0
    table = capsys.readouterr().out
    assert "weights over time W(t)" in table and "time-varying weights drive" in table


def test_a_still_object_under_tracker_noise_does_not_move_the_hand_a_moving_one_does():
    """The object is at hand - relative. Tracked to 10 mm, a still pad jitters; its
    retrieved motion must be 0 (the noise, estimated from the data, explains its spread),
    while an object lifted by 0.1 m keeps its motion."""
    from oc_imitation.model import object_motion

    rng = np.random.default_rng(5)
    signals = (Signal("r_hand_x", "hand", 0.2, 0.01), Signal("r_hand_rel_x", "relative", 0.2, 0.01))

    def demo_set(lift: float) -> DemonstrationSet:
        demos = []
        for _ in range(5):
            n = int(rng.integers(70, 100))
            u = np.linspace(0.0, 1.0, n)
            hand = 0.05 * np.sin(np.pi * u) + rng.normal(0, 0.01, n)
            obj = lift * np.clip(2 * u - 1, 0, 1) + rng.normal(0, 0.01, n)
            demos.append(Demonstration(u * n / 15.0, np.c_[hand, hand - obj]))
        return DemonstrationSet(signals, demos, rate_hz=15.0)

    still = object_motion(demo_set(0.0))
    assert all(np.all(m == 0.0) for m in still)
    moving = object_motion(demo_set(0.1))
    assert max(np.abs(m[:, 1]).max() for m in moving) > 0.08


def _held_point(rng, offsets, n_phases=1, per_phase=5, noise=0.012):
    """Each demonstration holds a 3-D point at its offset for ``n_phases`` phases of
    ``per_phase`` samples under white tracker noise [m]."""
    Z = np.concatenate([rng.normal(o, noise, (n_phases * per_phase, 3)) for o in offsets])
    n = n_phases * per_phase
    return Z, [n] * len(offsets), [np.repeat(np.arange(n_phases), per_phase)] * len(offsets)


def test_three_of_five_demonstrations_on_a_pad_keep_it_a_constraint_through_the_hold():
    """Three demos rest on a pad (tracker noise 12 mm, 5 samples a phase), two stopped 45-60 mm
    away: the majority's point measures within the noise (< 12 mm) in nearly every phase of the
    hold, over 20 holds. Grubbs' single removal cannot leave out two of five: it measured
    20-35 mm in every phase, as counting all five would (>= 17 mm)."""
    offsets = [np.zeros(3)] * 3 + [np.array([0.045, -0.03, 0.0]), np.array([-0.02, 0.06, 0.0])]
    assert np.std([o[:2] for o in offsets], axis=0).min() > 0.017
    on_pad = []
    for seed in range(20):
        Z, lengths, labels = _held_point(np.random.default_rng(seed), offsets, n_phases=6)
        sd = np.sqrt(phase_spread(Z, lengths, labels, 6, np.zeros(3, int)))
        on_pad.append(np.all(sd[:, :2] < 0.012, axis=1))
    assert np.mean(on_pad) > 0.85


def test_a_free_point_keeps_its_spread():
    """Five demos hold a point drawn at random (40 mm SD a coordinate, noise 12 mm): the spread
    measured is the five's (median ratio ~1) and seldom (< 10 % of draws) below half of it,
    deciding the coordinates together or each alone: by the noise test alone, three of five
    agreed in one coordinate by chance in > 10 % of draws; the level calibrated on free points
    (:func:`free_point_level`) holds for one coordinate as for three."""
    rng = np.random.default_rng(6)
    together, alone = [], []
    for _ in range(200):
        m = rng.normal(0.0, 0.04, (5, 3))
        Z, lengths, labels = _held_point(rng, m)
        together.append(phase_spread(Z, lengths, labels, 1, np.zeros(3, int))[0] / m.var(axis=0))
        alone.append(phase_spread(Z, lengths, labels, 1)[0] / m.var(axis=0))
    together, alone = np.array(together), np.array(alone)
    assert np.median(together) == pytest.approx(1.0, abs=0.1)
    assert (together < 0.5).mean() < 0.1
    assert (alone < 0.5).mean() < 0.1


def test_the_coordinates_of_one_point_form_one_group():
    from oc_imitation.demonstrations.dataset import Signal
    from oc_imitation.metric.timevarying import point_groups
    names = [("r_hand_x", "hand"), ("r_hand_y", "hand"), ("r_hand_rel_cube_x", "relative"),
             ("r_hand_rel_cube_y", "relative"), ("r_hand_rel_place_x", "relative"),
             ("r_shoulder", "joint"), ("r_elbow", "joint")]
    groups = point_groups(tuple(Signal(n, g, 1.0, 0.01) for n, g in names))
    assert groups[0] == groups[1] != groups[2] == groups[3] != groups[4]
    assert len({groups[4], groups[5], groups[6], groups[0], groups[2]}) == 5


def test_noiseless_points_far_apart_give_a_finite_spread():
    """No tracker noise at all (a simulated signal) and values 1e6 apart: no overflow, no NaN;
    three of five exactly alike are a majority to the rounding, the two others are left out."""
    import warnings
    values = np.array([[0.0, 1e6], [0.0, 2e6], [0.0, 1e6], [1.0, 1e6], [5.0, -3e6]])
    Z = np.repeat(values, 10, axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        spread = phase_spread(Z, [10] * 5, [np.zeros(10, int)] * 5, 1, np.array([0, 1]))
    assert np.all(spread <= 1e-12 * values.var(axis=0))  # 0 up to rounding


def test_three_of_five_free_means_agreeing_by_chance_are_not_a_majority():
    """Five means of a free point (3-D, drawn with 2-5 times the noise of a mean): three of them
    fall within the noise of each other in 33 % of draws at 3 times (the noise test alone left
    the two others out there: the ball's left hand weighted 1 at t = 0.30-0.36); against the
    single-Gaussian model, at the level calibrated on free points, at most ~1 % are. Three that
    hold a spot with two 15 noise units away stay a majority (two left out) in > 95 %."""
    from oc_imitation.metric.timevarying import majority_inliers
    rng = np.random.default_rng(3)
    noise, groups = np.ones((5, 3)), np.zeros(3, int)
    for sigma in (2.0, 3.0, 5.0):
        left_out = [(~majority_inliers(sigma * rng.standard_normal((5, 3)), noise, groups)[:, 0]).sum()
                    for _ in range(1500)]
        assert np.mean(np.array(left_out) >= 2) < 0.02
    held = []
    for _ in range(300):
        means = rng.standard_normal((5, 3))
        means[3:, 0] += [15.0, -15.0]
        held.append(list(np.flatnonzero(~majority_inliers(means, noise, groups)[:, 0])) == [3, 4])
    assert np.mean(held) > 0.95


@pytest.mark.parametrize("seed", range(4))
def test_points_decided_together_are_each_decided_as_alone(seed):
    """The points of a phase (groups of 1 to 3 coordinates, some held by three of five
    demonstrations, some free, one constant) are decided in batches of equal size; each
    gets the inliers it gets when decided alone."""
    from oc_imitation.metric.timevarying import majority_inliers
    rng = np.random.default_rng(seed)
    groups = np.array([0, 0, 0, 1, 2, 2, 3, 4, 4, 4, 5, 6, 6])
    means = rng.standard_normal((5, len(groups))) * rng.uniform(1.0, 4.0, len(groups))
    held = np.isin(groups, [0, 2, 4])
    means[:3, held] = 0.3 * rng.standard_normal((3, int(held.sum())))
    means[3:, held] = rng.choice([-20.0, 20.0], (2, int(held.sum())))
    means[:, groups == 5] = 7.0
    noise = rng.uniform(0.5, 2.0, means.shape)
    together = majority_inliers(means, noise, groups)
    assert not together[3:, held].any()  # the held points outvote their two others
    for g in np.unique(groups):
        cols = groups == g
        alone = majority_inliers(means[:, cols], noise[:, cols], np.zeros(cols.sum(), int))
        np.testing.assert_array_equal(together[:, cols], alone, err_msg=f"point {g}")
