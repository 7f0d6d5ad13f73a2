"""The model file: named arrays plus JSON metadata, versioned and checksummed.

Layout: an uncompressed ZIP archive (NumPy's ``.npz`` layout, so ``numpy.load`` reads the
arrays) holding one ``NAME.npy`` per array and ``meta.json``. The metadata carries
``format`` = :data:`FORMAT`, ``version`` = :data:`VERSION` and ``checksum``, the SHA-256 of
every array's name, dtype, shape and bytes in name order. Entries carry a fixed timestamp,
so the same model always gives the same bytes. Writing is atomic.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from .exceptions import ModelFileError
from .fileio import atomic_write_bytes

FORMAT = "oc-imitation-model"
#: 3: the file carries what a reproduction needs (end effectors, objects and where they were,
#: the demonstrations' rate and duration).
VERSION = 4
_META = "meta.json"
_EPOCH = (1980, 1, 1, 0, 0, 0)


def checksum(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 (hex) of the arrays' names, dtypes, shapes and contents, in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def write_model_file(path: str | os.PathLike, arrays: dict[str, np.ndarray],
                     meta: dict[str, object]) -> None:
    """Write ``arrays`` and ``meta`` (JSON-serialisable) to ``path`` atomically."""
    full = {"format": FORMAT, "version": VERSION, "checksum": checksum(arrays), **meta}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            npy = io.BytesIO()
            np.lib.format.write_array(npy, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            zf.writestr(zipfile.ZipInfo(f"{name}.npy", _EPOCH), npy.getvalue())
        zf.writestr(zipfile.ZipInfo(_META, _EPOCH), json.dumps(full, sort_keys=True, indent=1))
    atomic_write_bytes(path, buf.getvalue())


def read_model_file(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, object]]:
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
            arrays = {n[:-4]: np.lib.format.read_array(io.BytesIO(zf.read(n)), allow_pickle=False)
                      for n in names if n.endswith(".npy")}
    except ModelFileError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise ModelFileError(path, f"{foreign} (or a truncated or corrupted one: {exc})") from None
    if checksum(arrays) != meta.get("checksum"):
        raise ModelFileError(path, "corrupted model file (checksum mismatch); re-run "
                             "`oc-imitation learn`")
    return arrays, meta
