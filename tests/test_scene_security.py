"""``scene.html`` from an untrusted URDF: meshes only from inside the robot's package, as
geometry only, within a size budget, each stored once; and no network listener at any moment.

The leak checks plant a marker string in files a hostile URDF names (an absolute path, a
``..`` escape, a symbolic link out of the package, a Collada texture) and look for it in the
page as written and in every base64 blob of it, decoded.
"""

from __future__ import annotations

import base64
import os
import re
import signal
import subprocess
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from oc_imitation.exceptions import InputWarning
from oc_imitation.kinematics import Robot
from oc_imitation.scene import SceneRun, write_scene
from tests.support.cli import console_script

MARKER = "OC-SECRET-7f3a9c"


def _stl(n: int = 1, name: str = "part") -> str:
    """An ASCII STL of ``n`` small triangles (distinct ones for distinct ``n``)."""
    rows = [f"solid {name}"]
    for k in range(n):
        z = 0.001 * k
        rows += ["facet normal 0 0 1", " outer loop", f"  vertex 0 0 {z}", f"  vertex 0.05 0 {z}",
                 f"  vertex 0 0.05 {z}", " endloop", "endfacet"]
    return "\n".join(rows + [f"endsolid {name}", ""])


def _dae(image: str) -> str:
    """A Collada tetrahedron whose material's texture is the image file ``image``."""
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
  <library_images><image id="img"><init_from>{image}</init_from></image></library_images>
  <library_effects><effect id="fx"><profile_COMMON>
    <newparam sid="surf"><surface type="2D"><init_from>img</init_from></surface></newparam>
    <newparam sid="samp"><sampler2D><source>surf</source></sampler2D></newparam>
    <technique sid="common"><lambert><diffuse><texture texture="samp" texcoord="uv"/>
    </diffuse></lambert></technique>
  </profile_COMMON></effect></library_effects>
  <library_materials><material id="mat"><instance_effect url="#fx"/></material></library_materials>
  <library_geometries><geometry id="tri"><mesh>
    <source id="pos"><float_array id="pos-a" count="12">0 0 0 0.1 0 0 0 0.1 0 0 0 0.1</float_array>
      <technique_common><accessor source="#pos-a" count="4" stride="3"><param name="X"
      type="float"/><param name="Y" type="float"/><param name="Z" type="float"/></accessor>
      </technique_common></source>
    <vertices id="verts"><input semantic="POSITION" source="#pos"/></vertices>
    <triangles material="m" count="4"><input semantic="VERTEX" source="#verts" offset="0"/>
      <p>0 2 1 0 1 3 0 3 2 1 2 3</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="scene"><node id="n"><instance_geometry url="#tri">
    <bind_material><technique_common><instance_material symbol="m" target="#mat"/>
    </technique_common></bind_material>
  </instance_geometry></node></visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
"""


def _urdf(meshes: list[str]) -> str:
    """A chain of one revolute joint a link, link ``k`` drawn by mesh ``meshes[k]``, its tip
    the frame ``tip``.
    """
    links, joints = [], []
    for k, mesh in enumerate(meshes):
        links.append(f'<link name="link{k}"><visual><geometry><mesh filename="{mesh}"/>'
                     "</geometry></visual></link>")
        parent = "base" if k == 0 else f"link{k - 1}"
        joints.append(f'<joint name="j{k}" type="revolute"><parent link="{parent}"/>'
                      f'<child link="link{k}"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>'
                      '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')
    tip = (f'<joint name="tipj" type="fixed"><parent link="link{len(meshes) - 1}"/>'
           '<child link="tip"/><origin xyz="0 0 0.1"/></joint><link name="tip"/>')
    return ('<robot name="r"><link name="base"/>' + "".join(links) + "".join(joints) + tip
            + "</robot>")


def _page(urdf: Path) -> tuple[str, list[str]]:
    """``scene.html`` of the URDF's robot at rest and moving a little, and the InputWarnings."""
    robot = Robot.from_urdf(urdf, ["tip"])
    q = np.vstack([robot.neutral(), robot.neutral() + 0.1])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        page = write_scene(urdf.parent / "scene.html", robot,
                           [SceneRun("r", np.array([0.0, 0.5]), q, {}, {})])
    return page.read_text(), [str(w.message) for w in caught if w.category is InputWarning]


def _blobs(text: str) -> list[bytes]:
    return [base64.b64decode(b) for b in re.findall(r"base64,([A-Za-z0-9+/=]+)", text)]


def _leaks(text: str, marker: str = MARKER) -> bool:
    """Whether ``marker`` is in the page, in a base64 blob of it, or base64-encoded at any
    alignment.
    """
    # the characters that only the marker's bytes decide, at each of base64's 3 alignments
    shifted = [base64.b64encode(pad + marker.encode()).decode()[4 if pad else 0:-4]
               for pad in (b"", b"x", b"xy")]
    return (marker in text or any(marker.encode() in b for b in _blobs(text))
            or any(s and s in text for s in shifted))


@pytest.fixture
def package(tmp_path) -> Path:
    """A robot package ``pkg`` (``pkg/urdf``, ``pkg/meshes``) and, outside it, secret files
    holding the marker.
    """
    secret = tmp_path / "secret"
    secret.mkdir()
    (secret / "secret.stl").write_text(_stl(1, MARKER))
    (secret / "secret.png").write_text(MARKER * 20)
    (tmp_path / "pkg" / "urdf").mkdir(parents=True)
    meshes = tmp_path / "pkg" / "meshes"
    meshes.mkdir()
    (meshes / "good.stl").write_text(_stl(2))
    (meshes / "textured.dae").write_text(_dae(str(secret / "secret.png")))
    (meshes / "link.stl").symlink_to(secret / "secret.stl")
    return tmp_path / "pkg"


def test_the_marker_planted_outside_the_package_is_nowhere_in_the_page(package):
    secret = package.parent / "secret" / "secret.stl"
    urdf = package / "urdf" / "r.urdf"
    urdf.write_text(_urdf([str(secret), "../../secret/secret.stl", f"file://{secret}",
                           "package://pkg/meshes/link.stl", "package://pkg/meshes/textured.dae",
                           "package://pkg/meshes/good.stl"]))
    text, warned = _page(urdf)
    assert _blobs(text) and not _leaks(text)
    # the check finds the marker where it is
    assert _leaks(base64.b64encode(b"..." + MARKER.encode()).decode())
    refused = [w for w in warned if "read only from inside the robot's package" in w]
    assert [re.search(r"link '(link\d)'", w).group(1) for w in refused] == [
        "link0", "link1", "link2", "link3"]
    # the texture's mesh and the good one are drawn, the refused links as sticks
    objects = [c for c in _commands(text) if c["type"] == "set_object"]
    paths = [c["path"] for c in objects]
    assert any(p.endswith("/visuals/link4_0") for p in paths)
    assert any(p.endswith("/visuals/link5_0") for p in paths)
    assert any("stick_joint_j0" in p for p in paths)


def _commands(text: str) -> list[dict]:
    """MeshCat's commands in the page (base64 msgpack, one a data: URL)."""
    import umsgpack

    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', text)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_meshes_that_do_not_resolve_or_do_not_load_say_so_once(package):
    (package / "meshes" / "garbage.stl").write_text("not a mesh\n")
    urdf = package / "urdf" / "r.urdf"
    urdf.write_text(_urdf(["package://pkg/meshes/none.stl", "missing.stl",
                           "package://pkg/meshes/garbage.stl", "package://pkg/meshes/good.stl"]))
    text, warned = _page(urdf)
    assert len(warned) == 2, warned
    assert "link0, link1 do not resolve" in warned[0]
    assert "link(s) link2 cannot be read" in warned[1]
    assert any(c["path"].endswith("/visuals/link3_0") for c in _commands(text)
               if c["type"] == "set_object")


def test_one_mesh_on_five_links_is_stored_once(package):
    (package / "meshes" / "big.stl").write_text(_stl(3000))
    urdf = package / "urdf" / "r.urdf"
    urdf.write_text(_urdf(["package://pkg/meshes/big.stl"] * 5))
    text, _ = _page(urdf)
    big = [b for b in _blobs(text) if len(b) > 50_000]
    assert len(big) == 1  # one copy of the mesh's data
    (copies,) = re.findall(r'"copies": (\[\[.*?\]\]\])', text)
    assert copies.count("visuals") == 2 * 4  # the four other links clone it


def test_meshes_beyond_the_page_budget_become_sticks(package, monkeypatch):
    import oc_imitation.scene.geometry as geometry

    (package / "meshes" / "big.stl").write_text(_stl(3000))
    urdf = package / "urdf" / "r.urdf"
    urdf.write_text(_urdf(["package://pkg/meshes/big.stl", "package://pkg/meshes/good.stl"]))
    monkeypatch.setattr(geometry, "MAX_MESH_BYTES", 50_000)
    text, warned = _page(urdf)
    assert len(warned) == 1 and "exceed the page's" in warned[0]
    assert max(len(b) for b in _blobs(text)) < 50_000
    paths = [c["path"] for c in _commands(text) if c["type"] == "set_object"]
    assert any(p.endswith("/visuals/link1_0") for p in paths)  # the small one stays
    assert any("stick_joint_j0" in p for p in paths)


# -- no network listener -------------------------------------------------------------------

def _listening(pids: set[int]) -> list[tuple[int, str]]:
    """Listening TCP sockets of the processes ``pids`` (pid, address)."""
    import psutil

    return [(c.pid, f"{c.laddr.ip}:{c.laddr.port}") for c in psutil.net_connections("inet")
            if c.status == psutil.CONN_LISTEN and c.pid in pids]


def _tree(pid: int) -> set[int]:
    import psutil

    try:
        proc = psutil.Process(pid)
        return {pid, *(c.pid for c in proc.children(recursive=True))}
    except psutil.NoSuchProcess:
        return set()


def _reproduce(model: Path, out: Path) -> subprocess.Popen:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.Popen([str(console_script()), "reproduce", str(model), "--robot", "hoap2",
                             "--out", str(out)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)


def test_reproduce_never_listens_and_leaves_nothing_behind_a_kill(task_run, tmp_path):
    psutil = pytest.importorskip("psutil")
    model = task_run("fondue")[0] / "model.npz"
    proc = _reproduce(model, tmp_path / "whole")
    seen, polls, family = [], 0, set()
    while proc.poll() is None:
        pids = _tree(proc.pid)
        family |= pids
        seen += _listening(pids)
        polls += 1
        time.sleep(0.05)
    assert proc.returncode == 0, proc.stderr.read()
    assert polls > 10 and seen == []
    assert family == {proc.pid}  # nothing started beside it that could outlive it
    # killed at the latest moment there is: once its last files are staged
    killed = _reproduce(model, tmp_path / "killed")
    family = set()
    while killed.poll() is None and not any(tmp_path.rglob("reproduction.png")):
        family |= _tree(killed.pid)
        time.sleep(0.02)
    family |= _tree(killed.pid)
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    time.sleep(0.5)
    alive = [p for p in family - {killed.pid} if psutil.pid_exists(p)]
    assert alive == [] and _listening(family) == []
