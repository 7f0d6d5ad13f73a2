"""Where a robot's hand reaches (:mod:`oc_imitation.kinematics.reach`), and pick-place's new
placements drawn only there."""

from __future__ import annotations

import numpy as np
import pytest

from oc_imitation.exceptions import ConfigError
from oc_imitation.kinematics.reach import reach_gap
from oc_imitation.kinematics.robot import Robot
from oc_imitation.tasks.config import load_task
from oc_imitation.tasks.pick_place import MAX_DRAWS, REACH_TOLERANCE, grip, new_places
from tests.support.planar import planar_chain

LINK = 0.1  # m, the planar arm's three links


def planar_arm(tmp_path, lower: float, upper: float) -> Robot:
    return planar_chain(tmp_path, 3, LINK, lower, upper)


def test_reach_gap_is_the_distance_to_the_planar_arms_disc(tmp_path):
    """Three 0.1 m links turning about z: the hand reaches the disc of radius 0.3 m in the
    plane z = 0, so a point at planar radius r and height z is sqrt(max(r - 0.3, 0)^2 + z^2)
    from it (closed form)."""
    arm = planar_arm(tmp_path, -3.1, 3.1)
    rng = np.random.default_rng(0)
    angle = rng.uniform(-3.0, 3.0, 12)  # the base turns within +-3.1 rad
    r = np.r_[rng.uniform(0.05, 0.28, 6), rng.uniform(0.32, 0.5, 6)]
    z = np.r_[np.zeros(3), rng.uniform(-0.1, 0.1, 3), np.zeros(3), rng.uniform(-0.1, 0.1, 3)]
    points = np.column_stack([r * np.cos(angle), r * np.sin(angle), z])
    expected = np.hypot(np.maximum(r - 3 * LINK, 0.0), z)
    np.testing.assert_allclose(reach_gap(arm, "hand", points), expected, atol=1e-6)


def test_reach_gap_respects_the_joint_limits(tmp_path):
    """With every joint within [0, 0.5] rad the links' directions are all within [0, 1.5] rad
    of +x, so the hand stays at y >= 0: a point 0.25 m down the -y axis is at least 0.25 m
    out of reach, while a point the arm puts its hand at within the limits is reached; without
    the limits both are."""
    limited = planar_arm(tmp_path, 0.0, 0.5)
    points = np.array([limited.forward(np.array([0.1, 0.3, 0.2])), [0.0, -0.25, 0.0]])
    gap = reach_gap(limited, "hand", points)
    assert gap[0] < 1e-6 and gap[1] >= 0.25
    assert np.all(reach_gap(planar_arm(tmp_path, -3.1, 3.1), "hand", points) < 1e-6)


def test_new_places_are_the_reachable_ones_of_the_uniform_draws():
    config = load_task("pick-place")
    robot = config.robot()
    rng = np.random.default_rng(config.seed + 1000)
    pads = config.objects[:2]
    draws = [{o.name: np.asarray(o.position) + rng.uniform(-1.0, 1.0, 3) * np.asarray(o.spread)
              for o in pads} for _ in range(30)]
    gaps = np.array([reach_gap(robot, "r_hand", np.array([p + grip(config)
                                                          for p in d.values()])).max()
                     for d in draws])
    places = new_places(config, 8, robot)
    kept = [d for d, g in zip(draws, gaps) if g <= REACH_TOLERANCE][:8]
    assert len(places) == 8 and (gaps > REACH_TOLERANCE).any()  # some draws are out of reach
    for got, want in zip(places, kept):
        for name in want:
            np.testing.assert_array_equal(got[name], want[name])


def test_new_places_out_of_the_robots_reach_are_a_config_error():
    config = load_task("pick-place")
    far = tuple(o._replace(position=(o.position[0] + 2.0, *o.position[1:]))
                for o in config.objects)
    with pytest.raises(ConfigError, match=f"reaches no placement.*{MAX_DRAWS} draws"):
        new_places(config._replace(objects=far), 1)
