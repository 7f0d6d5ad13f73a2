"""The robot's current posture from a file (``reproduce --start-from FILE``).

Two forms, by the file's suffix:

* ``.json``: one object ``{"joint": value, ...}`` [rad, or m for a prismatic joint], e.g.
  a recorded ``sensor_msgs/JointState`` turned into a mapping;
* ``.csv``: a header row of joint names and at least one row of values; the last row is the
  posture (a joint-state log ends with the current one). A column named ``t``, ``time`` or
  ``stamp`` is ignored.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path

from ..exceptions import InputError
from ..fileio import read_small_text

#: Largest size of a posture file read [bytes].
MAX_FILE_BYTES = 16 << 20
#: CSV columns that are not joints.
TIME_COLUMNS = ("t", "time", "stamp")


def _value(source: str, joint: str, value: object) -> float:
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise InputError(source, f"{joint}: {value!r} is not a number") from None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(source, f"{joint}: expected a finite number (rad, or m), got {value!r}")
    return float(value)


def read_start_posture(path: str | os.PathLike) -> dict[str, float]:
    """Joint name -> position [rad or m] of the posture in ``path`` (module docstring).

    Raises
    ------
    InputError
        A missing, too large or malformed file, a suffix other than .json or .csv, or a value
        that is not a finite number; the message names the file.
    """
    source = os.fspath(path)
    suffix = Path(path).suffix.lower()
    if suffix not in (".json", ".csv"):
        raise InputError(source, "a posture file is .json ({joint: rad}) or .csv (a header of "
                         "joint names and a row of values)")
    text = read_small_text(path, MAX_FILE_BYTES, "posture file")
    return _from_json(text, source) if suffix == ".json" else _from_csv(text, source)


def _from_json(text: str, source: str) -> dict[str, float]:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(source, f"not JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(doc, dict) or not doc:
        raise InputError(source, "expected one JSON object {joint: rad, ...}")
    return {str(j): _value(source, str(j), v) for j, v in doc.items()}


def _from_csv(text: str, source: str) -> dict[str, float]:
    rows = [r for r in csv.reader(io.StringIO(text)) if any(c.strip() for c in r)]
    if len(rows) < 2:
        raise InputError(source, "expected a header row of joint names and a row of values")
    header, last = [c.strip() for c in rows[0]], rows[-1]
    if len(last) != len(header):
        raise InputError(source, f"the last row has {len(last)} values for {len(header)} columns")
    if len(set(header)) != len(header) or "" in header:
        raise InputError(source, "the header must name each column once")
    return {j: _value(source, j, v) for j, v in zip(header, last) if j.lower() not in TIME_COLUMNS}

def check_joints(posture: dict[str, float], joints: list[str], source: str) -> None:
    """Raise an :class:`InputError` naming ``source`` for a joint the URDF lacks.

    ``joints`` are the URDF's; ``posture`` may name only them.
    """
    unknown = [j for j in posture if j not in joints]
    if unknown:
        raise InputError(source, f"{', '.join(unknown)}: no such joint in the robot's URDF "
                         f"(joints: {', '.join(joints)})")
