"""Pick and place (issue 15): time-varying weights W(t) against the constant weights of Eq. 5."""

from __future__ import annotations

import json

import numpy as np
import pytest

from oc_imitation.imitate import desired_at
from oc_imitation.metric.schedule import WeightMode
from oc_imitation.metric.timevarying import description_shares
from oc_imitation.model import TaskModel
from oc_imitation.tasks.config import load_task
from oc_imitation.tasks.imitation import task_imitation
from oc_imitation.tasks.pick_place import held_instant, new_places
from oc_imitation.tasks.run import run_task


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pick-place")
    summary = run_task("pick-place", out, progress=None, overrides={"grid": {"n": [3, 3]}})
    return out, summary


def test_summary_reports_every_placement_under_both_weights(run):
    out, summary = run
    assert json.loads((out / "summary.json").read_text()) == summary
    entries = summary["reproductions"]
    modes = [e["weights"] for e in entries]
    assert modes.count("time-varying") == modes.count("constant") == 8
    for e in entries:
        assert {"objects", "grasp_error_mm", "release_error_mm", "feasible", "H"} <= set(e)
        assert set(e["objects"]) == {"pick", "place"} and 0.0 <= e["H"] <= 1.0
    for name in ("weights_over_time.png", "pick_place.png", "weights.png"):
        assert (out / name).stat().st_size > 10_000


def test_time_varying_weights_lower_the_grasp_and_release_errors(run):
    """The issue's comparison on the shipped seed: the constant weights choose one
    description for the whole task and miss the pads; W(t) follows each in its phase. Both
    medians are halved and within the tracker's 10 mm, and every feasible reproduction with
    W(t) is within 10 mm at both instants (the issue's bar; over 96 seeds it holds in 91, see
    the README)."""
    c = run[1]["comparison"]
    tv, const = c["time-varying"], c["constant"]
    for instant in ("grasp", "release"):
        key = f"median_{instant}_error_mm"
        assert 2 * tv[key] <= const[key]
        assert tv[key] <= 10.0
    within, feasible = (int(k) for k in tv["feasible_within_10_mm"].split("/"))
    assert within == feasible and feasible >= 4


@pytest.fixture(scope="module")
def learnt(run):
    from oc_imitation.demonstrations.io import load_demo_folder
    config = load_task("pick-place")
    model = TaskModel(random_state=config.seed, weights="time-varying").fit(
        load_demo_folder(run[0] / "demos"))
    return config, model


def test_each_pad_matters_in_its_own_phase(learnt):
    config, model = learnt
    im = task_imitation(config, model)
    W, names = im.weights_over_time, im.names
    grasp, release = held_instant(im, "r_hand", "pick"), held_instant(im, "r_hand", "place")
    assert grasp < release

    def w(description: str, t: int) -> float:
        return float(np.mean([W[t, names.index(f"r_hand_rel_{description}_{a}")] for a in "xy"]))

    assert w("pick", grasp) > w("place", grasp) + 0.3
    assert w("place", release) > w("pick", release) + 0.3


def test_desired_path_is_the_share_weighted_mean_of_the_descriptions(learnt):
    config, model = learnt
    im = task_imitation(config, model)
    places = new_places(config, 1)[0]
    desired, weights = desired_at(im, places)
    assert weights.w_x.shape == (im.retrieved.shape[0], 3)  # per step
    for k, a in enumerate("xyz"):
        cols = [im.names.index(n) for n in (f"r_hand_{a}", f"r_hand_rel_pick_{a}",
                                             f"r_hand_rel_place_{a}")]
        share = description_shares(im.weights_over_time[:, cols])
        targets = (im.retrieved[:, cols] + im.object_motion[:, cols]
                   + np.array([0.0, places["pick"][k], places["place"][k]]))
        np.testing.assert_allclose(desired.x_d[:, k], (share * targets).sum(axis=1), atol=1e-12)


def test_constant_weights_with_two_objects_reproduce_the_chosen_object_only(learnt):
    """The constant choice relative to one pad: the desired path is that pad's, the other
    pad's signals (weight 0) do not overwrite it, wherever they come in the config."""
    config, model = learnt
    im = task_imitation(config, model, weights=WeightMode.CONSTANT)
    rep = im.reps[0]._replace(chosen="relative", object="pick")
    im = im._replace(reps=[rep], control_weight=np.where(
        [n.startswith("r_hand_rel_place") for n in im.names], 0.0, 1.0))
    places = new_places(config, 1)[0]
    desired, weights = desired_at(im, places)
    for k, a in enumerate("xyz"):
        col = im.names.index(f"r_hand_rel_pick_{a}")
        np.testing.assert_allclose(desired.x_d[:, k], im.retrieved[:, col] + places["pick"][k]
                                   + im.object_motion[:, col])
    assert np.all(weights.w_x == 1.0)


def test_the_hand_holds_the_cube_standing_on_the_table_the_links_avoid():
    """One table: the gesture's grip puts HOAP-2's hand sphere on the top of the cube.

    The cube ([carry] size) stands on the config's [table] at each pad; the hand's collision
    sphere is read from the URDF here with Pinocchio.
    """
    import pinocchio as pin

    config = load_task("pick-place")
    model = pin.buildModelFromUrdf(str(config.urdf))
    geometry = pin.buildGeomFromUrdf(model, str(config.urdf), pin.GeometryType.COLLISION)
    (hand,) = [g for g in geometry.geometryObjects
               if model.frames[g.parentFrame].name == "r_hand"]
    radius = hand.geometry.radius
    cube_top = config.table.top + config.carry.size[2]
    for pad in config.objects[:2]:
        held = pad.position[2] + config.simulator.params.grip[2]
        assert held - radius == pytest.approx(cube_top, abs=1e-6), pad.name


def test_the_comparison_reproductions_keep_above_the_table(run):
    """Each of the 16 comparison reproductions is kept above the config's table, as the run's
    shown ones are: its smallest distance to the table is measured, and feasible says it."""
    for e in run[1]["reproductions"]:
        assert "table_min_distance_mm" in e
        assert e["feasible"] <= (e["table_min_distance_mm"] >= 0.0)
    assert all(d >= 0.0 for d in run[1]["table"]["min_distance_mm"])
