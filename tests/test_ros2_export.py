"""``reproduce --ros2-bag DIR``: a rosbag2 folder (MCAP) and a FollowJointTrajectory goal.

Independent checks: the bag is read back with ``rosbags``' own reader and deserialiser, the
goal with PyYAML (the YAML reader of ``ros2 action send_goal``), and both are compared with
``trajectory.csv`` parsed by the csv module, sample by sample.
"""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest

from oc_imitation.cli import main
from tests.support.cli import in_process

rosbag2 = pytest.importorskip("rosbags.rosbag2")
typesys = pytest.importorskip("rosbags.typesys")
yaml = pytest.importorskip("yaml")


@pytest.fixture(scope="module")
def exported(tmp_path_factory, task_run) -> tuple[Path, Path]:
    """Reproduce the fondue model on HOAP-2 with ``--ros2-bag``: (output folder, bag folder)."""
    root = tmp_path_factory.mktemp("ros2")
    shutil.copy(task_run("fondue")[0] / "model.npz", root / "model.npz")
    out, bag = root / "rep", root / "fondue_bag"
    assert main(["reproduce", str(root / "model.npz"), "--robot", "hoap2", "--out", str(out),
                 "--ros2-bag", str(bag)]) == 0
    return out, bag


def _csv(folder: Path) -> tuple[list[str], np.ndarray]:
    with open(folder / "trajectory.csv", newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def test_bag_read_back_equals_trajectory_csv(exported):
    """The bag's one message has trajectory.csv's names and samples."""
    out, bag = exported
    header, table = _csv(out)
    n = (len(header) - 1) // 3
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [f"{bag.name}.mcap"]
    with rosbag2.Reader(bag) as reader:
        connections = list(reader.connections)
        assert [(c.topic, c.msgtype) for c in connections] == [
            ("/joint_trajectory", "trajectory_msgs/msg/JointTrajectory")]
        messages = list(reader.messages())
    assert len(messages) == 1
    msg = store.deserialize_cdr(messages[0][2], connections[0].msgtype)
    assert list(msg.joint_names) == header[1:1 + n]
    assert len(msg.points) == len(table)
    t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in msg.points])
    assert np.max(np.abs(t - table[:, 0])) <= 1e-9
    for field, cols in (("positions", slice(1, 1 + n)), ("velocities", slice(1 + n, 1 + 2 * n)),
                        ("accelerations", slice(1 + 2 * n, 1 + 3 * n))):
        values = np.array([getattr(p, field) for p in msg.points])
        assert values.shape == table[:, cols].shape
        assert np.max(np.abs(values - table[:, cols])) <= 1e-9, field


def test_goal_yaml_has_the_same_points(exported):
    """The goal YAML parses (PyYAML, as ros2 does) into trajectory.csv's points."""
    out, bag = exported
    header, table = _csv(out)
    n = (len(header) - 1) // 3
    # safe_load's constructors and resolver, through libyaml where PyYAML has it (faster)
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    goal = yaml.load((bag / "follow_joint_trajectory_goal.yaml").read_text(), Loader=loader)
    trajectory = goal["trajectory"]
    assert trajectory["joint_names"] == header[1:1 + n]
    points = trajectory["points"]
    assert len(points) == len(table)
    for key, cols in (("positions", slice(1, 1 + n)), ("velocities", slice(1 + n, 1 + 2 * n)),
                      ("accelerations", slice(1 + 2 * n, 1 + 3 * n))):
        values = np.array([p[key] for p in points], dtype=float)
        assert np.max(np.abs(values - table[:, cols])) <= 1e-9, key
    t = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]
                  for p in points])
    assert np.max(np.abs(t - table[:, 0])) <= 1e-9
    assert all(isinstance(p["time_from_start"]["nanosec"], int)
               and 0 <= p["time_from_start"]["nanosec"] < 10 ** 9 for p in points)


def test_bag_into_a_file_is_refused_before_any_work(tmp_path, capfd, task_run):
    """A bag folder that is a file: one line, exit 2, nothing written."""
    shutil.copy(task_run("fondue")[0] / "model.npz", tmp_path / "model.npz")
    (tmp_path / "taken").write_text("x")
    ran = in_process(capfd, "reproduce", str(tmp_path / "model.npz"), "--robot", "hoap2",
                     "--out", str(tmp_path / "rep"), "--ros2-bag", str(tmp_path / "taken"))
    assert ran.returncode == 2
    assert len(ran.stderr.strip().splitlines()) == 1 and "taken" in ran.stderr
    assert not (tmp_path / "rep").exists()
