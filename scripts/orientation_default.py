"""Measure what ``reproduce --orientation hold`` does to the shipped tasks' reproductions.

Usage::

    python scripts/orientation_default.py [--out docs/orientation_default.json]

Learns the fondue and ball models (``run_task``, a coarse cost map: only the model is used),
reproduces each on HOAP-2 and on a seven-joint arm of ``example-robot-data`` (fondue on the
Panda, ball on Baxter) with ``--orientation free`` and ``hold``, and writes, per
reproduction: the RMS distance [mm] between the hands' paths with ``hold`` and with ``free``
(forward kinematics of the dispatched stream), each mode's hand error [mm], the stream's
deviation from the controller's steps [rad] and lag [s], ``feasible``, and how far each tool
swings from its start orientation [deg]. docs/orientation.md reads the default from these.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

from oc_imitation.imitate.dispatch import max_lag, reproduce_on_robot
from oc_imitation.model import TaskModel
from oc_imitation.resources import robot_path
from oc_imitation.tasks.run import run_task


def _erd(relative: str) -> Path:
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))) / relative


#: (task, robot, its URDF, --end-effector pairs, --object positions): the reproductions of
#: tests/test_reproduce_cli.py.
CASES = [
    ("fondue", "hoap2", lambda: robot_path("hoap2"), {}, {}),
    ("fondue", "panda", lambda: _erd("panda_description/urdf/panda.urdf"),
     {"r_hand": "panda_hand_tcp"}, {"pan": (0.5, 0.0, 0.25)}),
    ("ball", "hoap2", lambda: robot_path("hoap2"), {}, {}),
    ("ball", "baxter", lambda: _erd("baxter_description/urdf/baxter.urdf"),
     {"r_hand": "right_gripper", "l_hand": "left_gripper"}, {"ball": (0.75, 0.0, 0.1)}),
]


def _paths(dispatch) -> tuple[np.ndarray, np.ndarray]:
    """Give the hand positions (T, 3E) [m] and each tool's swing from its start [deg] (E,).

    Both along the dispatched stream.
    """
    robot = dispatch.placement.robot
    x = np.array([robot.forward(q)[:3 * len(robot.end_effectors)]
                  for q in dispatch.smoothed.position])
    R = [[pin.exp3(r) for r in robot.rotation_vectors(q)] for q in dispatch.smoothed.position]
    swing = np.degrees([[np.linalg.norm(pin.log3(R[0][k].T @ Rt[k])) for Rt in R]
                        for k in range(len(robot.end_effectors))]).max(axis=1)
    return x, swing


def measure(case: tuple, model: TaskModel) -> dict:
    """One reproduction with ``free`` and with ``hold`` (see the module docstring)."""
    _, _, urdf, frames, objects = case
    out: dict = {}
    paths = {}
    for mode in ("free", "hold"):
        d = reproduce_on_robot(model, urdf(), frames, objects, orientation=mode)
        paths[mode], swing = _paths(d)
        out[mode] = {"feasible": bool(d.result.feasible),
                     "hand_error_mm": {k: round(v, 2) for k, v in d.hand_error_mm.items()},
                     "max_deviation_rad": round(float(d.smoothed.max_deviation), 4),
                     "max_lag_s": round(max_lag(d.smoothed, d.imitation.dt), 3),
                     "tool_swing_deg": [round(float(s), 2) for s in swing]}
    n = min(len(paths["free"]), len(paths["hold"]))
    diff = paths["hold"][:n] - paths["free"][:n]
    out["hold_vs_free_path_rms_mm"] = round(1e3 * float(np.sqrt(np.mean(diff ** 2) * 3)), 2)
    return out


def main() -> None:
    """Measure every case and write the JSON file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/orientation_default.json")
    args = parser.parse_args()
    models = {}
    with tempfile.TemporaryDirectory() as tmp:
        for task in sorted({c[0] for c in CASES}):
            run_task(task, Path(tmp) / task, progress=None, overrides={"grid": {"n": [9, 9]}})
            models[task] = TaskModel.load(Path(tmp) / task / "model.npz")
    result = {f"{c[0]}-{c[1]}": measure(c, models[c[0]]) for c in CASES}
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
