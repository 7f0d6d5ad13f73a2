"""One rule for a URDF's mesh paths (:mod:`oc_imitation.kinematics.meshpaths`), three readers.

The page, the collision model and the MuJoCo import take the same answer for every path and
differ only in what a refusal costs them: a stick figure, a refused robot, the link's
collision primitives.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from oc_imitation.exceptions import RobotError
from oc_imitation.kinematics.collision import resolve_meshes
from oc_imitation.kinematics.meshpaths import mesh_path
from oc_imitation.simulate.robot import usable_mesh

STL = "solid p\nfacet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  vertex 0 1 0\n" \
      " endloop\nendfacet\nendsolid p\n"


@pytest.fixture
def package(tmp_path: Path) -> Path:
    """Make a robot package ``ws/pkg`` and, outside it, ``ws/other``.

    ``pkg/urdf/here.stl`` and ``pkg/meshes/good.stl`` are its meshes; ``pkg/meshes/link.stl``
    links to ``ws/other/secret.stl``.
    """
    ws = tmp_path / "ws"
    (ws / "pkg" / "urdf").mkdir(parents=True)
    (ws / "pkg" / "meshes").mkdir()
    (ws / "pkg" / "meshes" / "good.stl").write_text(STL)
    (ws / "pkg" / "urdf" / "here.stl").write_text(STL)
    (ws / "other").mkdir()
    (ws / "other" / "secret.stl").write_text(STL)
    (ws / "pkg" / "meshes" / "link.stl").symlink_to(ws / "other" / "secret.stl")
    return ws / "pkg"


#: Path -> whether it is read, refused for where it lies, or missing.
CASES = {
    "package://pkg/meshes/good.stl": "read",
    "here.stl": "read",
    "package://pkg/meshes/link.stl": "refused",       # a link out of the package
    "package://pkg/../other/secret.stl": "refused",  # climbs out
    "../meshes/good.stl": "refused",                  # climbs out of the URDF's folder
    "package://other/secret.stl": "missing",          # a package that does not hold the URDF
    "package://pkg/meshes/none.stl": "missing",
}


def _absolute(package: Path) -> dict[str, str]:
    secret = package.parent / "other" / "secret.stl"
    return {str(secret): "refused", f"file://{secret}": "refused", **CASES}


def test_the_resolver_reads_only_inside_the_package(package):
    """Each path is read, refused (for where it lies) or missing, as :data:`CASES` says."""
    urdf_dir = package / "urdf"
    for name, outcome in _absolute(package).items():
        found = mesh_path(name, urdf_dir)
        assert (found.path is not None) == (outcome == "read"), name
        assert found.refused == (outcome == "refused"), name
        assert (found.problem == "") == (outcome == "read") and (name in found.problem
                                                                 or not found.problem), name
        if found.path is not None:
            assert found.path.is_relative_to(package.resolve())


def test_the_three_readers_follow_the_one_answer(package):
    """The collision model raises the resolver's reason; MuJoCo's import drops the same meshes."""
    urdf = package / "urdf" / "r.urdf"
    for name, outcome in _absolute(package).items():
        root = ET.fromstring(f'<robot name="r"><link name="a"><collision><geometry>'
                             f'<mesh filename="{name}"/></geometry></collision></link></robot>')
        assert (usable_mesh(name, urdf.parent) is not None) == (outcome == "read"), name
        if outcome == "read":
            resolve_meshes(urdf, root)
            assert Path(root.find(".//mesh").get("filename")) == mesh_path(name, urdf.parent).path
        else:
            with pytest.raises(RobotError) as refused:
                resolve_meshes(urdf, root)
            assert mesh_path(name, urdf.parent).problem in str(refused.value)
            assert ("read only from inside the robot's package" in str(refused.value)) == (
                outcome == "refused")


def test_mujoco_reads_only_stl_and_obj(package):
    """A confined mesh MuJoCo cannot read falls back like a refused one."""
    (package / "meshes" / "part.dae").write_text("<COLLADA/>")
    assert mesh_path("package://pkg/meshes/part.dae", package / "urdf").path is not None
    assert usable_mesh("package://pkg/meshes/part.dae", package / "urdf") is None
