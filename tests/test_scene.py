"""scene.html (issue 16) in a real browser: headless Chromium screenshots at #t=0 and mid-motion.

The scenes come from ``run fondue`` (small grid) and from ``reproduce`` (the ball task learnt,
reproduced on the HOAP-2 with the ball moved; the ball rises with the hands). Each page is opened
with every host name unresolvable and Chromium's network log on: the page must request nothing
(a control page that does request something proves the check can fail). The tests skip, with the
reason, only where no Chromium is installed (``.ci/run`` installs Debian's ``chromium``).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from oc_imitation.kinematics import Robot
from oc_imitation.resources import robot_path
from oc_imitation.scene.geometry import tube, visual_robot
from tests.support.robots import PANDA, erd

SIZE = (800, 560)
#: Rows of the screenshot outside MeshCat's control button (top) and the player's bar (bottom).
SCENE_ROWS = slice(24, SIZE[1] - 44)
BACKGROUND = np.array([237, 242, 249])  # MeshCat's background as write_scene sets it


def _chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    pytest.skip("Chromium is not installed (Debian package `chromium`; .ci/run installs it)")


def shoot(page: Path, address: str, out: Path, net_log: Path | None = None) -> np.ndarray:
    """Screenshot of ``page`` opened at ``address`` (e.g. ``#t=0``), array (H, W, 3)."""
    profile = out.with_suffix(".profile")
    args = [_chromium(), "--headless", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--no-first-run",
            "--host-resolver-rules=MAP * ~NOTFOUND", f"--user-data-dir={profile}",
            f"--window-size={SIZE[0]},{SIZE[1]}", "--virtual-time-budget=2500",
            f"--screenshot={out}"]
    if net_log is not None:
        args.append(f"--log-net-log={net_log}")
    subprocess.run(args + [page.resolve().as_uri() + address], capture_output=True, timeout=120,
                   check=True)
    shutil.rmtree(profile, ignore_errors=True)
    return np.asarray(Image.open(out).convert("RGB"), dtype=int)


def page_requests(net_log: Path) -> list[str]:
    """URLs the page asked for (Chromium's own background requests have no origin)."""
    log = json.loads(net_log.read_text())
    start = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    return [e["params"]["url"] for e in log["events"] if e["type"] == start
            and "url" in e.get("params", {}) and e["params"].get("initiator") != "not an origin"]


def robot_pixels(shot: np.ndarray) -> np.ndarray:
    """Mask of the robot's grey shades (its URDF colours are unsaturated; the table, objects
    and paths are saturated), darker than the background."""
    s = shot[SCENE_ROWS]
    return (s.max(axis=2) - s.min(axis=2) < 30) & (s.max(axis=2) < 215)


def table_pixels(shot: np.ndarray) -> np.ndarray:
    """Mask of the table's wood shades (green/red and blue/red ratios of its colour)."""
    s = shot[SCENE_ROWS].astype(float)
    r = np.maximum(s[..., 0], 1.0)
    return (s[..., 0] > 60) & (np.abs(s[..., 1] / r - 0.79) < 0.07) & (np.abs(s[..., 2] / r - 0.55) < 0.09)


def check_two_moments(page: Path, tmp: Path, mid: float) -> np.ndarray:
    """Screenshots at ``#t=0`` (returned) and ``#t=mid``: robot and table drawn, the robot
    moved, no request made."""
    net_log = tmp / "net.json"
    first = shoot(page, "#t=0", tmp / "t0.png", net_log)
    later = shoot(page, f"#t={mid:.2f}", tmp / "tmid.png")
    for shot in (first, later):
        assert robot_pixels(shot).sum() > 2000  # the robot is drawn
        assert table_pixels(shot).sum() > 5000  # and the table
        assert np.abs(shot[SCENE_ROWS] - BACKGROUND).max(axis=2).mean() > 0.05
    # the robot moved between the two moments (the table, objects and paths stand still)
    moved = robot_pixels(first) ^ robot_pixels(later)
    assert moved.sum() > 300
    assert page_requests(net_log) == []
    return first


@pytest.fixture(scope="module")
def run_scene(task_run) -> Path:
    """The scene ``run fondue`` writes (once per session: conftest's ``task_run``); its four
    reproductions' pans are where the cost map puts them, two near its centre, two near its edge."""
    return task_run("fondue")[0] / "scene.html"


@pytest.fixture(scope="module")
def reproduce_scene(tmp_path_factory) -> tuple[Path, float]:
    """The scene ``oc-imitation reproduce`` writes (its code path below the argument parsing:
    :func:`reproduce_on_robot` and :func:`write_dispatch`) for the ball task learnt and
    reproduced on the HOAP-2 with the ball moved; and the dispatched trajectory's duration [s]."""
    from oc_imitation.imitate.dispatch import dispatch_summary, reproduce_on_robot, write_dispatch
    from tests.support.fondue_imitation import learnt_imitation

    out = tmp_path_factory.mktemp("ball")
    task = learnt_imitation(out, "ball", {"simulator": {"n_demos": 3}})
    ball = np.asarray(task.config.task_object.position) + [0.02, 0.0, 0.01]
    dispatch = reproduce_on_robot(task.model, robot_path("hoap2"), objects={"ball": ball})
    write_dispatch(dispatch, out / "reproduce", dispatch_summary(dispatch, "ball.npz", "hoap2"))
    return out / "reproduce" / "scene.html", float(dispatch.smoothed.t[-1])


def test_run_scene_in_browser(run_scene, tmp_path):
    text = run_scene.read_text()
    assert text.count('"label": "') == 4  # the four reproductions of trajectories.png
    duration = float(re.search(r'"duration": ([0-9.]+)', text).group(1))
    first = check_two_moments(run_scene, tmp_path, duration / 2)
    # &run=4 shows the fourth reproduction: its pan elsewhere on the table
    fourth = shoot(run_scene, "#t=0&run=4", tmp_path / "run4.png")
    pan = [((s[SCENE_ROWS, :, 0] > 120) & (s[SCENE_ROWS, :, 1] < 0.6 * s[SCENE_ROWS, :, 0])
            & (s[SCENE_ROWS, :, 2] < 0.6 * s[SCENE_ROWS, :, 0])) for s in (first, fourth)]
    assert min(m.sum() for m in pan) > 500
    centres = [np.argwhere(m).mean(axis=0) for m in pan]
    assert np.linalg.norm(centres[0] - centres[1]) > 10  # pixels


def test_reproduce_scene_in_browser(reproduce_scene, tmp_path):
    page, duration = reproduce_scene
    check_two_moments(page, tmp_path, duration / 2)


def commands(page: Path) -> list[dict]:
    """MeshCat's drawing commands packed in the page (base64 msgpack, one a data: URL)."""
    import base64

    import umsgpack

    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', page.read_text())
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_animation_runs_at_real_time(reproduce_scene):
    """Every animated part's clip lasts as long as the dispatched trajectory (key times are
    frames; three.js divides them by the clip's fps)."""
    page, duration = reproduce_scene
    (animation,) = [c for c in commands(page) if c["type"] == "set_animation"]
    assert animation["options"]["play"]  # plays on open
    clips = [a["clip"] for a in animation["animations"]]
    assert len(clips) > 10  # the robot's parts and the moving ball
    for clip in clips:
        last = max(key["time"] for track in clip["tracks"] for key in track["keys"])
        assert abs(last / clip["fps"] - duration) < 1e-6


def test_network_check_sees_a_request(tmp_path):
    """The no-request check catches a page that does ask for something."""
    page = tmp_path / "leaky.html"
    page.write_text('<html><body><img src="http://example.invalid/x.png"></body></html>')
    shoot(page, "", tmp_path / "leaky.png", tmp_path / "net.json")
    assert page_requests(tmp_path / "net.json") == ["http://example.invalid/x.png"]


def test_page_is_self_contained(reproduce_scene):
    text = reproduce_scene[0].read_text()
    # no script, style or asset from elsewhere: only XML namespace names look like URLs
    urls = set(re.findall(r"(?:https?|wss?)://[A-Za-z0-9][^\s\"'<>)]*", text))
    assert urls <= {"http://www.w3.org/1999/xhtml", "http://www.w3.org/2000/svg"}, urls
    assert "<script src" not in text and "<link " not in text


def test_tube_surrounds_its_path():
    t = np.linspace(0, 2 * np.pi, 50)
    path = np.c_[np.cos(t), np.sin(t), 0.1 * t]
    vertices, faces = tube(path, 0.01, sides=6)
    assert vertices.shape == (50 * 6, 3) and faces.max() < len(vertices)
    # every ring lies at the radius from its path point, across the path's tangent
    rings = vertices.reshape(50, 6, 3) - path[:, None]
    assert np.allclose(np.linalg.norm(rings, axis=2), 0.01)
    tangent = np.gradient(path, axis=0)  # central differences: the mean direction in and out
    assert np.abs(np.einsum("kij,kj->ki", rings, tangent)).max() < 1e-9


def test_meshes_resolve_and_missing_ones_become_sticks(tmp_path):
    urdf = erd(PANDA)
    panda = visual_robot(Robot.from_urdf(urdf, ["panda_hand_tcp"]))
    meshes = [g for g in panda.visual.geometryObjects if g.meshPath]
    assert meshes and all(Path(g.meshPath).is_file() for g in meshes)
    assert not any(g.name.startswith("stick_") for g in panda.visual.geometryObjects)
    # the same URDF copied where its package:// meshes cannot be found: a stick figure
    moved = tmp_path / "panda.urdf"
    moved.write_text(urdf.read_text())
    sticks = visual_robot(Robot.from_urdf(moved, ["panda_hand_tcp"]))
    names = [g.name for g in sticks.visual.geometryObjects]
    assert not any(g.meshPath for g in sticks.visual.geometryObjects)
    joints = [sticks.model.names[j] for j in range(1, sticks.model.njoints)]
    assert all(f"stick_joint_{j}" in names for j in joints)


def test_visual_shapes_leave_kinematics_unchanged():
    """hoap2's visuals sit on its joints where its kinematics put them: the hand sphere is at
    the r_hand frame, whatever the posture."""
    robot = Robot.from_urdf(robot_path("hoap2"), ["r_hand", "l_hand"])
    import pinocchio as pin

    drawn = visual_robot(robot)
    data, gdata = drawn.model.createData(), drawn.visual.createData()
    q = np.random.default_rng(0).uniform(robot.lower, robot.upper)
    pin.forwardKinematics(drawn.model, data, drawn.configuration(q)[0])
    pin.updateGeometryPlacements(drawn.model, data, drawn.visual, gdata)
    spheres = [gdata.oMg[i].translation for i, g in enumerate(drawn.visual.geometryObjects)
               if g.parentJoint == drawn.model.getJointId("r_eb")
               and abs(g.placement.translation[0] - 0.100) < 1e-9]
    assert len(spheres) == 1
    assert np.allclose(spheres[0], robot.forward(q)[:3], atol=1e-9)


def test_still_robot_without_urdf_gets_a_stick_figure_and_a_clip(tmp_path):
    """One sample, no URDF to draw from: the robot is a stick figure, the clip lasts one key
    frame (a 0 s clip loops to NaN in three.js) and every key is finite."""
    from oc_imitation.scene import SceneRun, write_scene

    hoap2 = Robot.from_urdf(robot_path("hoap2"), ["r_hand", "l_hand"])
    bare = Robot(hoap2.model, hoap2.end_effectors)  # built from a model: no visuals
    page = write_scene(tmp_path / "scene.html", bare,
                       [SceneRun("still", np.array([0.0]), bare.neutral()[None], {}, {})], fps=25.0)
    objects = [c for c in commands(page) if c["type"] == "set_object"]
    names = {c["path"].rsplit("/", 1)[-1] for c in objects}
    assert {f"stick_joint_{j}" for j in bare.joint_names} <= names
    (animation,) = [c for c in commands(page) if c["type"] == "set_animation"]
    for a in animation["animations"]:
        keys = [k for track in a["clip"]["tracks"] for k in track["keys"]]
        assert max(k["time"] for k in keys) / a["clip"]["fps"] == pytest.approx(1 / 25.0)
        assert np.all(np.isfinite([v for k in keys for v in k["value"]]))


def test_a_task_without_objects_frames_the_robot_and_its_paths(tmp_path):
    """A drawn figure has no object: its placeholder (position unknown, NaN) is neither drawn
    nor framed, and the camera stands where the robot and the paths are."""
    from oc_imitation.scene import SceneRun, write_scene

    hoap2 = Robot.from_urdf(robot_path("hoap2"), ["r_hand", "l_hand"])
    q = np.vstack([hoap2.neutral(), hoap2.middle()])
    run = SceneRun("figure", np.array([0.0, 1.0]), q, {"object": np.full(3, np.nan)}, {})
    page = write_scene(tmp_path / "scene.html", hoap2, [run])
    sent = commands(page)
    assert not [c for c in sent if c["type"] == "set_object" and "/objects/" in c["path"]]
    (camera,) = [c for c in sent if c["type"] == "set_property" and c["property"] == "position"]
    (shift,) = [c for c in sent if c["type"] == "set_transform" and c["path"] == "/meshcat"]
    assert np.all(np.isfinite(camera["value"])) and np.all(np.isfinite(shift["matrix"]))
    # the camera is as far as the robot's size asks, not at the origin nor at infinity
    assert 0.1 < np.linalg.norm(camera["value"]) < 5.0
