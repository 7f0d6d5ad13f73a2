"""The table of messages in ``docs/errors.md`` says what the code says.

Each message the table shows (abridged, with placeholders such as ``FILE``, ``LINE`` or
``a.csv``) is cut at its placeholders, values and ellipses; every literal piece of it that is
left must be found, give or take a word of a field at one end, in a string of the package's
source (the literal parts of its messages, f-strings cut at their fields). A message reworded
in the code, and not in the table, fails.
"""

from __future__ import annotations

import ast
import errno
import os
import re

import pytest

from tests.support import REPO

TABLE = REPO / "docs" / "errors.md"
#: What the table writes for a value: an ellipsis, a placeholder (DIR, FILE:LINE), a file name,
#: a quoted value, a number, a parenthesised aside, a path.
VALUE = re.compile(r"\.\.\.|\(\.\.\.\)|\[[^\]]*\]|\b[A-Z]{2,}\b(?:/\S*)?|\b\w\b|\S+\.(?:csv|toml|urdf|model|png)\b"
                   r"|(?<!\w)'[^']*'|\"[^\"]*\"|\b(?:nan|inf|float)\b"
                   r"|(?<![\w<])[-+]?\d[\d.e+-]*(?:\s?(?:min|s|MiB|mm|Hz)\b)?(?![\w>])|/\S+")
#: Shortest piece checked (shorter ones are words any message has).
MIN_PIECE = 8


def _literals() -> list[str]:
    """The literal text of every string in the package's source, f-strings cut at fields, and
    the operating system's error texts (``No space left on device``)."""
    out: list[str] = [os.strerror(code) for code in errno.errorcode]
    for path in (REPO / "oc_imitation").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                out.append(node.value)
    return out


def _messages() -> list[str]:
    rows = [line for line in TABLE.read_text().splitlines() if line.startswith("| `")]
    out = []
    for row in rows:
        cell = row.split(" | ")[0][2:]
        out += [m.strip("`") for m in re.findall(r"`[^`]+`", cell)]
    return out


def _pieces(message: str) -> list[str]:
    """The literal pieces of a documented message: cut at its values (:data:`VALUE`), at
    words no message of the package has (a signal's or a joint's name: values too), and where
    a message joins its parts (the file or flag and the problem ``": "``, the problem and the
    hint ``"; "``, an aside in parentheses)."""
    text = message.removeprefix("oc-imitation: warning: ").removeprefix("oc-imitation: ")
    text = VALUE.sub("\x00", text)
    text = re.sub(r"[\w<>-]+", lambda m: m.group() if m.group() in WORDS else "\x00", text)
    parts = [p.strip(" :;,.()[]") for p in re.split(r"\x00|: |; |\(|\)", text)]
    return [p for p in parts if len(p) >= MIN_PIECE]


def _in_code(piece: str) -> bool:
    """Whether ``piece`` is in a literal of the package, give or take a word at one end (a
    field's value beside the literal, e.g. the key before ``must be > 0``)."""
    words = piece.split(" ")
    for drop in range(2):
        for head in range(drop + 1):
            rest = " ".join(words[head:len(words) - (drop - head)])
            if len(rest) < MIN_PIECE or any(rest in s for s in LITERALS):
                return True
    return False


LITERALS = _literals()
WORDS = {w for s in LITERALS for w in re.findall(r"[\w<>-]+", s)}
MESSAGES = _messages()


def test_the_table_is_there():
    assert len(MESSAGES) > 60


@pytest.mark.parametrize("message", MESSAGES)
def test_each_message_is_in_the_code(message):
    missing = [p for p in _pieces(message) if not _in_code(p)]
    assert missing == [], f"{message!r}: not in any message of oc_imitation: {missing}"


def test_a_reworded_message_is_caught():
    assert [p for p in _pieces("a.csv:3: row has 2 cells but the table has 3")
            if not _in_code(p)] == ["cells but the table has"]
