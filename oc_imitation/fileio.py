"""Atomic output files and folders, and TOML input.

A failed or killed command never leaves a partial output behind.

Every output of oc-imitation (model files, demo folders, figures, reports) is written to a
temporary file in the destination's own folder and moved into place with :func:`os.replace`,
which is atomic on POSIX and Windows when source and destination share a file system.

Temporary names are hidden and marked (``.NAME.XXXXXXXX.oc-tmp[.SUFFIX]``, :data:`TEMP_MARK`), so
no reader of the project takes one for an input (the demo loader skips hidden files). Their
writer holds an advisory lock (:func:`fcntl.flock`) on them while it works; the lock dies with
the process, so :func:`remove_stale_temps` can tell the leftovers of a killed command (unlocked)
from the files of one still running (locked), and the next command cleans the former.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import shutil
import signal
import stat
import tempfile
import tomllib
from collections.abc import Iterator, Sequence
from pathlib import Path

from .exceptions import InputError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no locks, stale temporary files are kept
    fcntl = None  # type: ignore[assignment]

#: Marks the temporary files and folders of oc-imitation (see the module docstring).
TEMP_MARK = ".oc-tmp"
_TEMP_NAME = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{8}" + re.escape(TEMP_MARK) + r"(\.[^.]*)?$")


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


def read_small_text(path: str | os.PathLike, max_bytes: int, what: str) -> str:
    """Read the UTF-8 text of a file the user named, refusing it unread beyond ``max_bytes``.

    Raises
    ------
    InputError
        Naming the file: it is missing, larger than ``max_bytes``, or not UTF-8 text;
        ``what`` names the kind of file expected.
    """
    source, p = os.fspath(path), Path(path)
    if not p.is_file():
        raise InputError(source, f"{what} not found")
    if p.stat().st_size > max_bytes:
        raise InputError(source, f"larger than {max_bytes} bytes: not a {what}")
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(source, "not UTF-8 text") from None
    except OSError as exc:
        raise InputError(source, f"cannot read file ({exc.strerror})") from None


def _lock(fd: int) -> None:
    """Mark a temporary file or folder as in use until ``fd`` is closed (or the process dies)."""
    if fcntl is not None:
        fcntl.flock(fd, fcntl.LOCK_EX)


def _probe_writable(folder: Path, shown: Path) -> None:
    """Create and remove a temporary file in ``folder``.

    The only test of writability that holds for root, read-only mounts and ACLs alike.
    """
    try:
        fd, tmp = tempfile.mkstemp(prefix=".probe.", suffix=TEMP_MARK, dir=folder)
    except OSError as exc:
        raise InputError(shown, f"cannot write in {folder} ({exc.strerror}); write the output "
                         "elsewhere") from None
    os.close(fd)
    os.unlink(tmp)


def check_destination(path: str | os.PathLike, inputs: Sequence[str | os.PathLike] = ()) -> Path:
    """Check, before any work is done, that an output file can be created at ``path``.

    Parameters
    ----------
    path : str or path-like
        The output file.
    inputs : sequence of path-like, optional
        Files the same command reads; writing over one of them is refused.

    Raises
    ------
    InputError
        ``path`` is a folder, a device or another non-regular file, one of ``inputs``, or its
        folder does not exist, is not a folder or cannot be written.
    """
    final = Path(path)
    folder = final.parent if str(final.parent) else Path(".")
    if final.is_dir():
        raise InputError(final, "is a folder; give a file name for the output")
    with contextlib.suppress(OSError):
        if not stat.S_ISREG(os.stat(final).st_mode):
            raise InputError(final, "is not a regular file (a device, FIFO or socket); give a "
                             "file name for the output")
        for source in inputs:
            with contextlib.suppress(OSError):
                if os.path.samefile(final, source):
                    raise InputError(final, "is an input of this command; write the output "
                                     "elsewhere")
    if not folder.is_dir():
        raise InputError(final, f"folder {folder} does not exist; create it first or write "
                         "the output elsewhere")
    _probe_writable(folder, final)
    return final


def output_dir(path: str | os.PathLike) -> Path:
    """Create the output folder ``path`` (and its parents) if needed and check it is writable.

    Raises
    ------
    InputError
        ``path`` or one of its parents is a file, or the folder cannot be created or written.
    """
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(folder, "exists and is not a folder; give an output folder") from None
    except OSError as exc:
        raise InputError(folder, f"cannot create the output folder ({exc.strerror})") from None
    _probe_writable(folder, folder)
    return folder


def check_output_dir(path: str | os.PathLike, names: Sequence[str] = ()) -> Path:
    """Check, creating nothing, that the output folder ``path`` and its files ``names`` can be written.

    The folder (or its nearest existing parent, where it will be created) is a writable folder,
    and no name is taken by a folder, a device or a FIFO.

    Raises
    ------
    InputError
        As :func:`output_dir` and :func:`check_destination` would, before any work.
    """
    folder = Path(path)
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(existing, "exists and is not a folder; give an output folder")
    _probe_writable(existing, folder)
    if existing == folder:
        for name in names:
            check_destination(folder / name)
    return folder


def remove_stale_temps(folder: str | os.PathLike, name: str | None = None) -> list[Path]:
    """Remove the temporary files and folders that killed commands left in ``folder``.

    Parameters
    ----------
    folder : path-like
    name : str, optional
        Only the temporary files of this output name (e.g. ``"model.npz"``); default all.

    Returns
    -------
    list of Path
        What was removed. Entries still locked by a running command are kept.
    """
    if fcntl is None:  # pragma: no cover
        return []
    removed = []
    try:
        entries = list(os.scandir(os.fspath(folder)))
    except OSError:
        return []
    for entry in entries:
        m = _TEMP_NAME.match(entry.name)
        if m is None or (name is not None and m.group("name") != name):
            continue
        try:
            fd = os.open(entry.path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # locked: its command is still running
            os.close(fd)
            continue
        try:
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path, ignore_errors=True)
            else:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(entry.path)
            removed.append(Path(entry.path))
        finally:
            os.close(fd)
    return removed


def _mode_for(final: Path) -> int:
    """Permissions of the output.

    An existing file's own (a 0600 file stays 0600), otherwise the usual ones (0666 less the
    umask).
    """
    with contextlib.suppress(OSError):
        return stat.S_IMODE(os.stat(final).st_mode)
    return 0o666 & ~_umask()


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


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
        A fresh, hidden temporary file in the same folder (same suffix, so libraries that pick
        a format from the extension, e.g. matplotlib, still work). Write to it by name.

    Raises
    ------
    InputError
        The destination cannot be written (see :func:`check_destination`).

    Notes
    -----
    If the ``with`` body raises, the temporary file is removed and ``path`` is untouched. An
    existing ``path`` keeps its permissions.
    """
    final = check_destination(path)
    folder = final.parent if str(final.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=f"{TEMP_MARK}{final.suffix}",
                                   dir=folder)
    except OSError as exc:
        raise InputError(final, f"cannot write here ({exc.strerror})") from None
    tmp_path = Path(tmp)
    try:
        _lock(fd)
        os.chmod(tmp_path, _mode_for(final))
        yield tmp_path
        os.replace(tmp_path, final)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a fresh temporary folder next to ``path``; on success it replaces ``path`` whole.

    An earlier ``path`` (e.g. the demonstrations of an earlier ``run``) is swapped out, never
    merged with: after success ``path`` holds exactly what the ``with`` body wrote. A command
    killed at any moment leaves either the old folder, or the new one, or none, plus hidden
    temporary folders that :func:`remove_stale_temps` cleans.

    Raises
    ------
    InputError
        ``path`` exists and is not a folder, or its parent cannot be written.
    """
    final = Path(path)
    parent = final.parent if str(final.parent) else Path(".")
    if final.exists() and not final.is_dir():
        raise InputError(final, "exists and is not a folder; give an output folder")
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=TEMP_MARK, dir=parent))
        fd = os.open(staging, os.O_RDONLY)
    except OSError as exc:
        raise InputError(final, f"cannot write in {parent} ({exc.strerror})") from None
    try:
        _lock(fd)
        os.chmod(staging, 0o777 & ~_umask())  # mkdtemp makes it private
        yield staging
        with _signals_held():
            _swap_in(staging, final, parent)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    finally:
        os.close(fd)


#: The signals that end a command (Ctrl-C, ``kill``): held back while a folder is swapped in.
ENDING_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold :data:`ENDING_SIGNALS` until the block has run, then deliver them.

    A swap is then never cut in two; a no-op where signals cannot be masked.
    """
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None:  # pragma: no cover - Windows
        yield
        return
    before = mask(signal.SIG_BLOCK, ENDING_SIGNALS)
    try:
        yield
    finally:
        mask(signal.SIG_SETMASK, before)


def _swap_in(staging: Path, final: Path, parent: Path) -> None:
    """Move the folder ``staging`` onto ``final``, the earlier ``final`` moved aside and removed.

    It is moved aside first because rename(2) may replace an empty folder only.
    """
    if final.exists():
        old = tempfile.mkdtemp(prefix=f".{final.name}.", suffix=TEMP_MARK, dir=parent)
        os.rename(final, old)
        os.rename(staging, final)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(staging, final)


def check_own_folder(path: str | os.PathLike, names: Sequence[str]) -> None:
    """Refuse an existing output folder holding anything but the outputs ``names``, or the working folder.

    Hidden temporary files are allowed: :func:`staged_output` replaces the folder whole.

    Raises
    ------
    InputError
        Naming the first entry that is not an output.
    """
    folder = Path(path)
    here = os.path.realpath(os.getcwd())
    if os.path.realpath(folder) in (here, *map(str, Path(here).parents)):
        raise InputError(folder, "is the working folder (or holds it); the output folder is "
                         "replaced whole: give a folder of its own")
    if not folder.is_dir():
        return
    try:
        entries = sorted(os.listdir(folder))
    except OSError as exc:
        raise InputError(folder, f"cannot list the output folder ({exc.strerror})") from None
    foreign = [e for e in entries if e not in names and not _TEMP_NAME.match(e)]
    if foreign:
        raise InputError(folder, f"holds {foreign[0]!r}, which is not an output of this command "
                         f"({len(foreign)} such entries); the folder is replaced whole: give a "
                         "new or empty --out folder")


@contextlib.contextmanager
def staged_output(path: str | os.PathLike, names: Sequence[str]) -> Iterator[Path]:
    """Yield a hidden staging folder beside the output folder ``path``.

    On success it replaces ``path`` whole (:func:`atomic_dir`): ``path`` always holds one
    command's complete set of outputs, the earlier one or this one, never a mix.

    Parameters
    ----------
    path : path-like
        The output folder (its parents are created if needed; it appears only when complete).
    names : sequence of str
        The entries the command may write; an existing folder holding others is refused
        (:func:`check_own_folder`).
    """
    final = Path(os.path.abspath(path))
    check_own_folder(final, names)
    parent = output_dir(final.parent if str(final.parent) else ".")  # the folder comes last
    remove_stale_temps(parent, name=final.name)
    with atomic_dir(final) as staging:
        yield staging


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_path`)."""
    atomic_write_bytes(path, text.encode(encoding))


def json_number(value: float, digits: int = 6) -> float | None:
    """``value`` rounded for a JSON output, or None (JSON's null) where it is not finite."""
    return round(float(value), digits) if math.isfinite(value) else None
