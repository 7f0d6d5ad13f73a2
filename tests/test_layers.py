"""The layers of ``docs/pipeline.md`` read bottom-up: no module imports a layer above its own."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "oc_imitation"

#: Rank of each top-level unit of the package; a unit may import units of its rank or below.
RANKS = {
    "oc_imitation": 0, "exceptions": 0, "fileio": 0, "resources": 0, "provenance": 0,
    "modelfile": 0, "fast": 0,
    "demonstrations": 1, "export": 1,
    "hmm": 2, "kinematics": 2,
    "preprocessing": 3,
    "encoding": 4,
    "metric": 5,
    "control": 6,
    "smoothing": 7,
    "model": 8, "modelfields": 8,
    "plots": 9, "scene": 9,
    "imitate": 10,
    "simulate": 11, "sweeps": 11,
    "deploy": 12, "tasks": 12,
    "cli": 13,
}


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def _imports(path: Path) -> list[str]:
    """The ``oc_imitation`` modules that ``path`` imports, absolute."""
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    package = list(rel.parts[:-1])  # the package a relative import starts from
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                found.append(".".join(base + ([node.module] if node.module else [])))
            elif node.module:
                found.append(node.module)
        elif isinstance(node, ast.Import):
            found.extend(alias.name for alias in node.names)
    return [m for m in found if m.split(".")[0] == "oc_imitation"]


MODULES = sorted(PACKAGE.rglob("*.py"))


def test_every_unit_has_a_rank():
    units = {_unit(".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts)) for p in MODULES}
    assert units - {"__init__"} <= set(RANKS), sorted(units - set(RANKS))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_import_upward(path):
    own = _unit(".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts))
    own = "oc_imitation" if own == "__init__" else own
    upward = [m for m in _imports(path) if RANKS[_unit(m)] > RANKS[own]]
    assert not upward, f"{path.name} ({own}) imports {upward} from a layer above"


def test_the_check_sees_an_upward_import(tmp_path, monkeypatch):
    """A made-up kinematics module importing the control layer is caught."""
    fake = PACKAGE / "kinematics" / "robot.py"
    monkeypatch.setattr(Path, "read_text", lambda self, encoding=None: "from ..control import steps\n")
    assert [m for m in _imports(fake) if RANKS[_unit(m)] > RANKS["kinematics"]] == [
        "oc_imitation.control"]


def test_every_subpackage_is_installed():
    """Each folder of the package is listed in ``pyproject.toml``, or a wheel would lack it."""
    import tomllib

    listed = set(tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text(encoding="utf-8"))
                 ["tool"]["setuptools"]["packages"])
    folders = {".".join(p.parent.relative_to(PACKAGE.parent).parts)
               for p in PACKAGE.rglob("__init__.py")}
    assert folders <= listed, sorted(folders - listed)
