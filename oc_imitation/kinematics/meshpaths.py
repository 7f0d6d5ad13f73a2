"""Which mesh files a URDF may name: the one rule every reader of a URDF's meshes follows.

A URDF is untrusted input: its ``<mesh filename=...>`` may name any file of the machine. A mesh
is read only from inside the robot's own package:

- a relative path, from the URDF's folder tree (the URDF's folder and below);
- ``package://PKG/REST``, from the nearest folder named ``PKG`` that holds the URDF (the ROS
  layout: the URDF lives inside its package), or from ``PKG/REST`` below the URDF's folder.

An absolute path, a ``file://`` (or any other) address, a ``..`` that climbs out, or a
symbolic link whose target lies outside that folder is *refused*; a path that breaks no rule
but names no file is *missing*. :func:`mesh_path` returns the file or the reason; each
reader decides what a refusal costs it: the 3-D page draws the link as a stick figure
(:mod:`oc_imitation.scene.geometry`), the collision model refuses the robot
(:func:`oc_imitation.kinematics.collision.resolve_meshes`), the MuJoCo import falls back to
the link's collision primitives (:mod:`oc_imitation.simulate.robot`).
"""

from __future__ import annotations

import os
from pathlib import Path, PurePosixPath
from typing import NamedTuple


class MeshPath(NamedTuple):
    """Where a URDF mesh ``filename`` leads.

    Attributes
    ----------
    path : Path or None
        The mesh file (resolved, links followed, inside its package), or None.
    problem : str
        Empty when ``path`` is set; else why not, naming the filename.
    refused : bool
        True when the file was refused for where it lies (not merely missing).
    """

    path: Path | None
    problem: str
    refused: bool


def _inside(path: Path, root: Path) -> bool:
    """Tell whether the real ``path`` (links followed) lies in the real folder ``root``."""
    real, top = os.path.realpath(path), os.path.realpath(root)
    return real == top or real.startswith(top.rstrip(os.sep) + os.sep)


def _package_roots(package: str, urdf_dir: Path) -> list[Path]:
    """List the folders a ``package://package/...`` may be read from (module docstring)."""
    roots = [folder for folder in (urdf_dir, *urdf_dir.parents) if folder.name == package][:1]
    below = urdf_dir / package
    if below.is_dir():
        roots.append(below)
    return roots


def _candidates(filename: str, urdf_dir: Path) -> list[tuple[Path, Path]] | MeshPath:
    """List where ``filename`` may be, as (root it must stay in, path) pairs; or why nowhere."""
    if filename.startswith("package://"):
        parts = PurePosixPath(filename[len("package://"):]).parts
        if len(parts) < 2 or ".." in parts:
            return MeshPath(None, f"{filename!r} climbs out of its package", True)
        roots = _package_roots(parts[0], urdf_dir)
        if not roots:
            return MeshPath(None, f"{filename!r}: package {parts[0]!r} does not hold the URDF",
                            False)
        return [(root, root.joinpath(*parts[1:])) for root in roots]
    if "://" in filename or filename.startswith("file:"):
        return MeshPath(None, f"{filename!r} is an address, not a path in the package", True)
    relative = PurePosixPath(filename)
    if relative.is_absolute() or Path(filename).is_absolute():
        return MeshPath(None, f"{filename!r} is an absolute path", True)
    if ".." in relative.parts:
        return MeshPath(None, f"{filename!r} climbs out of the URDF's folder with ..", True)
    return [(urdf_dir, urdf_dir.joinpath(*relative.parts))]


def mesh_path(filename: str, urdf_dir: str | os.PathLike) -> MeshPath:
    """Find the file a URDF mesh ``filename`` names, if the module's rules allow reading it.

    Parameters
    ----------
    filename : str
        The ``<mesh filename=...>`` text.
    urdf_dir : path-like
        The URDF's folder.

    Returns
    -------
    MeshPath
        The confined file, or why there is none (refused, or missing).
    """
    candidates = _candidates(filename, Path(os.path.abspath(urdf_dir)))
    if isinstance(candidates, MeshPath):
        return candidates
    for root, candidate in candidates:
        if not candidate.exists():
            continue
        if not _inside(candidate, root):
            return MeshPath(None, f"{filename!r} is a link to outside the package", True)
        if candidate.is_file():
            return MeshPath(Path(os.path.realpath(candidate)), "", False)
    return MeshPath(None, f"{filename!r} not found", False)
