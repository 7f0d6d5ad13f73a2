"""``oc-imitation reproduce`` on HOAP-2, the Panda and Baxter (issue 10's Done-when).

A model learnt from HOAP-2's simulated demonstrations is reproduced on robots no one here
wrote (``example-robot-data``). Independent checks: forward kinematics of each dispatched
``trajectory.csv`` by a robot loaded afresh from its URDF; the velocity and acceleration
columns against finite differences of the columns before them, at every sample, with the
error bounds that the jerk limit implies; the URDF's own limits.
"""

from __future__ import annotations

import csv
import importlib.metadata
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from oc_imitation.cli import main
from oc_imitation.kinematics.robot import Robot, read_urdf
from oc_imitation.model import TaskModel
from oc_imitation.resources import robot_path
from oc_imitation.tasks.config import load_task


def erd(relative: str) -> Path:
    """A URDF of the ``example-robot-data`` package (the test extra)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed (pip install -e '.[test]')")
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))) / relative


PANDA = "panda_description/urdf/panda.urdf"
BAXTER = "baxter_description/urdf/baxter.urdf"
#: Somewhere the Panda's hand reaches, and Baxter's two grippers (NOTES.md, measured).
PAN_FOR_PANDA = "0.5,0.0,0.25"
BALL_FOR_BAXTER = "0.75,0.0,0.1"


def _run(*argv: str) -> None:
    assert main(list(argv)) == 0


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The fondue and ball tasks run once (``run TASK --out``), then reproduced on each robot."""
    root = tmp_path_factory.mktemp("reproduce")
    out = {}
    _run("run", "fondue", "--out", str(root / "F"))
    _run("run", "ball", "--out", str(root / "B"))
    F, B = str(root / "F" / "model.npz"), str(root / "B" / "model.npz")
    _run("reproduce", F, "--robot", "hoap2", "--out", str(root / "fondue-hoap2"))
    _run("reproduce", F, "--robot", str(erd(PANDA)), "--end-effector", "r_hand=panda_hand_tcp",
         "--object", f"pan={PAN_FOR_PANDA}", "--out", str(root / "fondue-panda"))
    _run("reproduce", B, "--robot", "hoap2", "--out", str(root / "ball-hoap2"))
    _run("reproduce", B, "--robot", str(erd(BAXTER)), "--end-effector", "r_hand=right_gripper",
         "--end-effector", "l_hand=left_gripper", "--object", f"ball={BALL_FOR_BAXTER}",
         "--out", str(root / "ball-baxter"))
    out.update({"fondue-hoap2": robot_path("hoap2"), "fondue-panda": erd(PANDA),
                "ball-hoap2": robot_path("hoap2"), "ball-baxter": erd(BAXTER)})
    return root, out


def _read(folder: Path) -> tuple[list[str], np.ndarray, dict]:
    with open(folder / "trajectory.csv", newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float), json.loads((folder / "reproduction.json").read_text())


def _hands(folder: Path, urdf: Path) -> tuple[np.ndarray, np.ndarray, dict]:
    """Time [s] and the model end effectors' positions (N, 3E) [m] by forward kinematics of
    ``trajectory.csv``, on the full URDF model (locked joints at their reported values)."""
    header, table, info = _read(folder)
    n = (len(header) - 1) // 3
    robot = Robot(read_urdf(urdf), list(info["end_effectors"].values()))
    q = np.tile(robot.middle(), (len(table), 1))
    for name, value in info["locked_joints"].items():
        q[:, robot.joint_index(name)] = value
    for k, name in enumerate(header[1:1 + n]):
        q[:, robot.joint_index(name)] = table[:, 1 + k]
    return table[:, 0], np.array([robot.forward(row) for row in q]), info


def _from_end(t: np.ndarray, values: np.ndarray, span: float, shift: float = 0.0,
              n: int = 400) -> np.ndarray:
    """``values`` at the last ``span`` seconds, aligned on the end (where both rest), moved
    by ``shift`` [s]: Ruckig lags the controller's samples where the limits demand it (the
    approach from the start posture, mostly), by a different time on each robot."""
    s = np.linspace(0.0, span, n)
    return np.column_stack([np.interp(t[-1] - s + shift, t, v) for v in np.atleast_2d(values.T)])


#: Largest time shift [s] allowed between two robots' dispatched trajectories when comparing
#: their hand paths (measured: at most 0.21 s over seeds 1-5 of fondue and ball).
MAX_SHIFT = 0.3


def _aligned(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray], span: float,
             gap) -> tuple[np.ndarray, np.ndarray]:
    """The two (t, values) over the last ``span`` seconds, ``b`` shifted in time by what
    minimises ``gap(a_values, b_values)`` within +-:data:`MAX_SHIFT`."""
    first = _from_end(*a, span)
    shifts = np.arange(-MAX_SHIFT, MAX_SHIFT + 1e-9, 0.01)
    best = min(shifts, key=lambda sh: gap(first, _from_end(*b, span, sh)))
    return first, _from_end(*b, span, best)


def _crossings(y: np.ndarray) -> int:
    above = y > y.mean()
    return int(np.count_nonzero(above[1:] != above[:-1]))


def test_run_writes_the_model_and_reproduce_writes_three_files(runs) -> None:
    root, urdfs = runs
    assert TaskModel.load(root / "F" / "model.npz").objects_.keys() == {"pan"}
    for name in urdfs:
        assert {p.name for p in (root / name).iterdir()} == {
            "trajectory.csv", "reproduction.json", "reproduction.png"}


def test_fondue_stirs_the_same_on_hoap2_and_the_panda(runs) -> None:
    """The hand's path relative to the pan, by FK of each trajectory.csv: the same stirring
    (within a few mm, amplitude kept), while the joint trajectories share nothing."""
    root, urdfs = runs
    p = load_task("fondue").simulator.params
    model = TaskModel.load(root / "F" / "model.npz")
    span = 0.85 * model.duration_  # after the approach from the start posture
    runs_, joints = [], []
    for name in ("fondue-hoap2", "fondue-panda"):
        t, x, info = _hands(root / name, urdfs[name])
        assert info["feasible"] and info["joint_limit_violation"] == 0.0
        runs_.append((t, x[:, :3] - np.array(info["objects"]["pan"])))
        joints.append(set(info["joints"]))

    def rms(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))

    hoap, panda = paths = _aligned(runs_[0], runs_[1], span, rms)
    assert rms(hoap, panda) < 6e-3, f"RMS {rms(hoap, panda) * 1e3:.1f} mm"
    # the demonstrated 2 cm circles, 3 turns, kept on both robots; at least half the diameter:
    # the tracker's 10 mm noise on the measured hands flattens the retrieved circle (58 % here)
    for path in paths:
        for axis in path[:, :2].T:
            assert np.ptp(axis) > 0.45 * 2 * p["radius"]
            # two full cycles at least in the last 85 % (4 crossings on the Panda since the
            # hands are measured with the tracker's noise, 5 of 6 expected before)
            assert _crossings(axis) >= 2 * p["turns"] - 2
    np.testing.assert_allclose(np.ptp(panda[:, :2], axis=0), np.ptp(hoap[:, :2], axis=0),
                               rtol=0.25)
    assert not joints[0] & joints[1] and len(joints[1]) == 7  # the fingers are locked


def test_ball_hands_keep_their_distance_on_baxter(runs) -> None:
    """The ball task on Baxter's two grippers: the hands' distance over time matches the
    HOAP-2 reproduction's within a few mm (and it does change: they close on the ball)."""
    root, urdfs = runs
    model = TaskModel.load(root / "B" / "model.npz")
    span = 0.85 * model.duration_
    distances = []
    for name in ("ball-hoap2", "ball-baxter"):
        t, x, info = _hands(root / name, urdfs[name])
        assert info["feasible"]
        distances.append((t, np.linalg.norm(x[:, :3] - x[:, 3:6], axis=1)))

    def worst(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.max(np.abs(a - b)))

    hoap, baxter = (d[:, 0] for d in _aligned(distances[0], distances[1], span, worst))
    assert np.ptp(hoap) > 0.03  # they close by ~2 x 4 cm of approach
    assert np.max(np.abs(hoap - baxter)) < 5e-3
    info = _read(root / "ball-baxter")[2]
    assert set(info["locked_joints"]) >= {"head_pan"} and len(info["joints"]) == 14
    assert set(info["dropped_signals"]) == {f"{s}_{j}" for s in "rl" for j in ("sfe", "saa", "shr", "eb")}


@pytest.mark.parametrize("name", ["fondue-hoap2", "fondue-panda", "ball-hoap2", "ball-baxter"])
def test_trajectory_csv_is_dispatchable_at_every_sample(runs, name) -> None:
    """Uniform samples; velocity and acceleration columns agree with finite differences of the
    columns before them within the bounds the jerk limit implies (central differences err by
    at most j h^2 / 6 on the velocity and j h / 2 on the acceleration); |v|, |a| within the
    limits; at rest at both ends; positions within the URDF's limits."""
    root, urdfs = runs
    header, table, info = _read(root / name)
    n = (len(header) - 1) // 3
    joints = header[1:1 + n]
    assert header[1 + n:] == [f"{j}_vel" for j in joints] + [f"{j}_acc" for j in joints]
    t, q, v, a = table[:, 0], table[:, 1:1 + n], table[:, 1 + n:1 + 2 * n], table[:, 1 + 2 * n:]
    h = 1.0 / info["smoothing"]["rate_hz"]
    np.testing.assert_allclose(np.diff(t), h, atol=1e-9)
    lim = {k: np.array([info["smoothing"][k][j] for j in joints]) for k in ("v_max", "a_max", "j_max")}
    fd_v = (q[2:] - q[:-2]) / (2 * h)
    fd_a = (v[2:] - v[:-2]) / (2 * h)
    assert np.all(np.abs(fd_v - v[1:-1]) <= 1.01 * lim["j_max"] * h ** 2 / 6 + 1e-9)
    assert np.all(np.abs(fd_a - a[1:-1]) <= 1.01 * lim["j_max"] * h / 2 + 1e-9)
    assert np.all(np.abs(v) <= lim["v_max"] + 1e-9) and np.all(np.abs(a) <= lim["a_max"] + 1e-9)
    assert np.all(np.abs(v[[0, -1]]) < 1e-12) and np.all(np.abs(a[[0, -1]]) < 1e-12)
    urdf = pin.buildModelFromUrdf(str(urdfs[name]))
    idx = [urdf.joints[urdf.getJointId(j)].idx_q for j in joints]
    lo, hi = urdf.lowerPositionLimit[idx], urdf.upperPositionLimit[idx]
    vel = urdf.velocityLimit[[urdf.joints[urdf.getJointId(j)].idx_v for j in joints]]
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
    assert np.all(np.abs(v) <= vel + 1e-9)


@pytest.mark.parametrize("extra, says", [
    (["--end-effector", "r_hand=no_such_frame"], "no frame named 'no_such_frame'"),
    (["--end-effector", "left_arm=panda_hand_tcp"], "left_arm is not an end effector"),
    (["--object", "cube=0.1,0.2,0.3"], "cube is not an object of the model"),
    (["--object", "pan=0.1,0.2"], "three finite numbers"),
    (["--start", "elbow=0.3"], "elbow: no such joint"),
    (["--solver", "simplex"], "unknown backend"),
    (["--max-jerk", "-1"], "--max-jerk"),
])
def test_bad_input_is_one_line_exit_2_and_no_output(runs, tmp_path, capsys, extra, says) -> None:
    root, _ = runs
    out = tmp_path / "out"
    code = main(["reproduce", str(root / "F" / "model.npz"), "--robot", str(erd(PANDA)),
                 "--end-effector", "r_hand=panda_hand_tcp", "--out", str(out), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and says in err[0], err
    assert not out.exists()


def test_a_file_that_is_not_a_model_is_refused(tmp_path, capsys) -> None:
    bad = tmp_path / "m.npz"
    bad.write_text("not a model")
    code = main(["reproduce", str(bad), "--robot", "hoap2", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "m.npz" in err[0]
    assert not (tmp_path / "o").exists()


def test_no_end_effector_left_is_an_error(runs, tmp_path, capsys) -> None:
    root, _ = runs
    code = main(["reproduce", str(root / "F" / "model.npz"), "--robot", str(erd(PANDA)),
                 "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--end-effector" in err[0]


def test_a_model_without_hand_signals_is_refused(tmp_path, capsys) -> None:
    from synthetic_demos import synthetic_set

    from oc_imitation.model import learn
    path = tmp_path / "m.npz"
    learn(synthetic_set(seed=1, n_demos=3), max_states=3).save(path)
    code = main(["reproduce", str(path), "--robot", "hoap2", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "no hand or relative signals" in err[0]
    assert not (tmp_path / "o").exists()


def test_a_chain_with_an_unbounded_joint_is_refused_in_one_line(runs, tmp_path, capsys) -> None:
    """PR2's arm rolls its forearm and wrist on unbounded (continuous) joints, which the
    controller cannot hold; its wheels and other joints outside the chain are locked first,
    so the message names only the arm's two."""
    root, _ = runs
    code = main(["reproduce", str(root / "F" / "model.npz"), "--robot",
                 str(erd("pr2_description/urdf/pr2.urdf")), "--end-effector",
                 "r_hand=r_gripper_tool_frame", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].endswith("not r_forearm_roll_joint, r_wrist_roll_joint (unbounded or multi-degree)")
    assert not (tmp_path / "o").exists()
