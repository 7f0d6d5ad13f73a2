"""Where the shipped task configs (``problems/``) and URDFs (``robots/``) are found.

Both folders sit at the top of the repository and are installed inside the package as
``oc_imitation.problems`` and ``oc_imitation.robots`` (see ``pyproject.toml``), so the same
lookup works from a checkout, an editable install and a wheel.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path


def _folder(package: str) -> Path:
    try:
        return Path(str(importlib.resources.files(package)))
    except ModuleNotFoundError:
        # The source tree itself is on sys.path (``python -m oc_imitation.cli`` run from the
        # root of a clone): the folders are then the top-level ones beside the package.
        return Path(__file__).resolve().parents[1] / package.rsplit(".", 1)[-1]


def robots_dir() -> Path:
    """Folder of the shipped URDFs."""
    return _folder("oc_imitation.robots")


def problems_dir() -> Path:
    """Folder of the shipped task configs."""
    return _folder("oc_imitation.problems")


def robot_path(name: str) -> Path:
    """Resolve a URDF given as a path, or as the name of a shipped robot (``"hoap2"``).

    A name with a folder in it (``"my/arm.urdf"``) is always a path, even if missing, so that
    the error names the file the user meant.
    """
    p = Path(name)
    if p.suffix == ".urdf" and (p.exists() or len(p.parts) > 1):
        return p
    return robots_dir() / (p.name if p.suffix == ".urdf" else f"{name}.urdf")


def robot_names() -> list[str]:
    """Names of the shipped robots (one URDF each)."""
    return sorted(p.stem for p in robots_dir().glob("*.urdf"))


def task_names() -> list[str]:
    """Names of the shipped tasks (one TOML config each)."""
    return sorted(p.stem for p in problems_dir().glob("*.toml"))
