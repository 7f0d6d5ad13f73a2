"""Which mesh files of a URDF may be read, and how much of them a page may hold.

A URDF is untrusted input: its ``<mesh filename=...>`` may name any file of the machine. A mesh
is read only from inside the robot's own package:

- a relative path, from the URDF's folder tree (the URDF's folder and below);
- ``package://PKG/REST``, from the nearest folder named ``PKG`` that holds the URDF (the ROS
  layout: the URDF lives inside its package), or from ``PKG/REST`` below the URDF's folder.

An absolute path, a ``file://`` address, a ``..`` that climbs out, or a symbolic link whose
target lies outside that folder is refused (:class:`MeshRefused`); the link is then drawn as a
stick figure. Meshes are read as geometry only (vertices and triangles, by coal): no texture
or image a mesh file references is ever opened or put into the page.
"""

from __future__ import annotations

import os
from pathlib import Path, PurePosixPath
from typing import NamedTuple

#: Most mesh data one ``scene.html`` holds [bytes], counted as MeshCat packs it (float32
#: vertices, uint32 triangles) and once per distinct mesh; base64 makes the page 4/3 of it.
#: Beyond it, the largest meshes are drawn as a stick figure instead, with a warning.
MAX_MESH_BYTES = 24 * 2**20


class MeshFile(NamedTuple):
    """Where a URDF ``filename`` leads.

    Attributes
    ----------
    path : Path or None
        The mesh file (resolved, inside its root), or None.
    problem : str
        Empty when ``path`` is set; else why not.
    refused : bool
        True when the file was refused for where it lies (not merely missing).
    """

    path: Path | None
    problem: str
    refused: bool


def _inside(path: Path, root: Path) -> bool:
    """Whether the real ``path`` (links followed) lies in the real folder ``root``."""
    real, top = os.path.realpath(path), os.path.realpath(root)
    return real == top or real.startswith(top.rstrip(os.sep) + os.sep)


def _package_roots(package: str, urdf_dir: Path) -> list[Path]:
    """The folders a ``package://package/...`` may be read from (module docstring)."""
    roots = [folder for folder in (urdf_dir, *urdf_dir.parents) if folder.name == package][:1]
    below = urdf_dir / package
    if below.is_dir():
        roots.append(below)
    return roots


def _candidates(filename: str, urdf_dir: Path) -> list[tuple[Path, Path]] | MeshFile:
    """Where ``filename`` may be, as (root it must stay in, path) pairs; or why nowhere."""
    if filename.startswith("package://"):
        parts = PurePosixPath(filename[len("package://"):]).parts
        if len(parts) < 2 or ".." in parts:
            return MeshFile(None, f"{filename!r} climbs out of its package", True)
        roots = _package_roots(parts[0], urdf_dir)
        if not roots:
            return MeshFile(None, f"package {parts[0]!r} does not hold the URDF", False)
        return [(root, root.joinpath(*parts[1:])) for root in roots]
    if "://" in filename or filename.startswith("file:"):
        return MeshFile(None, f"{filename!r} is an address, not a path in the package", True)
    relative = PurePosixPath(filename)
    if relative.is_absolute() or Path(filename).is_absolute():
        return MeshFile(None, f"{filename!r} is an absolute path", True)
    if ".." in relative.parts:
        return MeshFile(None, f"{filename!r} climbs out of the URDF's folder with ..", True)
    return [(urdf_dir, urdf_dir.joinpath(*relative.parts))]


def mesh_file(filename: str, urdf_dir: Path) -> MeshFile:
    """The file a URDF mesh ``filename`` names, if the module's rules allow reading it.

    Parameters
    ----------
    filename : str
        The ``<mesh filename=...>`` text.
    urdf_dir : Path
        The URDF's folder.
    """
    candidates = _candidates(filename, Path(os.path.abspath(urdf_dir)))
    if isinstance(candidates, MeshFile):
        return candidates
    for root, candidate in candidates:
        if not candidate.exists():
            continue
        if not _inside(candidate, root):
            return MeshFile(None, f"{filename!r} is a link to outside the package", True)
        if candidate.is_file():
            return MeshFile(Path(os.path.realpath(candidate)), "", False)
    return MeshFile(None, f"{filename!r} not found", False)


def mesh_bytes(num_vertices: int, num_triangles: int) -> int:
    """Bytes a mesh takes in the page before base64 (float32 x 3 a vertex, uint32 x 3 a
    triangle), as counted against :data:`MAX_MESH_BYTES`.
    """
    return 12 * (int(num_vertices) + int(num_triangles))


def over_budget(sizes: dict[str, int], budget: int = MAX_MESH_BYTES) -> set[str]:
    """The meshes to leave out so that the others fit ``budget`` [bytes]: the largest first.

    Parameters
    ----------
    sizes : dict of str to int
        Bytes of each distinct mesh, by a key (e.g. its file).
    """
    left, total = set(), sum(sizes.values())
    for key in sorted(sizes, key=lambda k: (-sizes[k], k)):
        if total <= budget:
            break
        left.add(key)
        total -= sizes[key]
    return left
