"""Checks of signal names: printable text, and the grammar of their group.

A signal's name reaches the terminal (``inspect``), ``trajectory.csv`` and the figures, and
its parts (its kind's :meth:`~.kinds.SignalKind.parse`) decide what the controller imitates. So a name
with a control character (a newline, an ANSI or OSC escape, a bidirectional override) is
refused where it is read, and a name in a group whose kinds take only some names (``hand``,
``relative``, ``object``) must follow one of their patterns (:func:`.kinds.group_pattern`):
``r_hand_relx`` in ``relative`` would otherwise be learnt, weighted, and silently never
imitated.
"""

from __future__ import annotations

import os
import unicodedata

from ..exceptions import DemonstrationError
from .dataset import Signal
from .kinds import GROUPS, Unnamed, group_pattern, kind_of

#: What a name of each group must look like (``<axis>`` is x, y or z), from the kinds'
#: patterns; the other groups take any printable name.
GRAMMAR = {g: rule for g in GROUPS if (rule := group_pattern(g)) is not None}
#: The grammar of every group, for messages about a name outside any group.
SIGNAL_GRAMMAR = ("a joint's name (group joint), " + ", ".join(
    f"{rule} (group {group})" for group, rule in GRAMMAR.items()) + ", or any printable name "
    "(group other)")
#: Unicode categories refused in a name: controls, format characters (bidirectional
#: overrides, zero-width joiners), line and paragraph separators.
_UNPRINTABLE = {"Cc", "Cf", "Zl", "Zp"}


def unprintable(name: str) -> str | None:
    """Return the first control or format character of ``name`` as ``U+XXXX``, or None."""
    for c in name:
        if unicodedata.category(c) in _UNPRINTABLE:
            return f"U+{ord(c):04X}"
    return None


def check_printable(path: str | os.PathLike | None, name: str, line: int | None = None) -> None:
    """Refuse a signal name with a control character (module docstring).

    Raises
    ------
    DemonstrationError
        Naming the character (the name shown escaped) and the signal grammar.
    """
    bad = unprintable(name)
    if bad is not None:
        raise DemonstrationError(path, f"signal name {ascii(name)} holds the control "
                                 f"character {bad}; a signal's name is {SIGNAL_GRAMMAR}",
                                 line=line)


def printable_spec(spec: dict) -> dict:
    """Return a signal's stored description (``Signal.spec()``), its name checked printable.

    Raises
    ------
    ValueError
        The name holds a control character.
    """
    name = spec.get("name") if isinstance(spec, dict) else None
    if isinstance(name, str) and unprintable(name) is not None:
        raise ValueError(f"signal name {ascii(name)} holds the control character "
                         f"{unprintable(name)}")
    return spec


def check_grammar(path: str | os.PathLike | None, signal: Signal) -> None:
    """Refuse a ``hand``, ``relative`` or ``object`` signal not named by its group's :data:`GRAMMAR`.

    Raises
    ------
    DemonstrationError
        Naming the signal, its group and the grammar expected.
    """
    rule = GRAMMAR.get(signal.group)
    if rule is None or not isinstance(kind_of(signal.name, signal.group)[0], Unnamed):
        return
    raise DemonstrationError(path, f"signals.{signal.name}: the name does not follow group "
                             f"{signal.group!r}: expected {rule}; rename the column, or give "
                             "it group \"other\"")
