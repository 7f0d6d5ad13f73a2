"""The paper's qualitative findings (Secs. 4.1-4.3), asserted from each task's summary.json.

Each task runs once per session (conftest's ``task_run`` and ``learnt``) on a smaller cost-map
grid.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from oc_imitation.exceptions import ConfigError
from oc_imitation.imitate import reproduce_at
from oc_imitation.tasks.config import load_task


def _run(task_run, task: str) -> dict:
    out, summary = task_run(task)
    on_disk = json.loads((out / "summary.json").read_text())
    for name in ("weights.png", "cost_map.png", "trajectories.png") + (
            ("sfigure.png",) if task == "sfigure" else ()):
        assert (out / name).stat().st_size > 10_000, name
    assert on_disk == json.loads(json.dumps(summary))
    return on_disk


@pytest.fixture(scope="module")
def summaries(task_run) -> dict:
    return {t: _run(task_run, t) for t in ("fondue", "hammer-static", "hammer-random", "ball")}


def w(summary: dict, name: str) -> float:
    return next(s["weight"] for s in summary["signals"] if s["name"] == name)


def test_sfigure_hand_path_outweighs_joints(task_run, lasa_dir):
    s = _run(task_run, "sfigure")
    hand = [x["weight"] for x in s["signals"] if x["group"] in ("hand", "relative")]
    joints = [x["weight"] for x in s["signals"] if x["group"] == "joint"]
    assert min(hand) > max(joints)
    # Figs. 1-2: the imitator's other body cannot satisfy the joints and draw the S; following
    # the hand path draws it, and the learnt weights side with the hand.
    rmse = s["sfigure_hand_rmse"]
    assert rmse["hand"] < 0.2 * rmse["joints"] and rmse["learnt"] < 0.2 * rmse["joints"]


def test_summary_keys_and_bounds(summaries):
    for s in summaries.values():
        assert {"task", "signals", "n_states", "reproductions", "cost_map"} <= set(s)
        assert set(s["signals"][0]) == {"name", "group", "variability", "weight", "kept"}
        assert len(s["reproductions"]) == 4
        for r in s["reproductions"]:  # H over the task, the approach apart, each hand's error
            assert 0.0 <= r["H"] <= 1.0 and 0.0 <= r["H_approach"] <= 1.0
            assert 0.0 <= r["approach_s"] <= 10 / 15 + 1e-6  # at most a tenth of 100 steps
            assert set(r["hand_error_mm"]) == {"r_hand", "l_hand"}
        H = [h for row in s["cost_map"]["H"] for h in row if h is not None]
        assert H and all(0.0 <= h <= 1.0 for h in H)
        assert any(h is None for row in s["cost_map"]["H"] for h in row), "grid must reach past the edge"


def test_fondue_weights(summaries):
    # Fig. 12's "SAA lowest" is not asserted at one seed: with the demonstrator's stiffnesses
    # drawn at random it holds at 8 of 20 seeds (scripts/fidelity.py, README findings); the
    # comparisons below hold at 19-20 of 20.
    s = summaries["fondue"]
    rel = np.mean([w(s, f"r_hand_rel_{a}") for a in "xyz"])
    assert rel > w(s, "r_hand_x") and rel > w(s, "r_hand_y")
    assert w(s, "r_hand_z") > w(s, "r_hand_x")
    assert w(s, "r_hand_y") > w(s, "r_hand_x")


def test_hammer_left_hand_relation_static_vs_random(summaries):
    static, random = summaries["hammer-static"], summaries["hammer-random"]
    for a in "yz":
        assert w(static, f"l_hand_rel_{a}") > w(random, f"l_hand_rel_{a}") + 0.3


def test_ball_relative_outweighs_absolute(summaries):
    s = summaries["ball"]
    rel = np.mean([x["weight"] for x in s["signals"] if x["group"] == "relative"])
    absolute = np.mean([x["weight"] for x in s["signals"] if x["group"] == "hand"])
    assert rel > absolute


@pytest.mark.parametrize("task", ["fondue", "hammer-static", "ball"])
def test_cost_higher_at_edge_than_centre(summaries, task):
    s = summaries[task]
    H = np.array([[math.nan if h is None else h for h in row] for row in s["cost_map"]["H"]])
    feasible = np.isfinite(H)
    # the edge: feasible cells with an infeasible (or off-grid) neighbour
    padded = np.pad(feasible, 1, constant_values=False)
    inner = feasible & padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:]
    edge = feasible & ~inner
    assert inner.any() and edge.any()
    assert np.nanmean(H[edge]) > np.nanmean(H[inner])


def _crossings(y: np.ndarray) -> int:
    """How often ``y`` crosses its mean (a cycle crosses twice)."""
    above = y > y.mean()
    return int(np.count_nonzero(above[1:] != above[:-1]))


def test_fondue_reproduction_stirs(learnt):
    """Figs. 11, 14: the regenerated gesture keeps the demonstrated circles (3 turns of 2 cm
    radius inside the pan) and the reproduction at the pan's place stirs."""
    config, _, imitation = learnt("fondue")
    turns, radius = config.simulator.params.turns, config.simulator.params.radius
    names = list(imitation.names)
    rel = imitation.retrieved[:, [names.index(f"r_hand_rel_{a}") for a in "xy"]]
    # the retrieved stir keeps the demonstrated circle's size (docs/retrieval.md)
    for axis in rel.T:
        assert np.ptp(axis) > 0.8 * 2 * radius
        assert _crossings(axis) >= 2 * turns - 1
    pan = np.asarray(config.task_object.position)
    rep = reproduce_at(imitation, pan)
    hand_in_pan = rep.reproduction.x[:, :2] - pan[:2]
    for axis in hand_in_pan.T:
        assert np.ptp(axis) > 0.5 * 2 * radius
        assert _crossings(axis) >= 2 * turns - 1


def test_hammer_reproduction_strikes(learnt):
    """Figs. 15, 19: the regenerated right hand rises by most of the demonstrated lift above
    the nail and comes back down, once per strike."""
    config, _, imitation = learnt("hammer-static")
    lift, strikes = config.simulator.params.lift, config.simulator.params.strikes
    z = imitation.retrieved[:, list(imitation.names).index("r_hand_rel_z")]
    assert np.ptp(z) > 0.8 * lift  # the demonstrated lift, kept (docs/retrieval.md)
    assert _crossings(z) >= 2 * strikes - 1


def test_ball_reproduction_lifts_the_ball(learnt):
    """Sec. 4.3: 'grabbing the ball and lifting it'. The ball moves with the hands in the
    demonstrations, so the hands' paths relative to it stay put while it rises; reproducing
    them needs the ball's own demonstrated motion, which the model retrieves (and which is 0
    for the still pan and nail)."""
    config, _, imitation = learnt("ball")
    lift = config.simulator.params.lift
    names = list(imitation.names)
    rises = imitation.object_motion[:, [names.index(f"{h}_rel_z") for h in ("r_hand", "l_hand")]]
    assert np.all(rises[-1] > 0.7 * lift)
    ball = np.asarray(config.task_object.position)
    x = reproduce_at(imitation, ball).reproduction.x
    for z in (x[:, 2], x[:, 5]):  # each hand rises from the grasp by most of the lift
        assert z[-1] - z[len(z) // 3] > 0.6 * lift


@pytest.mark.parametrize("task", ["fondue", "hammer-static"])
def test_still_objects_do_not_move(learnt, task):
    np.testing.assert_array_equal(learnt(task).imitation.object_motion, 0.0)


def test_no_feasible_reproduction_exceeds_a_joint_limit(summaries):
    for s in summaries.values():
        for r in s["reproductions"]:
            if r["feasible"]:
                assert r["joint_limit_violation"] <= 1e-9


def test_unknown_backend_names_file_and_key(tmp_path):
    with pytest.raises(ConfigError, match=r"fondue.toml: \[reproduction\] backend: unknown backend"):
        load_task("fondue", overrides={"reproduction": {"backend": "magic"}})


def test_object_position_not_three_numbers(tmp_path):
    with pytest.raises(ConfigError, match=r"\[objects.pan\] position: expected 3 numbers"):
        load_task("fondue", overrides={"objects": {"pan": {"position": [0.1, 0.2]}}})


def test_bad_grid_and_toml(tmp_path):
    with pytest.raises(ConfigError, match=r"\[grid\] x: expected \[low, high\]"):
        load_task("fondue", overrides={"grid": {"x": [0.2, 0.1]}})
    bad = tmp_path / "bad.toml"
    bad.write_text("task = \n")
    with pytest.raises(ConfigError, match="bad.toml: malformed TOML"):
        load_task(bad)
    with pytest.raises(ConfigError, match="no such task"):
        load_task("no-such-task")
