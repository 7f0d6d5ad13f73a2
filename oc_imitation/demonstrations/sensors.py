"""Sensor descriptions of the signals: ``signals.toml`` and the defaults for what it omits.

Each signal has a group (one of :data:`~oc_imitation.demonstrations.dataset.GROUPS`), a
``range`` (the span the sensor can report) and a ``resolution`` (the smallest meaningful
change), both in the column's unit; the transfer function f of Fig. 6 uses them.

``task_object`` names the object that the ``<ee>_rel_<axis>`` signals are relative to
(default ``"object"``). Defaults: ``rate_hz`` = :data:`DEFAULT_RATE_HZ`; group ``"other"``; ``range`` = the signal's
span over all demonstrations (1 if it never changes); ``resolution`` =
:data:`DEFAULT_RESOLUTION_FRACTION` x ``range``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import DemonstrationError
from ..fileio import read_toml
from .dataset import GROUPS, TASK_OBJECT, Signal

#: Sampling rate assumed for files without a ``t`` column (the paper works at 15 Hz).
DEFAULT_RATE_HZ = 15.0
#: Default resolution of a signal, as a fraction of its range.
DEFAULT_RESOLUTION_FRACTION = 0.01
_SIGNAL_KEYS = ("group", "range", "resolution")


def _number(path: Path, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DemonstrationError(path, f"{key} must be a finite number, got {value!r}")
    if value <= 0:
        raise DemonstrationError(path, f"{key} must be > 0, got {value!r}")
    return float(value)


def read_signals_toml(path: str | os.PathLike) -> tuple[float, dict[str, dict[str, object]], str]:
    """Parse and check a ``signals.toml``.

    Returns
    -------
    rate_hz : float
    specs : dict
        Signal name -> the keys given for it (``group`` str, ``range``/``resolution`` float).
    task_object : str
        Name of the task's object (default ``"object"``).
    """
    path = Path(path)
    doc = read_toml(path, DemonstrationError)
    unknown = sorted(set(doc) - {"rate_hz", "task_object", "signals"})
    if unknown:
        raise DemonstrationError(path, f"unknown key(s) {', '.join(unknown)}; allowed: "
                                 "rate_hz, task_object, [signals.NAME]")
    rate_hz = _number(path, "rate_hz", doc.get("rate_hz", DEFAULT_RATE_HZ))
    task_object = doc.get("task_object", TASK_OBJECT)
    if not (isinstance(task_object, str) and task_object.isidentifier()):
        raise DemonstrationError(path, f"task_object must be a name (letters, digits, _), got "
                                 f"{task_object!r}")
    table = doc.get("signals", {})
    if not isinstance(table, dict):
        raise DemonstrationError(path, "signals must be a table of [signals.NAME] sections")
    specs: dict[str, dict[str, object]] = {}
    for name, spec in table.items():
        where = f"signals.{name}"
        if not isinstance(spec, dict):
            raise DemonstrationError(path, f"{where} must be a table with group, range, resolution")
        bad = sorted(set(spec) - set(_SIGNAL_KEYS))
        if bad:
            raise DemonstrationError(path, f"{where}: unknown key(s) {', '.join(bad)}; allowed: "
                                     + ", ".join(_SIGNAL_KEYS))
        out: dict[str, object] = {}
        if "group" in spec:
            if spec["group"] not in GROUPS:
                raise DemonstrationError(path, f"{where}.group {spec['group']!r} is not one of "
                                         + ", ".join(GROUPS))
            out["group"] = spec["group"]
        for key in ("range", "resolution"):
            if key in spec:
                out[key] = _number(path, f"{where}.{key}", spec[key])
        specs[name] = out
    return rate_hz, specs, task_object


def sensor_signal(name: str, spec: dict[str, Any], columns: list[np.ndarray],
                  where: str | os.PathLike) -> Signal:
    """Return a Signal from its ``signals.toml`` entry, defaults filled from its data.

    Parameters
    ----------
    name : str
    spec : dict
        What ``signals.toml`` gave for it (possibly nothing).
    columns : list of array, shape (n_samples_k,)
        The signal in every demonstration, for the defaults.
    where : path
        The ``signals.toml`` to name in errors.
    """
    columns = [c for c in columns if c.size]  # a demonstration whose values are all outliers
    span = float(max(c.max() for c in columns) - min(c.min() for c in columns)) if columns else 0.0
    rng = float(spec.get("range", span if span > 0 else 1.0))
    res = float(spec.get("resolution", DEFAULT_RESOLUTION_FRACTION * rng))
    if res > rng:
        raise DemonstrationError(where, f"signals.{name}: resolution {res:g} exceeds range "
                                 f"{rng:g}; give both in the column's unit")
    return Signal(name=name, group=str(spec.get("group", "other")), range=rng, resolution=res)
