"""``reproduce`` made safe to send (docs/safety.md): one ``feasible`` with its reasons, a start
from the robot's posture, an approach no faster than the demonstrations, a speed scale, limits
from a MoveIt file.

Independent checks: forward kinematics of each ``trajectory.csv`` by the Panda loaded afresh
from its URDF; speeds by finite differences of the dispatched positions; the demonstrations'
speed from the figure they were drawn from.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from oc_imitation.cli import main
from oc_imitation.imitate.feasibility import MAX_LAG_S
from tests.support.robots import PANDA, erd
from tests.test_reproduce_cli import _hand_demos, _read


def _hand_path(folder: Path, frame: str = "panda_hand_tcp") -> tuple[np.ndarray, np.ndarray]:
    """Time [s] and the Panda's ``frame`` positions (n, 3) [m] by FK of trajectory.csv on the
    URDF read afresh (the fingers at their locked values).
    """
    header, table, info = _read(folder)
    model = pin.buildModelFromUrdf(str(erd(PANDA)))
    data, fid = model.createData(), model.getFrameId(frame)
    q = pin.neutral(model)
    for name, value in info["locked_joints"].items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    n = (len(header) - 1) // 3
    idx = [model.joints[model.getJointId(j)].idx_q for j in header[1:1 + n]]
    path = []
    for row in table:
        q[idx] = row[1:1 + n]
        pin.framesForwardKinematics(model, data, q)
        path.append(data.oMf[fid].translation.copy())
    return table[:, 0], np.array(path)


@pytest.fixture(scope="module")
def eight(tmp_path_factory) -> Path:
    """A model of the hand-drawn figure of eight (tests/test_reproduce_cli.py), learnt once."""
    root = tmp_path_factory.mktemp("eight")
    _hand_demos(root / "demos")
    assert main(["learn", str(root / "demos"), "--out", str(root / "m.npz")]) == 0
    return root / "m.npz"


def _reproduce(model: Path, out: Path, *extra: str) -> int:
    return main(["reproduce", str(model), "--robot", str(erd(PANDA)), "--end-effector",
                 "r_hand=panda_hand_tcp", "--out", str(out), *extra])


def _figure_peak_speed() -> float:
    """Peak speed [m/s] of the figure of eight the demonstrations were drawn from (no noise),
    over the four durations of :func:`_hand_demos`, by finite differences at 1 kHz.
    """
    peaks = []
    for k in range(4):
        t = np.arange(0.0, 3.0 + 0.2 * k + 1e-9, 0.001)
        u = t / t[-1]
        x = np.column_stack([0.08 * np.sin(2 * np.pi * u), 0.05 * np.sin(4 * np.pi * u),
                             0.05 * u])
        peaks.append(np.linalg.norm(np.diff(x, axis=0), axis=1).max() / 0.001)
    return float(max(peaks))


def _posture_away(distance: float) -> dict[str, float]:
    """A Panda arm posture whose hand is ``distance`` [m] (within 2 cm) from the figure's
    start (0.45, 0, 0.35), drawn from a seeded uniform sample within 1 rad of the middle of
    the joint ranges (an ordinary posture, not a contorted one the hand cannot leave).
    """
    model = pin.buildModelFromUrdf(str(erd(PANDA)))
    data, fid = model.createData(), model.getFrameId("panda_hand_tcp")
    rng = np.random.default_rng(0)
    arm = [f"panda_joint{k}" for k in range(1, 8)]
    idx = [model.joints[model.getJointId(j)].idx_q for j in arm]
    for _ in range(2000):
        q = pin.neutral(model)
        lo, hi = model.lowerPositionLimit[idx], model.upperPositionLimit[idx]
        q[idx] = np.clip(0.5 * (lo + hi) + rng.uniform(-1.0, 1.0, len(idx)), lo, hi)
        pin.framesForwardKinematics(model, data, q)
        hand = data.oMf[fid].translation
        if hand[2] > 0.2 and abs(np.linalg.norm(hand - [0.45, 0.0, 0.35]) - distance) < 0.02:
            return {j: float(q[i]) for j, i in zip(arm, idx)}
    raise AssertionError("no such posture in 2000 draws")


def _approach_peak(t: np.ndarray, x: np.ndarray, until: float) -> float:
    inside = t <= until + 1e-9
    return float(np.linalg.norm(np.diff(x[inside], axis=0), axis=1).max() / np.diff(t).mean())


def test_a_start_half_a_metre_away_is_approached_no_faster_than_the_demonstrations(
        eight, tmp_path) -> None:
    """From a recorded posture 0.5 m from the task (a JSON joint state), the stream starts at
    that posture, and the hand's peak speed over the approach (FK of trajectory.csv) is at
    most the demonstrated figure's peak speed; with a loose --approach-speed the same start
    is approached several times faster (so the bound is what holds it).
    """
    start = _posture_away(0.5)
    (tmp_path / "state.json").write_text(json.dumps(start))
    assert _reproduce(eight, tmp_path / "g", "--start-from", str(tmp_path / "state.json")) == 0
    header, table, info = _read(tmp_path / "g")
    first = dict(zip(header[1:], table[0, 1:]))
    assert all(first[j] == pytest.approx(v, abs=1e-9) for j, v in start.items())
    t, x = _hand_path(tmp_path / "g")
    sm = info["smoothing"]
    assert np.linalg.norm(x[0] - [0.45, 0.0, 0.35]) == pytest.approx(0.5, abs=0.03)
    gentle = _approach_peak(t, x, sm["approach_s"])
    assert gentle <= _figure_peak_speed(), (gentle, _figure_peak_speed())
    assert info["feasible"], info["infeasible_because"]
    assert _reproduce(eight, tmp_path / "f", "--start-from", str(tmp_path / "state.json"),
                      "--approach-speed", "100") == 0
    t_f, x_f = _hand_path(tmp_path / "f")
    fast = _approach_peak(t_f, x_f, _read(tmp_path / "f")[2]["smoothing"]["approach_s"])
    assert fast > 3 * gentle


def test_a_csv_posture_row_is_the_start(eight, tmp_path) -> None:
    """A joint-state log as CSV: its last row is the start; a joint the URDF lacks is one
    line naming the file, exit 2, no output.
    """
    start = _posture_away(0.3)
    rows = ["t," + ",".join(start), "0.0," + ",".join("0.1" for _ in start),
            "0.1," + ",".join(repr(v) for v in start.values())]
    (tmp_path / "log.csv").write_text("\n".join(rows) + "\n")
    assert _reproduce(eight, tmp_path / "o", "--start-from", str(tmp_path / "log.csv")) == 0
    header, table, _ = _read(tmp_path / "o")
    first = dict(zip(header[1:], table[0, 1:]))
    assert all(first[j] == pytest.approx(v, abs=1e-9) for j, v in start.items())
    (tmp_path / "bad.json").write_text(json.dumps({"elbow": 0.3}))
    code = _reproduce(eight, tmp_path / "b", "--start-from", str(tmp_path / "bad.json"))
    assert code == 2 and not (tmp_path / "b").exists()


def test_speed_scale_doubles_the_duration_and_halves_the_joint_speeds(eight, tmp_path) -> None:
    """--speed-scale 0.5, measured on trajectory.csv: the duration doubles (within a sample)
    and every joint's peak speed (finite differences of its positions) halves.
    """
    assert _reproduce(eight, tmp_path / "full") == 0
    assert _reproduce(eight, tmp_path / "half", "--speed-scale", "0.5") == 0
    durations, speeds = [], []
    for name in ("full", "half"):
        header, table, _ = _read(tmp_path / name)
        n = (len(header) - 1) // 3
        t, q = table[:, 0], table[:, 1:1 + n]
        durations.append(t[-1])
        speeds.append(np.abs(np.diff(q, axis=0)).max(axis=0) / np.diff(t).mean())
    h = np.diff(_read(tmp_path / "full")[1][:, 0]).mean()
    assert abs(durations[1] - 2 * durations[0]) <= 2 * h
    moving = speeds[0] > 1e-3
    np.testing.assert_allclose(speeds[1][moving], 0.5 * speeds[0][moving], rtol=0.02)


def test_a_moveit_limits_file_bounds_the_stream(eight, tmp_path) -> None:
    """A joint_limits.yaml: a flagged acceleration limit holds on trajectory.csv (finite
    differences of the velocity column); an unflagged one is not used; a velocity above the
    URDF's is held to the URDF's. A malformed file: one line naming it, exit 2.
    """
    (tmp_path / "joint_limits.yaml").write_text(
        "joint_limits:\n"
        "  panda_joint1: {has_velocity_limits: true, max_velocity: 99.0,\n"
        "                 has_acceleration_limits: true, max_acceleration: 0.8}\n"
        "  panda_joint2: {has_acceleration_limits: false, max_acceleration: 0.01,\n"
        "                 has_jerk_limits: true, max_jerk: 40.0}\n")
    assert _reproduce(eight, tmp_path / "o", "--limits", str(tmp_path / "joint_limits.yaml")) == 0
    header, table, info = _read(tmp_path / "o")
    sm = info["smoothing"]
    assert sm["a_max"]["panda_joint1"] == 0.8 and sm["j_max"]["panda_joint2"] == 40.0
    assert sm["a_max"]["panda_joint2"] == 7.5  # has_acceleration_limits: false
    urdf = pin.buildModelFromUrdf(str(erd(PANDA)))
    assert sm["v_max"]["panda_joint1"] == pytest.approx(urdf.velocityLimit[0])
    n = (len(header) - 1) // 3
    k = header.index("panda_joint1_vel")
    acc = np.diff(table[:, k]) / np.diff(table[:, 0])
    assert np.abs(acc).max() <= 0.8 * 1.01
    assert info["joint_types"]["panda_joint1"] == {"type": "revolute", "unit": "rad"}
    assert len(info["joint_types"]) == n
    (tmp_path / "bad.yaml").write_text("joint_limits:\n  panda_joint1: {has_jerk_limits: true}\n")
    code = _reproduce(eight, tmp_path / "b", "--limits", str(tmp_path / "bad.yaml"))
    assert code == 2 and not (tmp_path / "b").exists()


def test_an_object_out_of_reach_is_not_feasible_with_its_distance(task_run, tmp_path,
                                                                  capsys) -> None:
    """The fondue pan 2.5 m in front of the Panda (whose hand reaches about 1.2 m from its
    base): not feasible, one stderr line with the reason and a miss of at least the 1.3 m
    the pan lies beyond any reach; --strict exits 3 and still writes every output.
    """
    model = tmp_path / "fondue.npz"
    shutil.copy(task_run("fondue")[0] / "model.npz", model)
    code = _reproduce(model, tmp_path / "o", "--object", "pan=2.5,0.0,0.25", "--strict")
    err = [line for line in capsys.readouterr().err.splitlines() if "NOT feasible" in line]
    info = _read(tmp_path / "o")[2]
    assert code == 3 and len(err) == 1 and not info["feasible"]
    reach = [r for r in info["infeasible_because"] if r.startswith("r_hand: pan out of reach by")]
    assert len(reach) == 1 and reach[0] in err[0]
    assert int(reach[0].split(" by ")[1].split()[0]) >= 1300
    assert {p.name for p in (tmp_path / "o").iterdir()} >= {"trajectory.csv", "scene.html"}


def test_a_stream_that_lags_is_not_feasible(task_run, tmp_path, capsys) -> None:
    """Fondue on HOAP-2 under a 2 rad/s^2 acceleration limit: the stream falls behind its
    controller by more than the documented bound; the reason gives the lag, and the stream
    is longer than its approach plus the controller's steps by at least that bound.
    """
    model = tmp_path / "fondue.npz"
    shutil.copy(task_run("fondue")[0] / "model.npz", model)
    code = main(["reproduce", str(model), "--robot", "hoap2", "--max-acceleration", "2",
                 "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    info = _read(tmp_path / "o")[2]
    sm = info["smoothing"]
    assert code == 0 and not info["feasible"] and sm["max_lag_s"] > MAX_LAG_S
    lag = [r for r in info["infeasible_because"] if r.startswith("the stream lags")]
    assert lag == [f"the stream lags {sm['max_lag_s']:.1f} s (at most {MAX_LAG_S:g} s)"]
    assert "NOT feasible: " in err and lag[0] in err
    from oc_imitation.model import TaskModel
    m = TaskModel.load(model)
    steps = (int(round(m.duration_ * m.rate_hz_)) - sm["approach_samples"]) / m.rate_hz_
    assert sm["duration_s"] - sm["approach_s"] - steps > MAX_LAG_S


UR5 = "ur_description/urdf/ur5_joint_limited_robot.urdf"
UR10 = "ur_description/urdf/ur10_joint_limited_robot.urdf"
UR_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
             "wrist_2_joint", "wrist_3_joint"]


def _ur5_demos(folder: Path, seed: int = 5) -> None:
    """Four demonstrations recorded on a UR5: its six joints and its tool0 position (FK on the
    UR5's URDF), a slow sweep of the shoulder and the elbow, joint noise 2 mrad."""
    folder.mkdir()
    (folder / "signals.toml").write_text("rate_hz = 50.0\n" + "".join(
        f"\n[signals.{j}]\ngroup = \"joint\"\n" for j in UR_JOINTS) + "".join(
        f"\n[signals.r_hand_{a}]\ngroup = \"hand\"\n" for a in "xyz"))
    model = pin.buildModelFromUrdf(str(erd(UR5)))
    data, fid = model.createData(), model.getFrameId("tool0")
    rng = np.random.default_rng(seed)
    for k in range(4):
        t = np.arange(0.0, 3.0 + 0.2 * k + 1e-9, 0.02)
        u = t / t[-1]
        q = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0]) + np.column_stack(
            [0.4 * np.sin(np.pi * u), 0.2 * np.sin(2 * np.pi * u), -0.3 * np.sin(np.pi * u),
             np.zeros_like(u), np.zeros_like(u), np.zeros_like(u)])
        q = q + rng.normal(0.0, 0.002, q.shape)
        x = []
        for row in q:
            pin.framesForwardKinematics(model, data, row)
            x.append(data.oMf[fid].translation.copy())
        header = "t," + ",".join(UR_JOINTS) + ",r_hand_x,r_hand_y,r_hand_z"
        np.savetxt(folder / f"demo{k}.csv", np.column_stack([t, q, np.array(x)]),
                   delimiter=",", header=header, comments="", fmt="%.6f")


def _ur10_posture_at(q_ur5: np.ndarray) -> dict[str, float]:
    """A UR10 posture whose tool0 is where the UR5's is at ``q_ur5`` (damped least squares
    from the same angles, to 1e-9 m): the UR10 standing at the task's start."""
    ur5, ur10 = (pin.buildModelFromUrdf(str(erd(u))) for u in (UR5, UR10))
    d5, d10 = ur5.createData(), ur10.createData()
    pin.framesForwardKinematics(ur5, d5, q_ur5)
    target, fid = d5.oMf[ur5.getFrameId("tool0")].translation.copy(), ur10.getFrameId("tool0")
    q = np.array(q_ur5, dtype=float)
    for _ in range(200):
        pin.framesForwardKinematics(ur10, d10, q)
        e = target - d10.oMf[fid].translation
        J = pin.computeFrameJacobian(ur10, d10, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(3), e)
    assert np.linalg.norm(e) < 1e-9
    return {ur10.names[j]: float(q[j - 1]) for j in range(1, ur10.njoints)}


@pytest.fixture(scope="module")
def ur5_model(tmp_path_factory) -> Path:
    """A model learnt from :func:`_ur5_demos` with ``learn --robot`` the UR5."""
    root = tmp_path_factory.mktemp("ur5")
    _ur5_demos(root / "demos")
    assert main(["learn", str(root / "demos"), "--robot", str(erd(UR5)),
                 "--out", str(root / "m.npz")]) == 0
    return root / "m.npz"


def test_a_ur5_model_on_a_ur10_drops_its_joint_signals_and_keeps_its_hand_path(
        ur5_model, tmp_path, capsys) -> None:
    """The UR5's model records its robot; on a UR10 (the same joint names, longer links),
    started with its hand at the task's start: with --joint-signals drop no warning, the
    joint signals listed as dropped, the hand's path (FK of trajectory.csv on the UR10 read
    afresh), on the controller's clock after the approach, within 5 mm RMS of the model's
    retrieved path, the stream within the lag bound; with keep (the default) one warning
    names the joints whose geometry differs, and the UR5's angles fought for on the UR10
    make the stream lag: not feasible."""
    from oc_imitation.imitate.reproduction import APPROACH
    from oc_imitation.model import TaskModel

    model = TaskModel.load(ur5_model)
    assert model.robot_["name"] == "ur5" and set(UR_JOINTS) <= set(model.robot_["joints"])
    capsys.readouterr()
    (tmp_path / "start.json").write_text(json.dumps(
        _ur10_posture_at(np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0]))))
    argv = ["reproduce", str(ur5_model), "--robot", str(erd(UR10)), "--end-effector",
            "r_hand=tool0", "--start-from", str(tmp_path / "start.json")]
    assert main([*argv, "--joint-signals", "drop", "--out", str(tmp_path / "drop")]) == 0
    assert "geometry" not in capsys.readouterr().err
    header, table, info = _read(tmp_path / "drop")
    assert set(UR_JOINTS) <= set(info["dropped_signals"])
    assert info["smoothing"]["max_lag_s"] <= MAX_LAG_S and info["feasible"]
    urdf = pin.buildModelFromUrdf(str(erd(UR10)))
    data, fid = urdf.createData(), urdf.getFrameId("tool0")
    n = (len(header) - 1) // 3
    idx = [urdf.joints[urdf.getJointId(j)].idx_q for j in header[1:1 + n]]
    q = pin.neutral(urdf)
    x = []
    for row in table:
        q[idx] = row[1:1 + n]
        pin.framesForwardKinematics(urdf, data, q)
        x.append(data.oMf[fid].translation.copy())
    x = np.array(x)
    sm, rate = info["smoothing"], model.rate_hz_
    n_samples = int(round(model.duration_ * rate)) + 1
    retrieved = model.retrieve(n_samples)
    names = [s.name for s in model.signals_]
    path = retrieved[:, [names.index(f"r_hand_{a}") for a in "xyz"]]
    steps = sm["approach_samples"] + (table[:, 0] - sm["approach_s"]) * rate
    after = (steps >= np.ceil(APPROACH * n_samples)) & (steps <= n_samples - 1)
    wanted = np.column_stack([np.interp(steps[after], np.arange(n_samples), path[:, a])
                              for a in range(3)])
    gap = float(np.sqrt(np.mean(np.sum((x[after] - wanted) ** 2, axis=1))))
    assert gap < 5e-3, f"RMS {gap * 1e3:.1f} mm from the model's hand path"
    assert main([*argv, "--out", str(tmp_path / "keep")]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if "geometry" in line]
    assert len(warned) == 1 and "ur5's" in warned[0] and "elbow_joint" in warned[0]
    kept = _read(tmp_path / "keep")[2]
    assert not {"shoulder_pan_joint", "elbow_joint"} & set(kept["dropped_signals"])
    assert not kept["feasible"] and any(r.startswith("the stream lags")
                                        for r in kept["infeasible_because"])


def test_a_prismatic_joint_is_in_m_with_its_own_default_limits(tmp_path) -> None:
    """A lifting column (prismatic) and a revolute joint: their kinds and units, and the
    stream's default acceleration and jerk limits by kind (m/s^2 and m/s^3 for the column)."""
    from oc_imitation.kinematics.limits_file import (
        PRISMATIC_ACCELERATION,
        PRISMATIC_JERK,
        REVOLUTE_ACCELERATION,
        REVOLUTE_JERK,
        UNITS,
        joint_kinds,
    )
    from oc_imitation.kinematics.robot import Robot
    from oc_imitation.smoothing import smooth

    urdf = tmp_path / "lift.urdf"
    urdf.write_text("""<robot name="lift"><link name="base"/><link name="a"/><link name="hand"/>
<joint name="torso" type="prismatic"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
<limit lower="0" upper="0.35" effort="1" velocity="0.07"/></joint>
<joint name="arm" type="revolute"><parent link="a"/><child link="hand"/><origin xyz="0.3 0 0"/>
<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>""")
    robot = Robot.from_urdf(urdf, ["hand"])
    kinds = joint_kinds(robot.model, robot.joint_names)
    assert kinds == ["prismatic", "revolute"] and [UNITS[k] for k in kinds] == ["m", "rad"]
    u = np.linspace(0.0, 1.0, 30)[:, None]
    out = smooth(np.column_stack([0.1 + 0.05 * u, 0.2 * u]), robot)
    np.testing.assert_array_equal(out.a_max, [PRISMATIC_ACCELERATION, REVOLUTE_ACCELERATION])
    np.testing.assert_array_equal(out.j_max, [PRISMATIC_JERK, REVOLUTE_JERK])


@pytest.mark.parametrize("text, says", [
    ("joint_limits: [1, 2", "not YAML"),
    ("a: 1\n", "no 'joint_limits' mapping"),
    ("joint_limits:\n  j1: {has_velocity_limits: true, max_velocity: -1}\n",
     "joint_limits.j1.max_velocity"),
    ("joint_limits:\n  j1: {has_acceleration_limits: true, max_acceleration: .nan}\n",
     "joint_limits.j1.max_acceleration"),
])
def test_a_bad_limits_file_is_named_with_its_problem(tmp_path, text, says) -> None:
    from oc_imitation.exceptions import InputError
    from oc_imitation.kinematics.limits_file import read_joint_limits

    path = tmp_path / "joint_limits.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=says) as err:
        read_joint_limits(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize("name, text, says", [
    ("s.json", "[1, 2]", "one JSON object"),
    ("s.json", '{"j1": "fast"}', "j1: 'fast' is not a number"),
    ("s.json", '{"j1": NaN}', "finite number"),
    ("s.csv", "j1,j2\n", "a header row of joint names and a row of values"),
    ("s.csv", "j1,j2\n0.1\n", "the last row has 1 values for 2 columns"),
    ("s.yaml", "j1: 0.1", "is .json"),
])
def test_a_bad_posture_file_is_named_with_its_problem(tmp_path, name, text, says) -> None:
    from oc_imitation.exceptions import InputError
    from oc_imitation.kinematics.start_file import read_start_posture

    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(InputError, match=says) as err:
        read_start_posture(path)
    assert str(path) in str(err.value)
