"""``oc-imitation simulate``: the fondue reproduced on HOAP-2 and on the Panda, played in MuJoCo.

Independent checks: the simulated hands (``simulation.csv``) against the forward kinematics
of ``trajectory.csv`` computed here with Pinocchio straight from the URDF (not through the
project's Robot class), so a wrong joint mapping inside the simulator shows as a large error;
a trajectory whose joint names are permuted shows it; the simulated hands against Pinocchio's
kinematics of the simulated joints (MuJoCo's URDF import and Pinocchio's agree).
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
from oc_imitation.resources import robot_path
from tests.support.cli import in_process
from tests.support.robots import PANDA, erd

pytest.importorskip("mujoco")

#: The bounds docs/simulate.md gives for a reproduction tracked by the default servos.
TRACKING_BOUND_RAD = 0.02
HAND_BOUND_MM = 10.0
#: A joint mapping that is wrong moves a hand by at least this much [mm].
WRONG_MAPPING_MM = 30.0


@pytest.fixture(scope="module")
def simulated(tmp_path_factory, task_run) -> dict[str, tuple[Path, Path]]:
    """Reproduce and simulate the fondue on HOAP-2 and the Panda: name -> (folder, URDF)."""
    root = tmp_path_factory.mktemp("simulate")
    shutil.copy(task_run("fondue")[0] / "model.npz", root / "model.npz")
    model = str(root / "model.npz")
    assert main(["reproduce", model, "--robot", "hoap2", "--out", str(root / "hoap2"),
                 "--simulate"]) == 0
    assert main(["reproduce", model, "--robot", str(erd(PANDA)), "--end-effector",
                 "r_hand=panda_hand_tcp", "--object", "pan=0.5,0.0,0.25", "--out",
                 str(root / "panda"), "--simulate"]) == 0
    return {"hoap2": (root / "hoap2", robot_path("hoap2")), "panda": (root / "panda", erd(PANDA))}


def _table(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def _pinocchio_hands(urdf: Path, info: dict, joints: list[str], q: np.ndarray) -> np.ndarray:
    """Compute with Pinocchio where reproduction.json's end-effector frames are.

    Forward kinematics of the joint values ``q`` (S, n) on the full URDF, the locked joints as
    reported: positions (S, 3E) [m].
    """
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    base = pin.neutral(model)
    for name, value in info["locked_joints"].items():
        base[model.joints[model.getJointId(name)].idx_q] = value
    columns = [model.joints[model.getJointId(j)].idx_q for j in joints]
    frames = [model.getFrameId(f) for f in info["end_effectors"].values()]
    out = np.zeros((len(q), 3 * len(frames)))
    for s, row in enumerate(q):
        config = base.copy()
        config[columns] = row
        pin.framesForwardKinematics(model, data, config)
        out[s] = np.concatenate([data.oMf[f].translation for f in frames])
    return out


def _hand_error_mm(folder: Path, urdf: Path, trajectory: Path) -> float:
    """Measure the simulated hands' largest distance [mm] from where ``trajectory`` puts them.

    The simulated hands are simulation.csv's; the reference is Pinocchio's forward kinematics
    of ``trajectory`` interpolated at the simulated times.
    """
    info = json.loads((folder / "reproduction.json").read_text())
    header, traj = _table(trajectory)
    n = (len(header) - 1) // 3
    sim_header, sim = _table(folder / "simulation.csv")
    q = np.column_stack([np.interp(sim[:, 0], traj[:, 0], traj[:, 1 + k]) for k in range(n)])
    reference = _pinocchio_hands(urdf, info, header[1:1 + n], q)
    hands = [sim_header.index(f"{ee}_{a}") for ee in info["end_effectors"] for a in "xyz"]
    gaps = np.linalg.norm((sim[:, hands] - reference).reshape(len(sim), -1, 3), axis=2)
    return 1e3 * float(np.max(gaps))


@pytest.mark.parametrize("robot", ["hoap2", "panda"])
def test_fondue_tracks_in_physics(simulated, robot):
    """Joint tracking and hand error within the documented bounds; no link on the table."""
    folder, _ = simulated[robot]
    summary = json.loads((folder / "simulation.json").read_text())
    header, _ = _table(folder / "trajectory.csv")
    n = (len(header) - 1) // 3
    assert set(summary["tracking_error_rad"]) == set(header[1:1 + n])
    worst = max(e["max"] for e in summary["tracking_error_rad"].values())
    assert 0 < worst <= TRACKING_BOUND_RAD
    for ee, e in summary["hand_error_mm"].items():
        assert 0 < e["rms"] <= e["max"] <= HAND_BOUND_MM, ee
    assert summary["links_on_table"] == []
    assert all(r is None or r >= 0 for r in summary["effort_ratio"].values())


@pytest.mark.parametrize("robot", ["hoap2", "panda"])
def test_simulated_hands_against_pinocchio(simulated, robot):
    """The simulated hand path is where Pinocchio puts trajectory.csv's hands.

    Within the bound; and exactly where it puts the simulated joints' hands.
    """
    folder, urdf = simulated[robot]
    assert _hand_error_mm(folder, urdf, folder / "trajectory.csv") <= HAND_BOUND_MM
    info = json.loads((folder / "reproduction.json").read_text())
    sim_header, sim = _table(folder / "simulation.csv")
    header, _ = _table(folder / "trajectory.csv")
    joints = header[1:1 + (len(header) - 1) // 3]
    q = sim[:, [sim_header.index(j) for j in joints]]
    hands = [sim_header.index(f"{ee}_{a}") for ee in info["end_effectors"] for a in "xyz"]
    assert np.max(np.abs(sim[:, hands] - _pinocchio_hands(urdf, info, joints, q))) < 1e-9


def test_a_permuted_joint_mapping_shows(simulated, tmp_path):
    """Two joints' columns swapped by name in trajectory.csv show.

    Simulated, the hands leave the forward kinematics of the true trajectory by far more than
    the bound.
    """
    folder, urdf = simulated["hoap2"]
    wrong = tmp_path / "wrong"
    wrong.mkdir()
    shutil.copy(folder / "reproduction.json", wrong / "reproduction.json")
    lines = (folder / "trajectory.csv").read_text().splitlines(keepends=True)
    names = lines[0].rstrip("\n").split(",")
    swap = {"r_sfe": "r_saa", "r_saa": "r_sfe"}
    names = [next((swap[j] + c[len(j):] for j in swap if c in (j, f"{j}_vel", f"{j}_acc")), c)
             for c in names]
    (wrong / "trajectory.csv").write_text(",".join(names) + "\n" + "".join(lines[1:]))
    assert main(["simulate", str(wrong)]) == 0
    assert _hand_error_mm(wrong, urdf, folder / "trajectory.csv") > WRONG_MAPPING_MM
    assert _hand_error_mm(folder, urdf, folder / "trajectory.csv") < WRONG_MAPPING_MM / 3


def test_a_run_folder_is_refused_in_one_line(tmp_path, capfd):
    """A folder without trajectory.csv: exit 2, one line with the command that makes one."""
    (tmp_path / "model.npz").write_bytes(b"")
    ran = in_process(capfd, "simulate", str(tmp_path))
    assert ran.returncode == 2
    assert len(ran.stderr.strip().splitlines()) == 1 and "reproduce" in ran.stderr
    assert not (tmp_path / "simulation.json").exists()


def test_a_broken_trajectory_is_refused_before_any_output(simulated, tmp_path, capfd):
    """A trajectory.csv with a non-number: exit 2, one line naming it, nothing written."""
    folder, _ = simulated["hoap2"]
    shutil.copy(folder / "reproduction.json", tmp_path / "reproduction.json")
    lines = (folder / "trajectory.csv").read_text().splitlines()
    lines[3] = "x" + lines[3][1:]
    (tmp_path / "trajectory.csv").write_text("\n".join(lines) + "\n")
    ran = in_process(capfd, "simulate", str(tmp_path))
    assert ran.returncode == 2
    assert len(ran.stderr.strip().splitlines()) == 1 and "trajectory.csv" in ran.stderr
    assert not (tmp_path / "simulation.json").exists() and not (tmp_path / "simulation.csv").exists()


def _api_example() -> str:
    """Read the Python block of docs/simulate.md that this module runs."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "simulate.md").read_text()
    after = text.split("tests/test_simulate.py runs this block -->", 1)[1]
    return after.split("```python\n", 1)[1].split("```", 1)[0]


def test_the_api_example_gives_what_the_commands_write(simulated, tmp_path, monkeypatch):
    """docs/simulate.md's deploy example equals reproduce's and simulate's files."""
    folder, _ = simulated["hoap2"]
    info = json.loads((folder / "reproduction.json").read_text())
    (tmp_path / "oc-imitation-out" / "fondue").mkdir(parents=True)
    shutil.copy(info["model"], tmp_path / "oc-imitation-out" / "fondue" / "model.npz")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(_api_example(), "docs/simulate.md", "exec"), namespace)
    run = namespace["run"]
    header, table = _table(folder / "trajectory.csv")
    n = len(run.trajectory.joints)
    assert list(run.trajectory.joints) == header[1:1 + n]
    got = np.column_stack([run.trajectory.t, run.trajectory.position, run.trajectory.velocity,
                           run.trajectory.acceleration])
    assert got.shape == table.shape and np.max(np.abs(got - table)) <= 1e-12
    for key in ("end_effectors", "objects", "locked_joints", "joints", "H", "hand_error_mm"):
        assert run.reproduction[key] == info[key], key
    written = json.loads((folder / "simulation.json").read_text())
    assert run.simulation_summary == written


def test_the_shipped_ball_is_lifted_with_two_hands(task_run, tmp_path):
    """The ball task reproduced on HOAP-2 (config seed), simulated: the hands lift the ball.

    By at least 3 cm, without dropping it (docs/simulate.md gives the other seeds).
    """
    shutil.copy(task_run("ball")[0] / "model.npz", tmp_path / "model.npz")
    out = tmp_path / "ball"
    assert main(["reproduce", str(tmp_path / "model.npz"), "--robot", "hoap2", "--out", str(out),
                 "--simulate"]) == 0
    info = json.loads((out / "reproduction.json").read_text())
    assert info["moving_objects"] == ["ball"]
    summary = json.loads((out / "simulation.json").read_text())
    touched = {tuple(c["bodies"]) for c in summary["contacts"]}
    assert {("ball", "l_hand"), ("ball", "r_hand")} <= touched
    assert summary["object_lift_m"]["ball"]["rise"] >= 0.03
    assert summary["dropped"] == {"ball": False}
    _, sim = _table(out / "simulation.csv")
    header, _ = _table(out / "simulation.csv")
    z = sim[:, header.index("ball_z")]
    assert z[-1] - info["objects"]["ball"][2] >= 0.02  # still held up at the end


def test_the_shipped_pick_place_carries_the_cube_to_pad_b(task_run):
    """pick-place reproduced on HOAP-2 (config seed) above its table, simulated with its [carry].

    One table: the reproduction keeps the links above the config's ``[table]`` (feasible, no
    link nearer than 0 to it; ``oc_imitation.deploy``, as scripts/physics_seeds.py runs it),
    MuJoCo's table is that table (no link touches it), and the cube starts standing on it.
    The suction cup closes and opens with the reproduction's own grasp and release instants;
    the cube, a free body, is carried over the arc (it rises with the hand, it is not pushed
    along the table), let go over pad B, and rests there on the table, its centre within 1 cm
    of B's in x-y (docs/simulate.md gives the other seeds).
    """
    from oc_imitation import deploy
    from oc_imitation.simulate import SimulationSettings
    from oc_imitation.tasks.config import load_task

    config = load_task("pick-place")
    run = deploy(task_run("pick-place")[0] / "model.npz", robot_path("hoap2"),
                 simulation=SimulationSettings(carry=config.carry),
                 obstacles=(config.table.obstacle(),))
    info, summary = run.reproduction, run.simulation_summary
    assert info["feasible"] and info["min_distance_mm"]["environment"] >= 0
    assert info["obstacles"][0]["name"] == "table"
    assert summary["links_on_table"] == []
    cube = summary["carried"]["cube"]
    assert cube["closed_s"] <= cube["held_s"] < cube["opened_s"] <= cube["released_s"]
    assert ["cube", "r_hand"] in [c["bodies"] for c in summary["contacts"]]
    t, xyz = run.simulation.t, run.simulation.objects["cube"]
    held = (t >= cube["held_s"]) & (t < cube["opened_s"])
    start = xyz[0]
    assert start[2] == pytest.approx(config.table.top + config.carry.size[2] / 2, abs=1e-3)
    assert np.max(xyz[held, 2]) - start[2] >= 0.02  # lifted clear of the table on the way
    place = np.asarray(info["objects"]["place"])
    assert np.linalg.norm(xyz[-1, :2] - place[:2]) <= 0.01
    assert cube["target_distance_mm"] == pytest.approx(1e3 * np.linalg.norm(xyz[-1, :2] - place[:2]),
                                                       abs=1e-3)
    assert abs(xyz[-1, 2] - start[2]) <= 0.003  # resting on the table as it stood on A
    assert cube["final_speed_m_s"] <= 1e-3 and summary["dropped"]["cube"] is False
    after = t >= cube["released_s"] + 0.3  # at rest under gravity, not held
    assert np.ptp(xyz[after], axis=0).max() <= 1e-3


def test_a_carry_the_reproduction_has_no_pads_for_is_one_line(simulated, capfd):
    """The fondue has no pads to carry pick-place's cube between: one line, exit 2, no output."""
    folder, _ = simulated["hoap2"]
    before = sorted(p.name for p in folder.iterdir())
    ran = in_process(capfd, "simulate", str(folder), "--carry", "pick-place")
    assert ran.returncode == 2 and ran.stderr.count("\n") == 1
    assert "needs the objects 'pick' and 'place' of the reproduction (it has pan)" in ran.stderr
    assert sorted(p.name for p in folder.iterdir()) == before


def test_without_touching_nothing_is_held(simulated):
    """A cup that never comes within its capture gap holds nothing: the cube stays on its pad."""
    from oc_imitation.simulate import SimulationSettings, read_folder, simulate, simulation_summary
    from oc_imitation.simulate.carry import Carry

    folder, _ = simulated["hoap2"]
    scene = read_folder(folder)
    (pan,) = scene.objects
    far = scene._replace(objects={pan: scene.objects[pan], "away": scene.objects[pan] + [0.0, -0.14, 0.0]})
    carry = Carry(hand="r_hand", source="away", target=pan)
    sim = simulate(far, SimulationSettings(seconds_after=0.0, carry=carry))
    summary = simulation_summary(sim, far, carry=carry)
    assert summary["carried"]["cube"]["held_s"] is None
    assert np.linalg.norm(sim.objects["cube"][-1] - sim.grip.start) <= 1e-3


def test_a_bad_carry_is_refused_in_one_line(tmp_path, capfd):
    """[carry] naming no end effector is the config's error; a task without [carry] is --carry's."""
    from oc_imitation.exceptions import ConfigError
    from oc_imitation.tasks.config import load_task

    text = (Path(__file__).parents[1] / "problems" / "pick-place.toml").read_text()
    path = tmp_path / "pp.toml"
    path.write_text(text.replace('hand = "r_hand"', 'hand = "l_hand"'))
    with pytest.raises(ConfigError, match=r"pp.toml: \[carry\] hand: 'l_hand' is not in \[robot\]"):
        load_task(path)
    assert load_task("pick-place").carry.source == "pick"
    ran = in_process(capfd, "simulate", str(tmp_path), "--carry", "fondue")
    assert ran.returncode == 2 and ran.stderr.count("\n") == 1
    assert "'fondue' has no [carry]" in ran.stderr


def test_the_reproductions_table_and_obstacles_are_the_simulations(simulated):
    """A table declared to the reproduction is MuJoCo's table; another obstacle is a body there.

    Read back from reproduction.json; without a declared table, the table is under the
    objects (the pan).
    """
    import mujoco

    from oc_imitation.kinematics.collision import Obstacle, table
    from oc_imitation.simulate import SimulationSettings, read_folder
    from oc_imitation.simulate.run import build
    from oc_imitation.simulate.world import TABLE_HALF_SIZE

    folder, _ = simulated["hoap2"]
    scene = read_folder(folder)
    assert scene.obstacles == ()
    model, _ = build(scene, SimulationSettings())
    pan = scene.objects["pan"]
    assert model.body("table").pos[2] + TABLE_HALF_SIZE[2] == pytest.approx(pan[2] - 0.02)
    box = Obstacle("box0", "box", (0.1, -0.2, 0.3), (0.02, 0.04, 0.06))
    model, _ = build(scene._replace(obstacles=(table(-0.3), box)), SimulationSettings())
    assert model.body("table").pos[2] + TABLE_HALF_SIZE[2] == pytest.approx(-0.3)
    geom = model.geom(model.body_geomadr[model.body("box0").id])
    assert geom.type == mujoco.mjtGeom.mjGEOM_BOX and geom.contype != 0
    np.testing.assert_allclose(geom.size, [0.01, 0.02, 0.03])
    np.testing.assert_allclose(model.body("box0").pos, box.center)


def test_a_bad_obstacle_in_reproduction_json_is_one_line(simulated, tmp_path, capfd):
    """reproduction.json's obstacles with a negative size: exit 2, one line naming it."""
    folder, _ = simulated["hoap2"]
    info = json.loads((folder / "reproduction.json").read_text())
    info["obstacles"] = [{"name": "table", "shape": "box", "center": [0, 0, -1],
                          "size": [1, 1, -2]}]
    (tmp_path / "reproduction.json").write_text(json.dumps(info))
    shutil.copy(folder / "trajectory.csv", tmp_path / "trajectory.csv")
    ran = in_process(capfd, "simulate", str(tmp_path))
    assert ran.returncode == 2 and ran.stderr.count("\n") == 1
    assert "reproduction.json" in ran.stderr and "obstacles[0]" in ran.stderr
    assert not (tmp_path / "simulation.json").exists()


def test_the_seed_findings_the_docs_give_are_the_generated_ones():
    """docs/simulate.md's "k of N seeds" for the ball and pick-place are docs/physics_seeds.json's."""
    import re

    docs = Path(__file__).resolve().parents[1] / "docs"
    text = " ".join((docs / "simulate.md").read_text().split())
    seeds = json.loads((docs / "physics_seeds.json").read_text())
    ball = re.findall(r"The lift holds in (\d+) of (\d+) seeds", text)
    cube = re.findall(r"The cube ends within 1 cm of pad B in (\d+) of (\d+) seeds", text)
    assert ball == [(str(seeds["ball"]["lifted_in"]), str(seeds["ball"]["of"]))]
    assert cube == [(str(seeds["pick-place"]["placed_in"]), str(seeds["pick-place"]["of"]))]
    assert seeds["ball"]["of"] == len(seeds["ball"]["runs"]) == 5
    assert seeds["pick-place"]["of"] == len(seeds["pick-place"]["runs"]) == 5
