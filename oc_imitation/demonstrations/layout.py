"""What a demonstration set says about the task's layout.

The end effectors its signals describe and where the objects were (what a reproduction on another
robot, or with the objects moved, starts from).
"""

from __future__ import annotations

import numpy as np

from .dataset import AXES, TASK_OBJECT, Demonstration, DemonstrationSet, Signal

#: Fraction of each demonstration over which the object's starting position is taken (its
#: median, robust to the tracker's noise).
OBJECT_START_FRACTION = 0.1


def start_samples(demo: Demonstration) -> int:
    """How many first samples of ``demo`` say where the objects started (at least 1)."""
    return max(1, int(round(OBJECT_START_FRACTION * demo.n_samples)))


def end_effectors(signals: tuple[Signal, ...]) -> tuple[str, ...]:
    """Return the end effectors the hand and relative signals describe, in order of appearance."""
    out: list[str] = []
    for s in signals:
        if s.end_effector and s.end_effector not in out:
            out.append(s.end_effector)
    return tuple(out)


def demonstrated_objects(demo_set: DemonstrationSet) -> dict[str, np.ndarray]:
    """Where each object was at the start of the demonstrations, averaged over them [m].

    An ``object`` signal (``<object>_<axis>``) measures its object directly; otherwise a
    relative signal and its absolute partner (same end effector and axis) give
    ``absolute - relative``. Per demonstration the median over the first
    :data:`OBJECT_START_FRACTION`, then the mean over the demonstrations (and over the hands
    that measure it). The task's object (``demo_set.task_object``) comes first.

    Returns
    -------
    dict of str to array, shape (3,)
        NaN on an axis no signal measures (no reproduction needs it unless a relative signal
        on that axis lacks its absolute partner; then the new position must be given).
    """
    names = {s.name: k for k, s in enumerate(demo_set.signals)}
    absolute = {(s.end_effector, s.axis): names[s.name] for s in demo_set.signals
                if s.end_effector is not None and s.relative_to is None}
    tracks: dict[str, list[list[tuple[int, int | None]]]] = {}

    def add(obj: str, axis: str | None, col: int, minus: int | None) -> None:
        tracks.setdefault(obj, [[] for _ in AXES])[AXES.index(str(axis))].append((col, minus))

    tracks[demo_set.task_object] = [[] for _ in AXES]
    for s in demo_set.signals:
        if s.object_name is not None:
            add(s.object_name, s.axis, names[s.name], None)
        elif s.end_effector is not None and s.relative_to is not None:
            obj = demo_set.task_object if s.relative_to == TASK_OBJECT else s.relative_to
            partner = absolute.get((s.end_effector, s.axis))
            if partner is None:
                tracks.setdefault(obj, [[] for _ in AXES])
            else:
                add(obj, s.axis, partner, names[s.name])
    out = {}
    for obj, per_axis in tracks.items():
        position = np.full(3, np.nan)
        for a, cols in enumerate(per_axis):
            direct = [c for c in cols if c[1] is None]  # a direct measurement wins
            values = []
            for col, minus in direct or cols:
                for demo in demo_set.demos:
                    start = start_samples(demo)
                    track = demo.values[:start, col] - (0.0 if minus is None
                                                        else demo.values[:start, minus])
                    values.append(np.median(track))
            if values:
                position[a] = float(np.mean(values))
        out[obj] = position
    return out
