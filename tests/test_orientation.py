"""End-effector orientation: the ``orientation`` signals (``<ee>_rot_<axis>``), their rows of
the controller, and ``--orientation hold`` for a model without them.

The pour (:mod:`tests.support.pour`): five demonstrations on the Panda in which the tool rolls
60 degrees over a cup that moves between them, reproduced with the cup elsewhere on the Panda
and on the UR5. Everything is judged on ``trajectory.csv`` by forward kinematics of a robot
loaded afresh from its URDF.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from oc_imitation.cli import main
from oc_imitation.demonstrations.dataset import Signal
from oc_imitation.demonstrations.kinds import FRAME_ROWS, Orientation, Recording, kind_of
from oc_imitation.kinematics.robot import Robot

from .support.cli import in_process
from .support.pour import (
    DURATION,
    RATE_HZ,
    TILT,
    TOOL,
    inverse_kinematics,
    pour_demos,
    relative_path,
    rotation,
    write_pour,
)
from .support.robots import PANDA, erd

UR5 = "ur_description/urdf/ur5_robot.urdf"
#: Where the cup is for the reproductions [m] (within the demonstrations' spread).
CUP = np.array([0.62, 0.05, 0.1])


def test_the_orientation_kind_parses_measures_and_names_its_rows(hoap2) -> None:
    sig = Signal("l_hand_rot_y", "orientation", 2 * np.pi, 0.01)
    assert isinstance(sig.kind, Orientation)
    assert (sig.end_effector, sig.parts.component, sig.axis, sig.relative_to) == (
        "l_hand", "y", None, None)
    assert sig.kind.label(sig.name, sig.parts) == "L rot y"
    for name in ("hand_rot_q", "_rot_x", "hand_x"):  # no component, no end effector, no tag
        assert not isinstance(kind_of(name, "orientation")[0], Orientation)
    rot = {"l_hand": np.arange(6.0).reshape(2, 3)}
    np.testing.assert_array_equal(
        sig.kind.measure(sig.name, sig.parts, Recording({}, {}, {}, "object", rot)), [1, 4])
    frames = {"l_hand": "l_hand"}
    # the kind asks for its rows: the robot stacks the orientation of the one oriented frame
    robot = sig.kind.equip(hoap2, frames, [sig, Signal("l_hand_x", "hand")])
    assert robot.orientations == ("l_hand",)
    assert sig.kind.equip(hoap2, frames, [Signal("l_hand_x", "hand")]) is hoap2
    # positions of both hands first, then the orientation of the one oriented frame
    assert robot.orientation_rows("l_hand") == slice(2 * FRAME_ROWS, 3 * FRAME_ROWS)
    assert sig.kind.task_row(sig.parts, robot, frames) == 2 * FRAME_ROWS + 1
    assert sig.kind.task_row(sig.parts, hoap2, frames) is None


@pytest.mark.parametrize("urdf, frame", [(PANDA, "panda_hand_tcp"), (UR5, "tool0")])
def test_orientation_rows_are_log3_and_their_jacobian_matches_finite_differences(
        urdf, frame) -> None:
    robot = Robot.from_urdf(erd(urdf), [frame]).with_orientations([frame])
    rng = np.random.default_rng(0)
    eps = 1e-6
    for _ in range(5):
        q = rng.uniform(np.maximum(robot.lower, -2.5), np.minimum(robot.upper, 2.5))
        x, J = robot.forward_and_jacobian(q)
        pin.framesForwardKinematics(robot.model, robot.data, q)
        R = robot.data.oMf[robot.model.getFrameId(frame)].rotation
        np.testing.assert_allclose(pin.exp3(x[3:]), R, atol=1e-9)
        assert np.linalg.norm(x[3:]) <= np.pi + 1e-9
        numeric = np.column_stack([(robot.forward(q + eps * e) - robot.forward(q - eps * e))
                                   / (2 * eps) for e in np.eye(robot.n)])
        np.testing.assert_allclose(J, numeric, atol=1e-6)
        xb, Jb = robot.forward_and_jacobian_batch(np.array([q, q]))
        np.testing.assert_allclose(xb[1], x)
        np.testing.assert_allclose(Jb[1], J)
        # seen from a reference rotation: log3(R_ref^T R), and its rows, by finite differences
        ref = pin.exp3(rng.normal(size=3))
        seen = robot.with_orientations([frame], {frame: ref})
        xs, Js = seen.forward_and_jacobian(q)
        np.testing.assert_allclose(pin.exp3(xs[3:]), ref.T @ R, atol=1e-9)
        numeric = np.column_stack([(seen.forward(q + eps * e) - seen.forward(q - eps * e))
                                   / (2 * eps) for e in np.eye(robot.n)])
        np.testing.assert_allclose(Js, numeric, atol=1e-6)


def _start(urdf: Path, frame: str, cup: np.ndarray) -> dict[str, float]:
    """A posture at the pour's first tool pose with the cup at ``cup`` (by inverse
    kinematics from the middle of the joint ranges): where the reproduction starts.
    """
    robot = Robot.from_urdf(urdf, [frame]).with_orientations([frame])
    first = np.r_[cup + relative_path(np.zeros(1))[0], pin.log3(rotation(0.0))]
    q = inverse_kinematics(robot, first[None], robot.middle())[0]
    return {name: float(value) for name, value in zip(robot.joint_names, q, strict=False)}


@pytest.fixture(scope="module")
def pour(tmp_path_factory):
    """The pour demonstrations, and the models learnt from them with and without the
    orientation signals (``root/with.npz``, ``root/without.npz``), and with them and the
    time-varying weights W(t) (``root/with-time-varying.npz``).
    """
    root = tmp_path_factory.mktemp("pour")
    demos = pour_demos(erd(PANDA))
    for name, orientation in (("with", True), ("without", False)):
        write_pour(root / name, demos, orientation)
        assert main(["learn", str(root / name), "--out", str(root / f"{name}.npz")]) == 0
    assert main(["learn", str(root / "with"), "--out", str(root / "with-time-varying.npz"),
                 "--weights", "time-varying"]) == 0
    return root, demos


def _fk(urdf: Path, frame: str, folder: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times (T,), tool positions (T, 3) [m] and rotations (T, 3, 3) of ``trajectory.csv``."""
    summary = json.loads((folder / "reproduction.json").read_text())
    table = np.loadtxt(folder / "trajectory.csv", delimiter=",", skiprows=1)
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    fid = model.getFrameId(frame)
    q = pin.neutral(model)
    for name, value in summary["locked_joints"].items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    cols = [model.joints[model.getJointId(j)].idx_q for j in summary["joints"]]
    p, R = [], []
    for row in table:
        q[cols] = row[1:1 + len(cols)]
        pin.framesForwardKinematics(model, data, q)
        p.append(data.oMf[fid].translation.copy())
        R.append(data.oMf[fid].rotation.copy())
    return table[:, 0], np.array(p), np.array(R)


def _phase(folder: Path, t: np.ndarray) -> np.ndarray:
    """Phase in [0, 1] of the demonstrations at each time t of ``trajectory.csv``: the stream
    follows the controller's samples on their clock from the approach's end.
    """
    sm = json.loads((folder / "reproduction.json").read_text())["smoothing"]
    delay = sm["approach_s"] - sm["approach_samples"] / RATE_HZ
    return np.clip((t - delay) / DURATION, 0.0, 1.0)


def _mean_profile(demos, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The demonstrations' mean tool rotation (T, 3, 3) and mean path relative to the cup
    (T, 3) [m] at ``phase``, each demonstration time-normalised.
    """
    def at(d, values):
        return np.column_stack([np.interp(phase, d.t / d.t[-1], v) for v in values.T])
    r = np.mean([at(d, d.rotation) for d in demos], axis=0)  # all within 60 degrees
    rel = np.mean([at(d, d.position - d.cup) for d in demos], axis=0)
    return np.array([pin.exp3(v) for v in r]), rel


def _angle_deg(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Angle [deg] of the rotation between each pair of A and B (T, 3, 3)."""
    return np.degrees([np.linalg.norm(pin.log3(a.T @ b)) for a, b in zip(A, B, strict=False)])


#: The Panda's joint acceleration [rad/s^2] and jerk [rad/s^3] limits as Franka documents them
#: (joints 1-7): the pour's roll needs more from the wrist than the default limits, which are
#: the smallest of these for every joint.
PANDA_LIMITS = {f"panda_joint{k + 1}": (a, j) for k, (a, j) in enumerate(
    zip((15, 7.5, 10, 12.5, 15, 20, 20), (7500, 3750, 5000, 6250, 7500, 10000, 10000),
        strict=True))}


def _limits_file(urdf: Path, folder: Path) -> list[str]:
    """``--limits`` with the robot's documented limits (a MoveIt joint_limits.yaml), where the
    test knows them (the Panda); else the defaults.
    """
    if "panda" not in urdf.name:
        return []
    lines = ["joint_limits:"]
    for joint, (a, j) in PANDA_LIMITS.items():
        lines += [f"  {joint}:", "    has_acceleration_limits: true", f"    max_acceleration: {a}",
                  "    has_jerk_limits: true", f"    max_jerk: {j}"]
    path = folder / "joint_limits.yaml"
    path.write_text("\n".join(lines) + "\n")
    return ["--limits", str(path)]


def _reproduce(capfd, model: Path, urdf: Path, frame: str, out: Path, *extra: str) -> Path:
    """``oc-imitation reproduce`` with the cup at :data:`CUP`, from the pour's first pose, with
    the robot's own acceleration and jerk limits where the test knows them.
    """
    extra = (*extra, *_limits_file(urdf, out.parent))
    start = [f"--start={j}={v!r}" for j, v in _start(urdf, frame, CUP).items()]
    ees = [] if frame == TOOL else ["--end-effector", f"{TOOL}={frame}"]
    ran = in_process(capfd, "reproduce", str(model), "--robot", str(urdf), *ees, "--object",
                     "cup=" + ",".join(map(repr, CUP.tolist())), "--out", str(out),
                     *start, *extra)
    assert ran.returncode == 0, ran.stderr
    return out


@pytest.mark.parametrize("urdf, frame, model", [(PANDA, TOOL, "with"), (UR5, "tool0", "with"),
                                                (PANDA, TOOL, "with-time-varying")])
def test_a_learnt_pour_keeps_its_tilt_and_its_path_over_the_moved_cup(pour, capfd, tmp_path,
                                                                     urdf, frame, model) -> None:
    """Within 3 degrees RMS of the demonstrations' mean rotation, 5 mm RMS of their mean path
    relative to the cup, after the approach; with the constant weights and with W(t).
    """
    root, demos = pour
    out = _reproduce(capfd, root / f"{model}.npz", erd(urdf), frame, tmp_path / "out")
    summary = json.loads((out / "reproduction.json").read_text())
    assert summary["orientation"] == {TOOL: "signals"}
    t, p, R = _fk(erd(urdf), frame, out)
    phase = _phase(out, t)
    mean_R, mean_rel = _mean_profile(demos, phase)
    task = t >= summary["smoothing"]["approach_s"]
    tilt_error = _angle_deg(mean_R, R)[task]
    path_error = np.linalg.norm(p - CUP - mean_rel, axis=1)[task]
    assert np.sqrt(np.mean(tilt_error ** 2)) < 3.0
    assert np.sqrt(np.mean(path_error ** 2)) < 5e-3
    # the tool did pour: it rolled the demonstrated 60 degrees from its start and back
    rolled = _angle_deg(np.broadcast_to(R[0], R.shape), R)
    assert abs(rolled.max() - np.degrees(TILT)) < 3.0 and rolled[-1] < 3.0


def test_hold_keeps_the_tool_at_its_start_orientation_and_free_does_not(pour, capfd,
                                                                       tmp_path) -> None:
    root, _ = pour
    urdf = erd(PANDA)
    swing = {}
    for mode in ("hold", "free"):
        out = _reproduce(capfd, root / "without.npz", urdf, TOOL, tmp_path / mode,
                         "--orientation", mode)
        summary = json.loads((out / "reproduction.json").read_text())
        assert summary["orientation"] == {TOOL: mode}
        _, _, R = _fk(urdf, TOOL, out)
        swing[mode] = _angle_deg(np.broadcast_to(R[0], R.shape), R).max()
        assert summary["feasible"], mode  # a held orientation never decides feasibility
    assert swing["hold"] < 2.0
    assert swing["free"] > 2 * 2.0, swing  # so the test tests something


def test_inspect_lists_the_orientation_signals(pour, capfd) -> None:
    root, _ = pour
    ran = in_process(capfd, "inspect", str(root / "with.npz"))
    rows = [line.split() for line in ran.stdout.splitlines()]
    assert {r[0] for r in rows if len(r) > 1 and r[1] == "orientation"} == {
        f"{TOOL}_rot_{a}" for a in "xyz"}


def test_free_is_the_default_and_a_learnt_orientation_is_reproduced(pour, hoap2) -> None:
    """The default of :func:`orientation_modes` is free (docs/orientation.md says why); the
    note names the end effectors that could hold (the Panda's seven joints, not HOAP-2's
    four); a model with orientation signals reproduces them whatever ``--orientation``.
    """
    from oc_imitation.imitate.orientation import could_hold, orientation_modes
    from oc_imitation.model import TaskModel

    root, _ = pour
    without = TaskModel.load(root / "without.npz").signals_
    free = orientation_modes(without, {TOOL: TOOL})
    assert free == {TOOL: "free"}
    assert orientation_modes(without, {TOOL: TOOL}, "hold") == {TOOL: "hold"}
    assert orientation_modes(TaskModel.load(root / "with.npz").signals_, {TOOL: TOOL},
                             "free") == {TOOL: "signals"}
    assert could_hold(Robot.from_urdf(erd(PANDA), [TOOL]), {TOOL: TOOL}, free) == [TOOL]
    assert could_hold(hoap2, {TOOL: "r_hand"}, free) == []


def test_the_simulator_writes_the_orientation_a_task_config_asks_for(tmp_path) -> None:
    """A task config listing ``orientation`` signals gets the demonstrator's frame rotation:
    by forward kinematics of the recorded (exact) joint angles, on a robot loaded afresh.
    """
    from oc_imitation.tasks.config import load_task
    from oc_imitation.tasks.simulator import simulate

    from .test_other_robots import PANDA_HAMMER

    text = PANDA_HAMMER.replace(
        '[sensors.joint]', 'orientation = ["panda_hand_tcp_rot_x", "panda_hand_tcp_rot_y", '
        '"panda_hand_tcp_rot_z"]\n[sensors.orientation]\nresolution = 0.01\n[sensors.joint]').replace("n_demos = 3", "n_demos = 2")
    path = tmp_path / "panda_hammer.toml"
    path.write_text(text.format(urdf=erd(PANDA)))
    demo_set = simulate(load_task(path))
    model = pin.buildModelFromUrdf(str(erd(PANDA)))
    data = model.createData()
    joints = [f"panda_joint{k}" for k in range(1, 8)]
    rot = [demo_set.index(f"{TOOL}_rot_{a}") for a in "xyz"]
    for demo in demo_set.demos:
        for row in demo.values[::10]:
            q = pin.neutral(model)
            for name in joints:
                q[model.joints[model.getJointId(name)].idx_q] = row[demo_set.index(name)]
            pin.framesForwardKinematics(model, data, q)
            R = data.oMf[model.getFrameId(TOOL)].rotation
            assert np.degrees(np.linalg.norm(pin.log3(R.T @ pin.exp3(row[rot])))) < 1e-6


def test_the_weights_figure_draws_the_orientation_group(monkeypatch, tmp_path) -> None:
    """Fig. 12's bars: the orientation signals in a panel of their own, by their labels."""
    import matplotlib.pyplot as plt

    from oc_imitation.plots import figures

    drawn = []
    monkeypatch.setattr(figures, "save_figure", lambda fig, path: drawn.append(fig))
    signals = [Signal("r_hand_x", "hand"), *(Signal(f"r_hand_rot_{a}", "orientation")
                                             for a in "xyz")]
    figures.weights_figure("pour", signals, np.ones(4), np.ones(4, bool), 3, tmp_path / "w.png")
    axes = drawn[0].axes
    assert [ax.get_title() for ax in axes] == ["hand path (absolute)", "tool orientation"]
    assert [t.get_text() for t in axes[1].get_xticklabels()] == ["R rot x", "R rot y", "R rot z"]
    plt.close(drawn[0])


def _triads(page: Path) -> dict[str, list[np.ndarray]]:
    """Return the tool triads of ``scene.html`` by name (``reproduced_<frame>``, ...).

    Each one's 4 x 4 placement, from MeshCat's drawing commands packed in the page.
    """
    from tests.test_scene import commands

    out: dict[str, list[np.ndarray]] = {}
    drawn = set()
    for c in commands(page):
        parts = c.get("path", "").split("/tools/")
        if len(parts) != 2:
            continue
        name, _ = parts[1].split("/")
        if c["type"] == "set_object":
            assert c["object"]["object"]["type"] == "LineSegments"  # MeshCat's triad
            drawn.add(parts[1])
        elif c["type"] == "set_transform":
            out.setdefault(name, []).append(np.asarray(c["matrix"], float).reshape(4, 4).T)
    assert drawn == {f"{n}/{k}" for n, ms in out.items() for k in range(len(ms))}
    return out


def test_the_scene_draws_the_tools_axes_along_the_pour(pour, capfd, tmp_path) -> None:
    """Draw the tool's axes along the pour in scene.html.

    scene.html of the learnt pour on the Panda has the tool's axes at samples of the
    reproduced path, each the tool's pose by forward kinematics of a row of trajectory.csv,
    and at the demonstrations' mean, each within 3 degrees of their mean rotation at some
    phase; both roll through the pour's 60 degrees. Without orientation signals: none.
    """
    root, demos = pour
    out = _reproduce(capfd, root / "with.npz", erd(PANDA), TOOL, tmp_path / "with")
    triads = _triads(out / "scene.html")
    assert set(triads) == {f"reproduced_{TOOL}", f"demonstrated_{TOOL}"}
    _, p, R = _fk(erd(PANDA), TOOL, out)
    for T in triads[f"reproduced_{TOOL}"]:
        gap = np.linalg.norm(p - T[:3, 3], axis=1) + np.abs(R - T[:3, :3]).max(axis=(1, 2))
        assert gap.min() < 1e-5  # float32 in the page
    mean_R, _ = _mean_profile(demos, np.linspace(0.0, 1.0, 400))
    for T in triads[f"demonstrated_{TOOL}"]:
        assert _angle_deg(mean_R, np.broadcast_to(T[:3, :3], mean_R.shape)).min() < 3.0
    for name, placed in triads.items():
        assert len(placed) >= 6, name
        rotations = np.array([T[:3, :3] for T in placed])
        rolled = _angle_deg(np.broadcast_to(rotations[0], rotations.shape), rotations)
        assert abs(rolled.max() - np.degrees(TILT)) < 5.0, (name, rolled)
    plain = _reproduce(capfd, root / "without.npz", erd(PANDA), TOOL, tmp_path / "without")
    assert _triads(plain / "scene.html") == {}
