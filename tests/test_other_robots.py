"""Task configs on other robots and with other object names (issue 10): the gestures guide the
frames of ``[robot] end_effectors`` and the task's object whatever its name, or the config is
refused in one line."""

from __future__ import annotations

import re

import numpy as np
import pytest

from oc_imitation.exceptions import ConfigError
from oc_imitation.resources import problems_dir
from oc_imitation.tasks.config import load_task
from oc_imitation.tasks.simulator import simulate
from tests.support.robots import PANDA, erd

PANDA_HAMMER = """
task = "panda-hammer"
seed = 1
[robot]
urdf = "{urdf}"
end_effectors = ["panda_hand_tcp"]
[signals]
joint = ["panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4", "panda_joint5",
         "panda_joint6", "panda_joint7"]
hand = ["panda_hand_tcp_x", "panda_hand_tcp_y", "panda_hand_tcp_z"]
relative = ["panda_hand_tcp_rel_x", "panda_hand_tcp_rel_y", "panda_hand_tcp_rel_z"]
[sensors.joint]
resolution = 0.005
[sensors.hand]
range = 0.4
resolution = 0.01
[sensors.relative]
range = 0.4
resolution = 0.01
[objects.peg]
position = [0.5, 0.0, 0.25]
spread = [0.05, 0.05, 0.0]
[simulator]
gesture = "hammer"
n_demos = 3
duration = [3.0, 4.0]
stiffness = [0.1, 0.1]
[simulator.params]
strikes = 3
lift = 0.06
posture = {{ panda_joint1 = 0, panda_joint2 = 10, panda_joint3 = 0, panda_joint4 = -120, panda_joint5 = 0, panda_joint6 = 130, panda_joint7 = 45 }}
[reproduction]
n_samples = 60
[grid]
x = [0.4, 0.6]
y = [-0.1, 0.1]
n = [5, 5]
"""


def _crossings(y: np.ndarray) -> int:
    above = y > y.mean()
    return int(np.count_nonzero(above[1:] != above[:-1]))


def test_hammer_on_the_panda_strikes_its_peg(tmp_path) -> None:
    """The Panda's tool frame, named in [robot] end_effectors, is guided through the strikes
    above an object called ``peg``: its recorded path relative to the peg rises by most of
    the lift and comes back down once per strike in every demonstration."""
    path = tmp_path / "panda_hammer.toml"
    path.write_text(PANDA_HAMMER.format(urdf=erd(PANDA)))
    demo_set = simulate(load_task(path))
    z = demo_set.index("panda_hand_tcp_rel_z")
    for demo in demo_set.demos:
        assert np.ptp(demo.values[:, z]) > 0.6 * 0.06
        assert _crossings(demo.values[:, z]) >= 2 * 3 - 1


def test_a_renamed_object_works(tmp_path) -> None:
    text = (problems_dir() / "fondue.toml").read_text().replace("[objects.pan]",
                                                                "[objects.saucepan]")
    path = tmp_path / "fondue.toml"
    path.write_text(text.replace("n_demos = 5", "n_demos = 2"))
    demo_set = simulate(load_task(path))
    assert demo_set.task_object == "saucepan"
    rel = demo_set.demos[0].values[:, demo_set.index("r_hand_rel_x")]
    assert np.ptp(rel) > 0.6 * 2 * 0.02  # stirring inside the renamed pan


@pytest.mark.parametrize("old, new, says", [
    ('end_effectors = ["r_hand", "l_hand"]', 'end_effectors = ["r_hand"]',
     "'l_hand_x' is a signal of 'l_hand', which is not in [robot] end_effectors"),
    ('"r_hand_rel_x"', '"r_hand_rel_lid_x"', "names object 'lid', which is not in [objects]"),
    ('"r_hand_x"', '"r_hand_w"', "name it <end effector>_<axis>"),
])
def test_names_the_config_cannot_simulate_are_one_line_errors(tmp_path, old, new, says) -> None:
    text = (problems_dir() / "fondue.toml").read_text()
    assert old in text
    path = tmp_path / "fondue.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_task(path)
    assert says in str(info.value) and "\n" not in str(info.value)


def test_the_ball_gesture_needs_two_hands(tmp_path) -> None:
    text = (problems_dir() / "ball.toml").read_text()
    text = text.replace('end_effectors = ["r_hand", "l_hand"]', 'end_effectors = ["r_hand"]')
    text = re.sub(r"hand = \[[^]]*\]", 'hand = ["r_hand_x", "r_hand_y", "r_hand_z"]', text)
    text = re.sub(r"relative = \[[^]]*\]",
                  'relative = ["r_hand_rel_x", "r_hand_rel_y", "r_hand_rel_z"]', text)
    path = tmp_path / "ball.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="guides 2 end effectors"):
        load_task(path)
