"""Signal kinds: what a recorded signal is, read from its group and its name.

A signal's group (``[signals]`` of a task config, ``group`` in ``signals.toml``) and its name
say what it measures: a joint angle theta_i, a hand's absolute path x (Sec. 2), a hand's path
relative to an object or to the other hand (Sec. 3), an object's position, an end effector's
orientation, or anything else. Each kind is a subclass of :class:`SignalKind`
(:mod:`.base`), in a module of its own, and answers every question the layers above ask
about its signals (its rows, targets, robot rows, labels).

:data:`KINDS` is the registry, one line a kind; :func:`kind_of` finds the kind of a group and
a name, the first registered kind of the group whose pattern the name follows. A name that
follows none is of kind :class:`Unnamed`: learnt and weighted, but no controller row imitates
it. Adding a kind is one module and its line in :data:`KINDS`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TypeVar

import numpy as np

from .base import (
    AXES,
    FRAME_ROWS,
    HANDS,
    REL_TAG,
    TASK_OBJECT,
    Axes,
    Body,
    Other,
    Recording,
    SignalKind,
    SignalName,
    Unnamed,
)
from .frame_point import FramePoint
from .joint import JointAngle
from .orientation import ROT_TAG, Orientation
from .position import FramePosition, HandToHand, ObjectPosition, RelativePosition

__all__ = ["AXES", "FRAME_ROWS", "GROUPS", "GROUP_TITLES", "HANDS", "KINDS", "REL_TAG",
           "ROT_TAG", "TASK_OBJECT", "Axes", "Body", "FramePosition", "HandToHand", "JointAngle",
           "ObjectPosition", "Orientation", "Other", "Recording", "RelativePosition",
           "SignalKind", "SignalName", "Unnamed", "drawn_axes", "equipped", "group_pattern", "kind_of"]

#: The registry, in drawing order; within a group, the first kind whose pattern a name
#: follows is its kind (``hands_rel_x`` is hand to hand before it is relative to an object).
KINDS: tuple[SignalKind, ...] = (
    JointAngle(),
    FramePosition(),
    HandToHand(),
    RelativePosition(),
    ObjectPosition(),
    Orientation(),
    FramePoint(),
    Other(),
)
#: The groups, in drawing order, with their headings.
GROUP_TITLES: dict[str, str] = {k.group: k.title for k in KINDS}
#: The groups a signal may be listed under.
GROUPS: tuple[str, ...] = tuple(GROUP_TITLES)

B = TypeVar("B", bound=Body)


def group_pattern(group: str) -> str | None:
    """Return the names ``group``'s kinds take (their :attr:`SignalKind.pattern` s), or None: any."""
    patterns = [k.pattern for k in KINDS if k.group == group]
    if not patterns or None in patterns:
        return None
    return " or ".join(p for p in patterns if p is not None)


def kind_of(name: str, group: str) -> tuple[SignalKind, SignalName]:
    """Find the kind of signal ``name`` listed under ``group``, and what its name says.

    The first kind of :data:`KINDS` in ``group`` whose pattern ``name`` follows; else
    :class:`Unnamed` (no parts).
    """
    for kind in KINDS:
        if kind.group == group:
            parts = kind.parse(name)
            if parts is not None:
                return kind, parts
    return Unnamed(group, GROUP_TITLES.get(group, group)), SignalName()


def equipped(robot: B, frames: Mapping[str, str], signals: Sequence) -> B:
    """Return ``robot`` with the task rows every registered kind's ``signals`` need.

    Each kind's :meth:`SignalKind.equip` in turn (the position rows every robot stacks need
    nothing; the orientation kind adds its frames' rotation rows).

    Parameters
    ----------
    robot : Body
        The robot the model is reproduced on.
    frames : mapping of str to str
        Model end effector -> the frame that plays it.
    signals : sequence of Signal
        The model's.
    """
    for kind in KINDS:
        robot = kind.equip(robot, frames, signals)
    return robot


def drawn_axes(robot: Body, frames: Mapping[str, str], signals: Sequence,
               postures: np.ndarray, desired_x: np.ndarray) -> dict[str, Axes]:
    """Return the frame axes every registered kind draws, by name.

    Each kind's :meth:`SignalKind.axes` of the same arguments in turn: ``postures`` (k, n)
    and ``desired_x`` (k, m) at the drawn samples.
    """
    out: dict[str, Axes] = {}
    for kind in KINDS:
        out.update(kind.axes(robot, frames, signals, postures, desired_x))
    return out
