"""The dispatched trajectory as ROS 2 messages: a rosbag2 folder and a FollowJointTrajectory goal.

ROS 2 controllers (``joint_trajectory_controller``) take a ``trajectory_msgs/msg/JointTrajectory``,
either on a topic or inside the goal of the ``control_msgs/action/FollowJointTrajectory``
action. :func:`write_ros2_bag` writes one such message on :data:`TOPIC` into a rosbag2 folder
(MCAP storage, metadata version :data:`BAG_VERSION`, the ROS 2 Jazzy type definitions) with
``rosbags``, a pure-Python library: no ROS installation is needed. Beside it,
:data:`GOAL_FILE` holds the same points as the YAML goal that ``ros2 action send_goal`` accepts.

Joint names and their order, and every sample (position [rad], velocity [rad/s], acceleration
[rad/s^2], time from the start [s] as integer nanoseconds), are those of ``trajectory.csv``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..exceptions import DependencyError, InputError
from ..fileio import atomic_write_bytes, atomic_write_text, output_dir

#: The topic of the bag's one message.
TOPIC = "/joint_trajectory"
#: The message type on :data:`TOPIC`.
MSGTYPE = "trajectory_msgs/msg/JointTrajectory"
#: rosbag2 metadata version written (that of ROS 2 Jazzy).
BAG_VERSION = 9
#: The FollowJointTrajectory goal written beside the bag's files.
GOAL_FILE = "follow_joint_trajectory_goal.yaml"


class JointTrajectory(NamedTuple):
    """A sampled joint trajectory (the columns of ``trajectory.csv``).

    Attributes
    ----------
    joints : tuple of str
        Joint names, in column order.
    t : array, shape (N,)
        Time from the start [s].
    position, velocity, acceleration : array, shape (N, n)
        Joint positions [rad], velocities [rad/s] and accelerations [rad/s^2].
    """

    joints: tuple[str, ...]
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def bag_outputs(bag_dir: str | os.PathLike) -> tuple[str, ...]:
    """Name the files :func:`write_ros2_bag` writes into ``bag_dir``.

    The MCAP file is named after the folder, as ``ros2 bag record`` names it.
    """
    return ("metadata.yaml", f"{Path(bag_dir).name}.mcap", GOAL_FILE)


def _nanoseconds(t: np.ndarray) -> np.ndarray:
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


def goal_dict(trajectory: JointTrajectory) -> dict:
    """Build the ``FollowJointTrajectory`` goal (its ``trajectory`` field) as plain data."""
    ns = _nanoseconds(trajectory.t)
    points = [{"positions": [float(v) for v in p], "velocities": [float(v) for v in v_],
               "accelerations": [float(v) for v in a],
               "time_from_start": {"sec": int(k // 1_000_000_000),
                                   "nanosec": int(k % 1_000_000_000)}}
              for p, v_, a, k in zip(trajectory.position, trajectory.velocity,
                                     trajectory.acceleration, ns, strict=True)]
    return {"trajectory": {"joint_names": list(trajectory.joints), "points": points}}


def goal_yaml(trajectory: JointTrajectory) -> str:
    """Write :data:`GOAL_FILE`'s text: the goal in YAML.

    ``ros2 action send_goal ACTION control_msgs/action/FollowJointTrajectory
    "$(cat follow_joint_trajectory_goal.yaml)"`` reads it. PyYAML (the YAML library of
    ``ros2`` itself) writes it, floats in their shortest exact form, through libyaml where
    PyYAML has it (the same text as its pure-Python safe dumper, faster).
    """
    yaml = _require("yaml", "pyyaml")
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    return yaml.dump(goal_dict(trajectory), Dumper=dumper, default_flow_style=None,
                     sort_keys=False, width=1 << 30)


def _require(module: str, package: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise DependencyError(f"the ROS 2 export needs {package}: pip install "
                              "'oc-imitation[ros]'") from None


def bag_message(trajectory: JointTrajectory, typestore: Any) -> Any:
    """Build the ``trajectory_msgs/msg/JointTrajectory`` of ``trajectory``.

    Its header stamp is 0 (start on receipt) and its ``frame_id`` empty.
    """
    types = typestore.types
    duration, point = types["builtin_interfaces/msg/Duration"], \
        types["trajectory_msgs/msg/JointTrajectoryPoint"]
    header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=0,
                                                                                   nanosec=0),
                                          frame_id="")
    points = [point(positions=np.array(p, dtype=np.float64),
                    velocities=np.array(v, dtype=np.float64),
                    accelerations=np.array(a, dtype=np.float64),
                    effort=np.zeros(0, dtype=np.float64),
                    time_from_start=duration(sec=int(k // 1_000_000_000),
                                             nanosec=int(k % 1_000_000_000)))
              for p, v, a, k in zip(trajectory.position, trajectory.velocity,
                                    trajectory.acceleration, _nanoseconds(trajectory.t),
                                    strict=True)]
    return types[MSGTYPE](header=header, joint_names=list(trajectory.joints), points=points)


def write_ros2_bag(trajectory: JointTrajectory, bag_dir: str | os.PathLike) -> Path:
    """Write ``trajectory`` as a rosbag2 folder ``bag_dir`` and its goal :data:`GOAL_FILE`.

    The bag is composed by ``rosbags`` in a private temporary folder, then each of its files
    is written into ``bag_dir`` atomically (:func:`~oc_imitation.fileio.atomic_write_bytes`).

    Parameters
    ----------
    trajectory : JointTrajectory
    bag_dir : path-like
        The bag's folder (created if needed; its files of an earlier bag are replaced).

    Returns
    -------
    Path
        ``bag_dir``.

    Raises
    ------
    InputError
        ``bag_dir`` cannot be written, or the trajectory has no sample.
    DependencyError
        ``rosbags`` or ``pyyaml`` is not installed (the ``ros`` extra).
    """
    if len(trajectory.t) == 0:
        raise InputError(bag_dir, "the trajectory has no sample to export")
    rosbag2 = _require("rosbags.rosbag2", "rosbags")
    typesys = _require("rosbags.typesys", "rosbags")
    goal = goal_yaml(trajectory)
    typestore = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    raw = typestore.serialize_cdr(bag_message(trajectory, typestore), MSGTYPE)
    final = Path(bag_dir)
    names = bag_outputs(final)
    with tempfile.TemporaryDirectory(prefix="oc-imitation-bag.") as scratch:
        staged = Path(scratch) / final.name
        with rosbag2.Writer(staged, version=BAG_VERSION,
                            storage_plugin=rosbag2.StoragePlugin.MCAP) as writer:
            connection = writer.add_connection(TOPIC, MSGTYPE, typestore=typestore)
            writer.write(connection, 0, raw)
        files = {name: (staged / name).read_bytes() for name in names[:2]}
    out = output_dir(final)
    for name, data in files.items():
        atomic_write_bytes(out / name, data)
    atomic_write_text(out / GOAL_FILE, goal)
    return out
