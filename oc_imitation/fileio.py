"""Atomic output files (a failed command never leaves a partial file behind), and TOML input.

Every output of oc-imitation (model files, demo folders, figures, reports) is written to a
temporary file in the destination's own folder and moved into place with :func:`os.replace`,
which is atomic on POSIX and Windows when source and destination share a file system.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import tomllib
from collections.abc import Iterator
from pathlib import Path

from .exceptions import InputError


def read_toml(path: str | os.PathLike, error: type[InputError] = InputError) -> dict:
    """Parse the TOML file ``path`` (``signals.toml``, task configs).

    Raises
    ------
    InputError
        Of class ``error``: the file cannot be read, is not UTF-8 text, or is malformed TOML.
    """
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise error(path, f"malformed TOML ({exc})") from None
    except UnicodeDecodeError:
        raise error(path, f"not UTF-8 text; save {path.name} as UTF-8") from None
    except OSError as exc:
        raise error(path, f"cannot read file ({exc.strerror})") from None


def check_destination(path: str | os.PathLike) -> Path:
    """Check, before any work is done, that an output file can be created at ``path``.

    Raises
    ------
    InputError
        ``path`` is a folder, or its folder does not exist or is not a folder.
    """
    final = Path(path)
    folder = final.parent if str(final.parent) else Path(".")
    if final.is_dir():
        raise InputError(final, "is a folder; give a file name for the output")
    if not folder.is_dir():
        raise InputError(final, f"folder {folder} does not exist; create it first or write "
                         "the output elsewhere")
    return final


def output_dir(path: str | os.PathLike) -> Path:
    """Create the output folder ``path`` (and its parents) if needed.

    Raises
    ------
    InputError
        ``path`` or one of its parents is a file, or the folder cannot be created.
    """
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(folder, "exists and is not a folder; give an output folder") from None
    except OSError as exc:
        raise InputError(folder, f"cannot create the output folder ({exc.strerror})") from None
    return folder


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it onto ``path``.

    Parameters
    ----------
    path : str or path-like
        Final destination. Its folder must exist.

    Yields
    ------
    Path
        A fresh temporary file in the same folder (same suffix, so libraries that pick a
        format from the extension, e.g. matplotlib, still work). Write to it by name.

    Raises
    ------
    InputError
        The destination cannot be written (see :func:`check_destination`).

    Notes
    -----
    If the ``with`` body raises, the temporary file is removed and ``path`` is untouched.
    """
    final = check_destination(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=f".tmp{final.suffix}",
                                   dir=final.parent if str(final.parent) else ".")
    except OSError as exc:
        raise InputError(final, f"cannot write here ({exc.strerror})") from None
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp makes the file private (0600); give the result the usual permissions instead.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)
    try:
        yield tmp_path
        os.replace(tmp_path, final)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_path`)."""
    atomic_write_bytes(path, text.encode(encoding))
