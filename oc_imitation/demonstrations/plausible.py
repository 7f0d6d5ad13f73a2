"""Plausibility of a demonstration file before any work: its size, and its time column.

A CSV whose ``t`` is in milliseconds is well-formed and learns a task a thousand times too
slow; a CSV of millions of rows takes minutes and gigabytes before anything can be said. Both
are refused up front with what was found and the limit:

- a file larger than :data:`MAX_CSV_BYTES`;
- a ``t`` that spans more than :data:`MAX_DURATION_S`, or whose median sampling interval is
  more than :data:`RATE_FACTOR` times off ``1 / rate_hz`` either way (the rate ``signals.toml``
  declares, or the default): "t is in seconds".
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..exceptions import DemonstrationError

#: Largest demonstration CSV read [bytes] (about half a million rows of ten signals).
MAX_CSV_BYTES = 64 * 2**20
#: Longest demonstration [s] (the longest a task config may simulate, too).
MAX_DURATION_S = 3600.0
#: How far the median interval of ``t`` may be from ``1 / rate_hz``, as a factor either way.
RATE_FACTOR = 100.0


def check_size(path: str | os.PathLike) -> None:
    """Refuse a file larger than :data:`MAX_CSV_BYTES`, unread.

    Raises
    ------
    DemonstrationError
        Naming its size and the limit.
    """
    try:
        size = os.stat(path).st_size
    except OSError:
        return  # reading it says why
    if size > MAX_CSV_BYTES:
        raise DemonstrationError(path, f"is {size / 2**20:.1f} MiB, more than a demonstration "
                                 f"CSV may be ({MAX_CSV_BYTES / 2**20:.0f} MiB); refused unread: "
                                 "downsample it or cut it into demonstrations")


def check_times(path: str | os.PathLike | Path, t: np.ndarray, rate_hz: float) -> None:
    """Refuse a time column implausible for seconds at ``rate_hz`` (module docstring).

    Parameters
    ----------
    t : array, shape (n,)
        Sample times, strictly increasing [s].
    rate_hz : float
        The declared sampling rate [Hz].

    Raises
    ------
    DemonstrationError
        Naming the span or the interval found, the range allowed and "t is in seconds".
    """
    span = float(t[-1] - t[0])
    if span > MAX_DURATION_S:
        raise DemonstrationError(path, f"t spans {span:g} s, more than a demonstration may "
                                 f"last ({MAX_DURATION_S:g} s); t is in seconds (are these "
                                 "milliseconds, or one stray time?)")
    interval, nominal = float(np.median(np.diff(t))), 1.0 / float(rate_hz)
    if not nominal / RATE_FACTOR <= interval <= nominal * RATE_FACTOR:
        raise DemonstrationError(path, f"t's median sampling interval is {interval:g} s, "
                                 f"{max(interval / nominal, nominal / interval):.0f} times off "
                                 f"the {nominal:g} s of rate_hz = {rate_hz:g} (at most "
                                 f"{RATE_FACTOR:g} times); t is in seconds, and rate_hz in "
                                 "signals.toml is the recorder's rate")
