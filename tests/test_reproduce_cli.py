"""``oc-imitation reproduce`` on HOAP-2, the Panda and Baxter (issue 10's Done-when).

A model learnt from HOAP-2's simulated demonstrations is reproduced on robots no one here
wrote (``example-robot-data``). Independent checks: forward kinematics of each dispatched
``trajectory.csv`` by a robot loaded afresh from its URDF; the velocity and acceleration
columns against finite differences of the columns before them, at every sample, with the
error bounds that the jerk limit implies; the URDF's own limits.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from oc_imitation.cli import main
from oc_imitation.exceptions import RobotError
from oc_imitation.imitate.feasibility import MAX_LAG_S
from oc_imitation.imitate.reproduction import APPROACH
from oc_imitation.kinematics.robot import Robot, read_urdf
from oc_imitation.model import TaskModel
from oc_imitation.resources import robot_path
from oc_imitation.tasks.config import load_task
from tests.support.robots import BAXTER, PANDA, erd

#: Somewhere the Panda's hand reaches, and Baxter's two grippers (NOTES.md, measured).
PAN_FOR_PANDA = "0.5,0.0,0.25"
BALL_FOR_BAXTER = "0.75,0.0,0.1"


def _run(*argv: str) -> None:
    assert main(list(argv)) == 0


@pytest.fixture(scope="module")
def runs(tmp_path_factory, task_run):
    """The fondue and ball tasks' models (``run TASK``, once per session: conftest's
    ``task_run``), reproduced on each robot."""
    root = tmp_path_factory.mktemp("reproduce")
    out = {}
    for task, folder in (("fondue", "F"), ("ball", "B")):
        (root / folder).mkdir()
        shutil.copy(task_run(task)[0] / "model.npz", root / folder / "model.npz")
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
    by ``shift`` [s]: the approach from the start posture lasts a different time on each
    robot."""
    s = np.linspace(0.0, span, n)
    return np.column_stack([np.interp(t[-1] - s + shift, t, v) for v in np.atleast_2d(values.T)])


#: Largest time shift [s] allowed between two robots' dispatched trajectories when comparing
#: their hand paths: after its approach each follows the controller on its clock, so they
#: differ by how much longer than its steps each approach takes, and by a lag where the
#: controller's steps outrun the limits (measured over seeds 1-5 of fondue: best shifts
#: -0.01 to 0.16 s, the 0.16 s where HOAP-2's stream lags its controller by 0.16 s).
MAX_SHIFT = 0.2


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


def test_run_writes_the_model_and_reproduce_writes_four_files(runs) -> None:
    root, urdfs = runs
    assert TaskModel.load(root / "F" / "model.npz").objects_.keys() == {"pan"}
    for name in urdfs:
        assert {p.name for p in (root / name).iterdir()} == {
            "trajectory.csv", "reproduction.json", "reproduction.png", "scene.html"}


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
        assert info["infeasible_because"] == []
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
            assert np.ptp(axis) > 0.45 * 2 * p.radius
            # two full cycles at least in the last 85 % (4 crossings on the Panda since the
            # hands are measured with the tracker's noise, 5 of 6 expected before)
            assert _crossings(axis) >= 2 * p.turns - 2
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
        assert info["feasible"] and info["infeasible_because"] == []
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
def test_the_dispatched_stream_follows_the_controller_on_its_clock(runs, name) -> None:
    """After its approach (within the steps the task allows for it), the stream passes the
    controller's samples at their own period: it lasts the approach plus the remaining
    steps, and deviates from the samples by far less than a rad (it lagged by up to 0.5 s,
    0.57 rad on HOAP-2, when it followed the controller's first jump from rest)."""
    root, _ = runs
    info = _read(root / name)[2]
    sm = info["smoothing"]
    model = TaskModel.load(root / name.replace("fondue", "F").replace("ball", "B").split("-")[0]
                           / "model.npz")
    n_samples = int(round(model.duration_ * model.rate_hz_)) + 1
    assert sm["max_deviation_rad"] < 1e-2
    assert 1 <= sm["approach_samples"] <= np.ceil(APPROACH * n_samples)
    # the approach lasts what keeps the hands below the demonstrations' peak speed
    assert sm["approach_peak_hand_speed_m_s"] <= sm["approach_speed_bound_m_s"]
    assert sm["approach_speed_bound_m_s"] == sm["demonstrated_peak_hand_speed_m_s"]
    follow = (n_samples - 1 - sm["approach_samples"]) / model.rate_hz_
    # it ends on the controller's clock, late by no more than the lag it reports, which the
    # definition of feasible bounds (the acceleration and jerk limits may hold it back)
    late = sm["duration_s"] - (sm["approach_s"] + follow)
    sample = 1.0 / sm["rate_hz"] + 1e-9
    assert -sample <= late <= sm["max_lag_s"] + sample
    assert sm["max_lag_s"] <= MAX_LAG_S


@pytest.mark.parametrize("name", ["fondue-hoap2", "fondue-panda", "ball-hoap2", "ball-baxter"])
def test_trajectory_csv_is_dispatchable_at_every_sample(runs, name) -> None:
    """Uniform samples; velocity and acceleration columns agree with finite differences of the
    columns before them within the bounds the jerk limit implies (central differences err by
    at most j h^2 / 6 on the velocity and j h / 2 on the acceleration); |v|, |a| within the
    limits; at rest at both ends; positions within the URDF's limits."""
    root, urdfs = runs
    _assert_dispatchable(root / name, urdfs[name])


def _assert_dispatchable(folder: Path, urdf_path: Path) -> None:
    """The checks of :func:`test_trajectory_csv_is_dispatchable_at_every_sample` on one
    ``reproduce`` output folder."""
    header, table, info = _read(folder)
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
    urdf = pin.buildModelFromUrdf(str(urdf_path))
    idx = [urdf.joints[urdf.getJointId(j)].idx_q for j in joints]
    lo, hi = urdf.lowerPositionLimit[idx], urdf.upperPositionLimit[idx]
    for k, j in enumerate(joints):  # a continuous joint: (cos, sin) in Pinocchio, no range
        lo[k], hi[k] = info["continuous_joints"].get(j, (lo[k], hi[k]))
    vel = urdf.velocityLimit[[urdf.joints[urdf.getJointId(j)].idx_v for j in joints]]
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
    assert np.all((np.abs(v) <= vel + 1e-9) | (vel <= 0))  # 0: the URDF gives none


@pytest.mark.parametrize("extra, says", [
    (["--end-effector", "r_hand=no_such_frame"], "no frame named 'no_such_frame'"),
    (["--end-effector", "left_arm=panda_hand_tcp"], "left_arm is not an end effector"),
    (["--object", "cube=0.1,0.2,0.3"], "cube is not an object of the model"),
    (["--object", "pan=0.1,0.2"], "three finite numbers"),
    (["--start", "elbow=0.3"], "elbow: no such joint"),
    (["--solver", "simplex"], "unknown backend"),
    (["--max-jerk", "-1"], "--max-jerk"),
    (["--end-effector", "r_hand=panda_link8", "--end-effector", "l_hand=panda_link8"],
     "r_hand and l_hand would share frame 'panda_link8'"),
    (["--robot", "/no/such/arm.urdf"], "/no/such/arm.urdf: URDF file not found"),
    (["--robot", "hoap3"], "hoap3: no such URDF file, nor a shipped robot (hoap2"),
    (["--end-effector", "r_hand=panda_link0"], "no joint moves frame 'panda_link0' (for r_hand)"),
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
    from oc_imitation.model import learn
    from tests.support.synthetic_demos import synthetic_set
    path = tmp_path / "m.npz"
    learn(synthetic_set(seed=1, n_demos=3), max_states=3).save(path)
    code = main(["reproduce", str(path), "--robot", "hoap2", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "no hand or relative signals" in err[0]
    assert not (tmp_path / "o").exists()


def _gap_to_hoap2_stirring(runs, t: np.ndarray, path: np.ndarray) -> float:
    """RMS distance [m] between a hand path relative to the pan (times ``t`` [s], (n, 3)
    [m]) and HOAP-2's, over the last 85 % of the task, aligned in time (:func:`_aligned`)."""
    root, urdfs = runs
    t_h, x_h, info_h = _hands(root / "fondue-hoap2", urdfs["fondue-hoap2"])
    span = 0.85 * TaskModel.load(root / "F" / "model.npz").duration_

    def rms(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))

    hoap, other = _aligned((t_h, x_h[:, :3] - np.array(info_h["objects"]["pan"])), (t, path),
                           span, rms)
    return rms(hoap, other)


def test_continuous_joints_in_the_chain_are_held_within_limits_and_stir_the_same(
        runs, tmp_path, capsys) -> None:
    """PR2's arm rolls its forearm and wrist on continuous joints (Pinocchio: the (cos, sin)
    of each angle). They are made revolute within [-pi, pi] (the URDF gives no range) and
    said so on stderr and in reproduction.json; the wheels and other joints outside the
    chain are locked. Independent check: the hand's path by FK of trajectory.csv on PR2's
    own Pinocchio model, continuous joints and all, relative to the pan, is HOAP-2's
    stirring within a few mm."""
    root, urdfs = runs
    urdf = erd("pr2_description/urdf/pr2.urdf")
    out = tmp_path / "pr2"
    code = main(["reproduce", str(root / "F" / "model.npz"), "--robot", str(urdf),
                 "--end-effector", "r_hand=r_gripper_tool_frame", "--object",
                 "pan=0.6,-0.2,0.8", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 0
    header, table, info = _read(out)
    rolls = {"r_forearm_roll_joint", "r_wrist_roll_joint"}
    assert set(info["continuous_joints"]) == rolls
    for lo, hi in info["continuous_joints"].values():
        assert (lo, hi) == pytest.approx((-np.pi, np.pi))
    assert "continuous joint(s) held within limits: r_forearm_roll_joint [-3.14, 3.14] rad" in err
    n = (len(header) - 1) // 3
    for k, name in enumerate(header[1:1 + n]):
        if name in rolls:
            assert np.all(np.abs(table[:, 1 + k]) <= np.pi + 1e-9)
    full = pin.buildModelFromUrdf(str(urdf))
    data, hand = full.createData(), full.getFrameId("r_gripper_tool_frame")
    assert {full.joints[full.getJointId(j)].nq for j in rolls} == {2}  # (cos, sin)
    q = pin.neutral(full)
    for name, value in info["locked_joints"].items():
        j = full.joints[full.getJointId(name)]
        if j.nq == 1:
            q[j.idx_q] = value
        else:
            q[j.idx_q:j.idx_q + 2] = np.cos(value), np.sin(value)
    path = []
    for row in table:
        for k, name in enumerate(header[1:1 + n]):
            j = full.joints[full.getJointId(name)]
            if j.nq == 1:
                q[j.idx_q] = row[1 + k]
            else:
                q[j.idx_q:j.idx_q + 2] = np.cos(row[1 + k]), np.sin(row[1 + k])
        pin.framesForwardKinematics(full, data, q)
        path.append(data.oMf[hand].translation - np.array(info["objects"]["pan"]))
    gap = _gap_to_hoap2_stirring(runs, table[:, 0], np.array(path))
    assert gap < 6e-3, f"RMS {gap * 1e3:.1f} mm"


def test_a_chain_with_a_multi_degree_joint_is_refused(tmp_path) -> None:
    """A planar joint (three degrees of freedom) in the hand's chain is refused by name."""
    urdf = tmp_path / "planar.urdf"
    urdf.write_text("""<robot name="p"><link name="base"/><link name="a"/><link name="hand"/>
<joint name="slide" type="planar"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/></joint>
<joint name="j" type="revolute"><parent link="a"/><child link="hand"/><origin xyz="0.3 0 0"/>
<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>""")
    with pytest.raises(RobotError) as info:
        Robot.from_urdf(urdf, ["hand"])
    assert "not slide (more than one degree of freedom)" in str(info.value)


def test_a_urdf_whose_joint_and_link_share_a_name_reproduces(runs, tmp_path) -> None:
    """SO-100 names both its last link and the jaw's joint ``gripper`` (Pinocchio then finds
    two frames of that name and refuses to lock the jaw). The link plays the hand, the jaw
    is locked, and the hand's path relative to the pan (by FK of trajectory.csv on the URDF
    read afresh, the link's frame asked for by type) is HOAP-2's stirring within a few mm."""
    root, urdfs = runs
    urdf = erd("so_arm_description/urdf/so100.urdf")
    out = tmp_path / "so100"
    _run("reproduce", str(root / "F" / "model.npz"), "--robot", str(urdf), "--end-effector",
         "r_hand=gripper", "--object", "pan=0.0,-0.293,0.223", "--out", str(out))
    header, table, info = _read(out)
    assert "gripper" in info["locked_joints"] and "gripper" not in info["joints"]
    full = pin.buildModelFromUrdf(str(urdf))
    data, hand = full.createData(), full.getFrameId("gripper", pin.FrameType.BODY)
    n = (len(header) - 1) // 3
    q = pin.neutral(full)
    q[full.joints[full.getJointId("gripper")].idx_q] = info["locked_joints"]["gripper"]
    path = []
    for row in table:
        for k, name in enumerate(header[1:1 + n]):
            q[full.joints[full.getJointId(name)].idx_q] = row[1 + k]
        pin.framesForwardKinematics(full, data, q)
        path.append(data.oMf[hand].translation - np.array(info["objects"]["pan"]))
    gap = _gap_to_hoap2_stirring(runs, table[:, 0], np.array(path))
    assert gap < 6e-3, f"RMS {gap * 1e3:.1f} mm"


def test_a_model_file_given_as_the_robot_is_refused(runs, tmp_path, capsys) -> None:
    root, _ = runs
    model = str(root / "F" / "model.npz")
    code = main(["reproduce", model, "--robot", model, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and f"{model}:" in err[0] and "URDF does not parse" in err[0]
    assert not (tmp_path / "o").exists()


def test_mesh_paths_that_do_not_resolve_change_nothing(runs, tmp_path) -> None:
    """The Panda's URDF with its package:// meshes pointed at a package that exists nowhere
    gives the same reproduction (meshes are not read)."""
    root, _ = runs
    text = erd(PANDA).read_text().replace("package://example-robot-data", "package://nowhere")
    assert "package://nowhere" in text
    (tmp_path / "panda.urdf").write_text(text)
    _run("reproduce", str(root / "F" / "model.npz"), "--robot", str(tmp_path / "panda.urdf"),
         "--end-effector", "r_hand=panda_hand_tcp", "--object", f"pan={PAN_FOR_PANDA}",
         "--out", str(tmp_path / "o"))
    assert _read(tmp_path / "o")[1].shape == _read(root / "fondue-panda")[1].shape
    np.testing.assert_allclose(_read(tmp_path / "o")[1], _read(root / "fondue-panda")[1])


def test_a_stream_that_cannot_follow_the_controller_is_warned_of(runs, tmp_path, capsys) -> None:
    """An acceleration limit far below what the controller's steps need: the run succeeds,
    one stderr line warns of the deviation it reports, and the stream lasts longer. (At
    2 rad/s^2 fondue on HOAP-2 deviates by 0.25 rad, five times the warning's 0.05 rad, and
    lasts 19 s instead of 7 s; 0.2 rad/s^2 made a 544 s stream whose scene took a minute.)"""
    root, _ = runs
    code = main(["reproduce", str(root / "F" / "model.npz"), "--robot", "hoap2",
                 "--max-acceleration", "2", "--out", str(tmp_path / "o"), "--json"])
    captured = capsys.readouterr()
    info = json.loads(captured.out)
    warned = [line for line in captured.err.splitlines() if "warning" in line]
    sm = info["smoothing"]
    assert code == 0 and sm["max_deviation_rad"] > 0.05 and sm["max_lag_s"] > 0
    assert len(warned) == 1 and f"{sm['max_deviation_rad']:.3f} rad" in warned[0]
    assert sm["duration_s"] > _read(root / "fondue-hoap2")[2]["smoothing"]["duration_s"]
    assert "warning" not in (root / "fondue-hoap2" / "reproduction.json").read_text()


def _hand_demos(folder: Path, seed: int = 3) -> list[np.ndarray]:
    """Four demonstrations written by hand: ``t`` and the hand's x, y, z at 50 Hz (a
    horizontal figure of eight rising 5 cm, in front of the Panda), 2 mm of noise."""
    folder.mkdir()
    (folder / "signals.toml").write_text("rate_hz = 50.0\n" + "".join(
        f"\n[signals.r_hand_{a}]\ngroup = \"hand\"\n" for a in "xyz"))
    rng, demos = np.random.default_rng(seed), []
    for k in range(4):
        t = np.arange(0.0, 3.0 + 0.2 * k + 1e-9, 0.02)
        u = t / t[-1]
        x = np.column_stack([0.45 + 0.08 * np.sin(2 * np.pi * u), 0.05 * np.sin(4 * np.pi * u),
                             0.35 + 0.05 * u]) + rng.normal(0.0, 0.002, (len(t), 3))
        np.savetxt(folder / f"demo{k}.csv", np.column_stack([t, x]), delimiter=",",
                   header="t,r_hand_x,r_hand_y,r_hand_z", comments="", fmt="%.6f")
        demos.append(x)
    return demos


def test_demonstrations_written_by_hand_are_learnt_and_reproduced_on_the_panda(tmp_path) -> None:
    """CSVs of a hand's positions only (no joints, no objects) -> learn -> reproduce on the
    Panda: the hand's path by FK of trajectory.csv, after the approach, is the demonstrations'
    mean path in normalised time within 1 cm."""
    demos = _hand_demos(tmp_path / "demos")
    _run("learn", str(tmp_path / "demos"), "--out", str(tmp_path / "m.npz"))
    _run("reproduce", str(tmp_path / "m.npz"), "--robot", str(erd(PANDA)),
         "--end-effector", "r_hand=panda_hand_tcp", "--out", str(tmp_path / "o"))
    t, x, info = _hands(tmp_path / "o", erd(PANDA))
    sm = info["smoothing"]
    assert info["feasible"] and sm["max_deviation_rad"] < 1e-2
    assert info["dropped_signals"] == []
    s = np.linspace(0.15, 1.0, 200)  # normalised time, after the approach
    mean = np.mean([np.column_stack([np.interp(s, np.linspace(0, 1, len(d)), d[:, a])
                                     for a in range(3)]) for d in demos], axis=0)
    # the controller's clock: step k0 at the approach's end, then one step per 1/50 s
    steps = sm["approach_samples"] + (t - sm["approach_s"]) * 50.0
    moved = steps / steps[-1]
    got = np.column_stack([np.interp(s, moved, x[:, a]) for a in range(3)])
    gap = np.sqrt(np.mean(np.sum((got - mean) ** 2, axis=1)))
    # measured 5.6 mm (GMR through 11 states rounds the figure's corners)
    assert gap < 1e-2, f"RMS {gap * 1e3:.1f} mm from the demonstrations' mean"
    assert np.ptp(got[:, 0]) > 0.12  # the 16 cm figure of eight is kept, not averaged away


def test_an_end_effector_given_no_frame_is_dropped(runs, tmp_path) -> None:
    """iCub has frames called r_hand and l_hand, so both of fondue's hands would go to it, the
    left one to where HOAP-2's was (out of iCub's reach); ``l_hand=`` drops it and its
    signals, and the right hand stirs in the pan placed in front of it."""
    root, _ = runs
    _run("reproduce", str(root / "F" / "model.npz"), "--robot",
         str(erd("icub_description/robots/icub.urdf")), "--end-effector", "l_hand=",
         "--object", "pan=-0.277,0.300,0.043", "--out", str(tmp_path / "o"))
    info = _read(tmp_path / "o")[2]
    assert info["end_effectors"] == {"r_hand": "r_hand"}
    assert {f"l_hand_{a}" for a in "xyz"} <= set(info["dropped_signals"])
    assert info["feasible"] and info["hand_error_mm"]["r_hand"] < 1.0
    assert info["smoothing"]["max_deviation_rad"] < 1e-2


@pytest.mark.parametrize("urdf, frame", [
    # velocity="1000" on every joint: Ruckig's first step fails on the last, tiny segments
    ("finger_edu_description/robots/finger_edu.urdf", "finger_tip_link"),
    # a chain of one joint: Pinocchio returns its 6 x 1 frame Jacobian as a vector
    ("laikago_description/urdf/laikago.urdf", "FR_thigh_shoulder"),
    # continuous joints with no <limit> at all: no range and no velocity limit
    ("double_pendulum_description/urdf/double_pendulum_continuous.urdf", "link2"),
])
def test_odd_urdfs_reproduce_to_a_dispatchable_stream(runs, tmp_path, urdf, frame) -> None:
    """Robots of example-robot-data that crashed ``reproduce`` (a traceback or a Ruckig
    failure): each gives a stream within its limits; a joint without a velocity limit gets
    the controller's own fastest speed of it (finite and > 0)."""
    root, _ = runs
    out = tmp_path / "odd"
    _run("reproduce", str(root / "F" / "model.npz"), "--robot", str(erd(urdf)),
         "--end-effector", f"r_hand={frame}", "--end-effector", "l_hand=", "--out", str(out))
    _assert_dispatchable(out, erd(urdf))
    v_max = np.array(list(_read(out)[2]["smoothing"]["v_max"].values()))
    assert np.all(np.isfinite(v_max) & (v_max > 0))
