"""The run id: one name for every output of one command, the same for identical runs.

A command's outputs (``summary.json``, ``reproduction.json``, the model file's metadata) carry
``run_id``, a digest of what decides them: the command, its input files' bytes and its
settings, and the version of oc-imitation. Two runs with the same inputs and settings write the same id (and so the same
files, wall times aside); outputs of different runs never share one, so a set that mixed two
runs would show it.
"""

from __future__ import annotations

import hashlib
import os
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

#: Hex digits of a run id.
RUN_ID_DIGITS = 16


def _version() -> str:
    try:
        return version("oc-imitation")
    except PackageNotFoundError:  # pragma: no cover - a source tree without metadata
        return "unknown"


def file_digest(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (hex); ``"missing"`` where it cannot be read."""
    digest = hashlib.sha256()
    try:
        with Path(path).open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    except OSError:
        return "missing"
    return digest.hexdigest()


def run_id(*parts: object) -> str:
    """Return the run id of a command from what decides its outputs.

    Parameters
    ----------
    *parts : object
        The command's name, its settings and the digests of its input files
        (:func:`file_digest`), each turned into text by ``repr``.

    Returns
    -------
    str
        :data:`RUN_ID_DIGITS` hex digits.
    """
    digest = hashlib.sha256(_version().encode())
    for part in parts:
        digest.update(b"\x00" + repr(part).encode())
    return digest.hexdigest()[:RUN_ID_DIGITS]
