"""The model file's container: named arrays plus JSON metadata, versioned and checksummed.

What the arrays and metadata are is :data:`oc_imitation.modelfields.FIELDS`; this module only
stores and checks the container.

Layout: an uncompressed ZIP archive (NumPy's ``.npz`` layout, so ``numpy.load`` reads the
arrays) holding one ``NAME.npy`` per array and ``meta.json``. The metadata carries
``format`` = :data:`FORMAT`, ``version`` = :data:`VERSION` and ``checksum``, the SHA-256 of
every array's name, dtype, shape and bytes in name order, then of the rest of the metadata
(canonical JSON). Entries carry a fixed timestamp, so the same model always gives the same
bytes. Writing is atomic.

Reading trusts nothing before it is checked: duplicate members are refused, and every size
an entry declares (the ZIP's uncompressed sizes, each ``.npy`` header's shape x item size) is
checked against :data:`MAX_BYTES` and against each other before any byte is inflated or any
array allocated, so a ZIP bomb or an array declaring 10^12 elements costs nothing.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import ModelFileError
from .fileio import atomic_write_bytes

FORMAT = "oc-imitation-model"
#: The format's version: a reader refuses a file of another one. Each entry's version is its
#: ``since`` in :data:`~.modelfields.FIELDS`.
VERSION = 11
#: Most uncompressed bytes a model file may declare, all members together (a model of 20
#: states over a few hundred signals is a few MB).
MAX_BYTES = 256 * 2**20
#: Most members a model file may hold.
MAX_MEMBERS = 256
_META = "meta.json"
_EPOCH = (1980, 1, 1, 0, 0, 0)


def checksum(arrays: dict[str, np.ndarray], meta: dict[str, object]) -> str:
    """Return the SHA-256 (hex) of the arrays and of ``meta`` but its ``checksum``.

    The arrays' names, dtypes, shapes and contents, in name order, then ``meta`` as canonical
    JSON (sorted keys).
    """
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    rest = {k: v for k, v in meta.items() if k != "checksum"}
    h.update(b"meta|" + json.dumps(rest, sort_keys=True, separators=(",", ":")).encode())
    return h.hexdigest()


def write_model_file(path: str | os.PathLike, arrays: dict[str, np.ndarray],
                     meta: dict[str, object]) -> None:
    """Write ``arrays`` and ``meta`` (JSON-serialisable) to ``path`` atomically."""
    full: dict[str, object] = {"format": FORMAT, "version": VERSION, **meta}
    full["checksum"] = checksum(arrays, json.loads(json.dumps(full)))  # as it will be read
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            npy = io.BytesIO()
            np.lib.format.write_array(npy, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            zf.writestr(zipfile.ZipInfo(f"{name}.npy", _EPOCH), npy.getvalue())
        zf.writestr(zipfile.ZipInfo(_META, _EPOCH), json.dumps(full, sort_keys=True, indent=1))
    atomic_write_bytes(path, buf.getvalue())


def read_model_file(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a model file; every way it can be wrong is a :class:`ModelFileError`.

    Returns
    -------
    arrays : dict of str -> array
    meta : dict
    """
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(path, "no such model file; create one with `oc-imitation learn`")
    foreign = "not an oc-imitation model file; create one with `oc-imitation learn`"
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            _check_members(path, zf)
            if _META not in names:
                raise ModelFileError(path, foreign)
            try:
                meta = json.loads(zf.read(_META).decode("utf-8"))
            except (ValueError, UnicodeDecodeError):
                raise ModelFileError(path, "corrupted model file (unreadable metadata); "
                                     "re-run `oc-imitation learn`") from None
            if not isinstance(meta, dict) or meta.get("format") != FORMAT:
                raise ModelFileError(path, foreign)
            if meta.get("version") != VERSION:
                raise ModelFileError(path, f"model file format version {meta.get('version')!r}; "
                                     f"this oc-imitation reads version {VERSION}: re-run "
                                     "`oc-imitation learn` to rebuild it")
            arrays = {n[:-4]: _read_npy(path, zf, zf.getinfo(n)) for n in names
                      if n.endswith(".npy")}
    except ModelFileError:
        raise
    # NotImplementedError: a flipped bit in a member's header names a compression method
    # zipfile does not have
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError,
            NotImplementedError) as exc:
        raise ModelFileError(path, f"{foreign} (or a truncated or corrupted one: {exc})") from None
    if checksum(arrays, meta) != meta.get("checksum"):
        raise ModelFileError(path, "corrupted model file (checksum mismatch: its arrays or "
                             "metadata were altered); re-run `oc-imitation learn`")
    return arrays, meta


def _check_members(path: Path, zf: zipfile.ZipFile) -> None:
    """Refuse duplicate members and declared sizes beyond :data:`MAX_BYTES`.

    From the ZIP's directory alone (nothing inflated yet).
    """
    infos = zf.infolist()
    if len(infos) > MAX_MEMBERS:
        raise ModelFileError(path, f"{len(infos)} members, more than a model file holds "
                             f"({MAX_MEMBERS}); not a model written by `oc-imitation learn`")
    seen: set[str] = set()
    for info in infos:
        if info.filename in seen:
            raise ModelFileError(path, f"member {info.filename!r} appears twice; the file was "
                                 "altered: re-run `oc-imitation learn`")
        seen.add(info.filename)
    declared = sum(info.file_size for info in infos)
    if declared > MAX_BYTES:
        raise ModelFileError(path, f"declares {declared / 2**20:.0f} MiB of content, more than "
                             f"a model file may hold ({MAX_BYTES // 2**20} MiB); refused unread "
                             "(a ZIP bomb?)")


def _read_npy(path: Path, zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    """One ``.npy`` member, its header checked against the member's declared size first."""
    with zf.open(info) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise ValueError(f"{info.filename}: unsupported .npy version {version}")
        if dtype.hasobject:
            raise ValueError(f"{info.filename}: object arrays are not allowed")
        count = 1
        for k in shape:
            count *= int(k)
        if count * dtype.itemsize != info.file_size - f.tell():
            raise ModelFileError(path, f"member {info.filename!r} declares an array of shape "
                                 f"{tuple(shape)} ({count * dtype.itemsize} bytes) but holds "
                                 f"{info.file_size - f.tell()}; the file was altered: re-run "
                                 "`oc-imitation learn`")
        data = f.read()
    array = np.frombuffer(data, dtype=dtype, count=count)
    return array.reshape(shape, order="F" if fortran else "C").copy()
