"""Demo folders on disk: one CSV per demonstration plus an optional ``signals.toml``.

Format
------
- One ``*.csv`` per demonstration (UTF-8 text, comma separated, a header row). A column
  ``t`` holds the sample times in seconds and must strictly increase; without it the samples
  are uniform at ``rate_hz``. Every other column is a signal; all files carry the same signal
  columns (in any order). Every cell is a finite number of magnitude at most
  :data:`MAX_MAGNITUDE`; blank lines are skipped.
- ``signals.toml`` (optional)::

      rate_hz = 15
      task_object = "pan"    # what <ee>_rel_<axis> signals are relative to (default "object")
      [signals.r_sfe]
      group = "joint"        # one of GROUPS
      range = 4.2            # span the sensor can report, column unit, > 0
      resolution = 0.005     # smallest meaningful change, column unit, > 0, <= range

Defaults for what ``signals.toml`` leaves out: ``rate_hz`` = :data:`DEFAULT_RATE_HZ`;
group ``"other"``; ``range`` = the signal's span over all demonstrations (1 if it never
changes); ``resolution`` = :data:`DEFAULT_RESOLUTION_FRACTION` x ``range``.

Hidden files (``.name.csv``: editors' backups and lock files, the temporary files of a
command still writing) are not demonstrations. A ``*.csv`` entry that is not a regular file (a
folder, a FIFO, a dangling link) or cannot be read is skipped with one
:class:`~oc_imitation.exceptions.InputWarning` naming them all.

Outliers: for a signal whose ``range`` is left to the default, a value more than
:data:`OUTLIER_WIDTHS` bulk widths outside the bulk of its signal is reported (an
:class:`~oc_imitation.exceptions.InputWarning` with file and line) and is left out of the
default ``range``, so that one glitch cannot set the scale of a signal alone. The bulk is the
central 98 % of the signal's samples over all demonstrations (the 1st to the 99th percentile);
its width is at least the signal's ``resolution`` when given and 1 % of the bulk's magnitude,
so that a signal resting still (on a joint limit, say) does not make every small move an
outlier. The data themselves are kept as they are.

Every problem raises :class:`~oc_imitation.exceptions.DemonstrationError` naming the file,
the line (and column) and what to do.
"""

from __future__ import annotations

import csv
import io
import math
import os
import stat
import warnings
from pathlib import Path

import numpy as np

from ..exceptions import DemonstrationError, InputWarning
from ..fileio import atomic_dir
from .dataset import TASK_OBJECT, Demonstration, DemonstrationSet, Signal
from .names import check_grammar, check_printable
from .plausible import check_size, check_times
from .sensors import DEFAULT_RATE_HZ, DEFAULT_RESOLUTION_FRACTION, read_signals_toml, sensor_signal

#: Fewest samples a demonstration may have (an HMM segment and a slope need a few).
MIN_SAMPLES = 3
#: Largest magnitude accepted in a cell: beyond it variances overflow, and such values are
#: almost always a recorder's "no data" sentinel (e.g. 1.7977e308) rather than a reading.
MAX_MAGNITUDE = 1e100
TIME_COLUMN = "t"
SIGNALS_FILE = "signals.toml"
#: A value this many bulk widths (1st to 99th percentile) outside the bulk is an outlier.
OUTLIER_WIDTHS = 10.0
#: Outliers named one by one in the warning; the rest are counted.
_OUTLIERS_SHOWN = 3


def _header_names(path: Path, header: list[str], line: int) -> list[str]:
    """Return the column names of a CSV's header row: printable, non-empty, distinct, not numbers."""
    names = [cell.strip() for cell in header]
    for name in names:
        check_printable(path, name, line)
    for j, name in enumerate(names, start=1):
        if not name:
            raise DemonstrationError(path, f"column {j} has an empty name in the header row",
                                     line=line)
        if names.index(name) != j - 1:
            raise DemonstrationError(path, f"column name {name!r} appears twice in the header",
                                     line=line)
        try:
            float(name)
        except ValueError:
            continue
        raise DemonstrationError(path, f"header cell {name!r} is a number; the first row "
                                 "must name the columns (e.g. t,x,y)", line=line)
    return names


def _read_table(path: Path) -> tuple[list[str], np.ndarray, list[int]]:
    """Header, numeric cells (array, shape (n_rows, n_columns)) and line number of each row."""
    check_size(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DemonstrationError(path, f"cannot read file ({exc.strerror})") from None
    if b"\x00" in raw:
        raise DemonstrationError(path, "binary file, not a CSV text file; export the "
                                 "demonstration as comma-separated UTF-8 text")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise DemonstrationError(path, "not UTF-8 text; re-export the CSV as UTF-8",
                                 line=line) from None
    rows: list[tuple[int, list[str]]] = []
    reader = csv.reader(io.StringIO(text, newline=""))
    line = 1
    try:
        for row in reader:
            if any(cell.strip() for cell in row):
                rows.append((line, row))
            line = reader.line_num + 1
    except csv.Error as exc:
        raise DemonstrationError(path, f"not a valid CSV file ({exc})", line=line) from None
    if not rows:
        raise DemonstrationError(path, "file is empty; a header row and data rows are needed")
    header_line, header = rows[0]
    names = _header_names(path, header, header_line)
    data = np.empty((len(rows) - 1, len(names)))
    for i, (line, row) in enumerate(rows[1:]):
        if len(row) != len(names):
            raise DemonstrationError(path, f"row has {len(row)} cells but the header has "
                                     f"{len(names)}", line=line)
        for j, cell in enumerate(row):
            try:
                value = float(cell.strip())
            except ValueError:
                raise DemonstrationError(path, f"column {j + 1} ({names[j]!r}): {cell!r} is "
                                         "not a number", line=line) from None
            if not math.isfinite(value):
                raise DemonstrationError(path, f"column {j + 1} ({names[j]!r}): {cell.strip()}"
                                         " is not finite; fill or remove the gap", line=line)
            if abs(value) > MAX_MAGNITUDE:
                raise DemonstrationError(path, f"column {j + 1} ({names[j]!r}): {cell.strip()} "
                                         f"exceeds {MAX_MAGNITUDE:g} in magnitude (a 'no data' "
                                         "sentinel?); fill or remove the gap, or rescale the "
                                         "column", line=line)
            data[i, j] = value
    return names, data, [line for line, _ in rows[1:]]


#: What a missing column breaks, for a demonstration of a folder.
SAME_COLUMNS = "every demonstration needs the same signal columns"


def _as_demo(path: Path, names: list[str], data: np.ndarray, lines: list[int],
             signal_names: list[str], rate_hz: float, needed: str = SAME_COLUMNS) -> Demonstration:
    """Check a parsed table and order its columns as ``signal_names``.

    ``needed`` says what a missing column breaks, in its error.
    """
    n = data.shape[0]
    if n == 0:
        raise DemonstrationError(path, "header only, no data rows")
    if n < MIN_SAMPLES:
        raise DemonstrationError(path, f"only {n} sample(s); a demonstration needs at least "
                                 f"{MIN_SAMPLES}")
    missing = [s for s in signal_names if s not in names]
    if missing:
        raise DemonstrationError(path, f"missing column(s) {', '.join(missing)}; {needed}")
    if TIME_COLUMN in names:
        t = data[:, names.index(TIME_COLUMN)]
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            raise DemonstrationError(path, f"time column {TIME_COLUMN!r} does not increase "
                                     f"({t[bad[0]]:g} then {t[bad[0] + 1]:g}); sort the rows or "
                                     "drop duplicates", line=lines[bad[0] + 1])
        check_times(path, t, rate_hz)
    else:
        t = np.arange(n) / rate_hz
    values = data[:, [names.index(s) for s in signal_names]]
    return Demonstration(t=t, values=values, source=str(path))


def _is_demo_name(name: str) -> bool:
    return name.endswith(".csv") and not name.startswith(".")


def _demo_files(folder: Path) -> list[Path]:
    """Return the demonstration CSVs of ``folder`` in name order.

    Visible regular readable ``*.csv`` files; the other ``*.csv`` entries are skipped with one
    warning.
    """
    files, skipped = [], []
    for p in sorted(folder.iterdir()):
        if not _is_demo_name(p.name):
            continue
        try:
            regular = stat.S_ISREG(os.stat(p).st_mode)  # never open a FIFO: it would block
        except OSError:
            skipped.append(f"{p.name} (a dangling link)" if p.is_symlink() else f"{p.name} (cannot stat)")
            continue
        if not regular:
            skipped.append(f"{p.name} (not a regular file)")
        elif not os.access(p, os.R_OK):
            skipped.append(f"{p.name} (not readable)")
        else:
            files.append(p)
    if skipped:
        warnings.warn(f"{folder}: skipped {', '.join(skipped)}", InputWarning, stacklevel=3)
    return files


def input_files(folder: str | os.PathLike) -> list[Path]:
    """Return the files :func:`load_demo_folder` reads in ``folder``.

    Its demonstration CSVs and ``signals.toml`` that are regular files, sorted by name (none if it
    cannot be listed).
    """
    try:
        return sorted(p for p in Path(folder).iterdir()
                      if (_is_demo_name(p.name) or p.name == SIGNALS_FILE) and p.is_file())
    except OSError:
        return []


def reads(folder: str | os.PathLike, path: str | os.PathLike) -> bool:
    """Tell whether :func:`load_demo_folder` on ``folder`` reads the file ``path``.

    Or would read it, once it exists: a command writing there would overwrite or add to its own
    input.
    """
    target, where = Path(path), Path(folder)
    try:
        same_folder = os.path.samefile(target.parent if str(target.parent) else ".", where)
    except OSError:
        return False
    if same_folder and (_is_demo_name(target.name) or target.name == SIGNALS_FILE):
        return True
    if not target.exists():
        return False
    try:
        inputs = [p for p in where.iterdir() if _is_demo_name(p.name) or p.name == SIGNALS_FILE]
        return any(os.path.samefile(target, p) for p in inputs if p.exists())
    except OSError:
        return False


def _set_outliers_aside(names: list[str], demos: list[Demonstration], lines: list[list[int]],
                        specs: dict[str, dict[str, object]]) -> list[list[np.ndarray]]:
    """Set each signal's outliers aside in each demonstration, for the default ranges.

    The rule is in the module docstring; the outliers are reported with file and line. A
    signal whose range ``signals.toml`` gives is left whole: no outlier can set its range.
    """
    found: list[str] = []
    bulk: list[list[np.ndarray]] = []
    for j, name in enumerate(names):
        if "range" in specs.get(name, {}):
            bulk.append([d.values[:, j] for d in demos])
            continue
        pooled = np.concatenate([d.values[:, j] for d in demos])
        lo, hi = np.percentile(pooled, [1.0, 99.0])
        resolution = float(specs.get(name, {}).get("resolution", 0.0))  # type: ignore[arg-type]
        width = max(hi - lo, resolution, DEFAULT_RESOLUTION_FRACTION * max(abs(lo), abs(hi)))
        margin = OUTLIER_WIDTHS * width
        keep = [(d.values[:, j] >= lo - margin) & (d.values[:, j] <= hi + margin) for d in demos]
        bulk.append([d.values[k, j] for d, k in zip(demos, keep)])
        for d, k, ln in zip(demos, keep, lines):
            found += [f"{d.source}:{ln[i]} ({name} = {d.values[i, j]:g})" for i in np.flatnonzero(~k)]
    if found:
        more = len(found) - _OUTLIERS_SHOWN
        warnings.warn(f"{len(found)} outlying value(s), far outside their signal's bulk, do not "
                      f"set its default range: {', '.join(found[:_OUTLIERS_SHOWN])}"
                      + (f" and {more} more" if more > 0 else "")
                      + "; check them, or give the range in signals.toml", InputWarning,
                      stacklevel=3)
    return bulk


def load_demo_folder(path: str | os.PathLike) -> DemonstrationSet:
    """Load a demo folder (format in the module docstring).

    Parameters
    ----------
    path : str or path-like
        Folder holding ``*.csv`` files (sorted by name) and optionally ``signals.toml``.

    Returns
    -------
    DemonstrationSet
        Signals in the column order of the first file (``t`` excluded).
    """
    folder = Path(path)
    if not folder.is_dir():
        raise DemonstrationError(folder, "not a folder; give the folder of the demonstration CSVs")
    files = _demo_files(folder)
    if len(files) < 2:
        raise DemonstrationError(folder, f"{len(files)} demonstration CSV file(s) found; at "
                                 "least 2 are needed (one *.csv per demonstration)")
    toml_path = folder / SIGNALS_FILE
    rate_hz, specs, task_object = (read_signals_toml(toml_path) if toml_path.is_file()
                                   else (DEFAULT_RATE_HZ, {}, TASK_OBJECT))
    tables = [(f, *_read_table(f)) for f in files]
    names0 = [n for n in tables[0][1] if n != TIME_COLUMN]
    if not names0:
        raise DemonstrationError(files[0], "no signal column (only 't'); add one column per signal")
    for f, names, _, _ in tables[1:]:
        extra = [n for n in names if n != TIME_COLUMN and n not in names0]
        if extra:
            raise DemonstrationError(f, f"column(s) {', '.join(extra)} not in {files[0].name}; "
                                     f"{SAME_COLUMNS}")
    demos = [_as_demo(f, names, data, lines, names0, rate_hz) for f, names, data, lines in tables]
    unknown = sorted(set(specs) - set(names0))
    if unknown:
        raise DemonstrationError(toml_path, f"describes signal(s) {', '.join(unknown)} that no "
                                 "CSV has; fix the name or remove the section")
    bulk = _set_outliers_aside(names0, demos, [lines for _, _, _, lines in tables], specs)
    signals = tuple(sensor_signal(n, specs.get(n, {}), bulk[j], toml_path)
                    for j, n in enumerate(names0))
    for s in signals:
        check_grammar(toml_path, s)
    return DemonstrationSet(signals=signals, demos=demos, rate_hz=rate_hz, source=str(folder),
                            task_object=task_object)


def load_demo_csv(path: str | os.PathLike, signals: tuple[Signal, ...] | list[Signal],
                  rate_hz: float = DEFAULT_RATE_HZ) -> Demonstration:
    """Load one demonstration CSV with the columns ``signals`` (extra columns are ignored).

    Returns
    -------
    Demonstration
        ``values`` of shape (n_samples, len(signals)), columns in the order of ``signals``.
    """
    path = Path(path)
    if path.exists() and not path.is_file():
        raise DemonstrationError(path, "is not a regular file (a folder, FIFO or device); give "
                                 "a demonstration CSV")
    if not path.is_file():
        raise DemonstrationError(path, "no such file; give a demonstration CSV")
    names, data, lines = _read_table(path)
    return _as_demo(path, names, data, lines, [s.name for s in signals], rate_hz,
                    "the model reads them: a scored CSV needs every signal column of its model(s)")


def _toml_key(name: str) -> str:
    return name if name.replace("_", "").replace("-", "").isalnum() and name.isascii() \
        else '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def save_demo_folder(demo_set: DemonstrationSet, path: str | os.PathLike) -> None:
    """Write ``demo_set`` as a demo folder that :func:`load_demo_folder` reads back exactly.

    Files are ``demo_000.csv``, ``demo_001.csv``, ... (with a ``t`` column; values written with
    ``repr`` so they round-trip bit for bit) and ``signals.toml``. The folder is written beside
    and swapped in whole (:func:`~oc_imitation.fileio.atomic_dir`): an earlier folder at
    ``path`` is replaced, never merged with.
    """
    folder = Path(path)
    folder.parent.mkdir(parents=True, exist_ok=True)
    with atomic_dir(folder) as staging:
        write_demo_files(demo_set, staging)


def write_demo_files(demo_set: DemonstrationSet, folder: Path) -> None:
    """Write the files of :func:`save_demo_folder` plainly into the existing, private ``folder``.

    ``folder`` is the staging folder of :func:`~oc_imitation.fileio.atomic_dir`.
    """
    header = ",".join([TIME_COLUMN, *demo_set.names])
    for k, demo in enumerate(demo_set.demos):
        lines = [header]
        lines += [",".join(repr(float(v)) for v in (t, *row)) for t, row in zip(demo.t, demo.values)]
        (folder / f"demo_{k:03d}.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    toml = [f"rate_hz = {float(demo_set.rate_hz)!r}"]
    if demo_set.task_object != TASK_OBJECT:
        toml.append(f'task_object = "{demo_set.task_object}"')
    toml.append("")
    for s in demo_set.signals:
        toml += [f"[signals.{_toml_key(s.name)}]", f'group = "{s.group}"',
                 f"range = {float(s.range)!r}", f"resolution = {float(s.resolution)!r}", ""]
    (folder / SIGNALS_FILE).write_text("\n".join(toml), encoding="utf-8")
