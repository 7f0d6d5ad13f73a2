"""Every fenced ``python`` and ``bash`` example of README.md and of ``docs/**/*.md`` runs.

The blocks of one page run in order, in one empty temporary folder, so a page can build on
its earlier examples: the ``python`` blocks share one namespace, the ``bash`` blocks run in
``bash -euo pipefail`` with this interpreter's scripts (``oc-imitation``) first on ``PATH``.
A block with the line ``<!-- not run: REASON -->`` directly above its fence is not run; the
reason must be given.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import NamedTuple

import pytest

from tests.support import REPO

#: A fence opening a runnable block: indentation, the backticks, the language.
OPEN = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,})(?P<lang>python|bash)[ \t]*$")
#: Any fence line (opening another block, or closing one).
FENCE = re.compile(r"^[ \t]*(?P<fence>`{3,}|~{3,})(?P<info>.*)$")
NOT_RUN = re.compile(r"^\s*<!--\s*not run:(?P<reason>.*?)-->\s*$")
#: Seconds a page's bash block may take (a hung command fails instead of stalling CI).
TIMEOUT_S = 600


class Block(NamedTuple):
    """One fenced example of a page.

    Its language, its first line in the page (1-based), its code and, when it is not run,
    the reason given (None: it runs).
    """

    lang: str
    line: int
    code: str
    not_run: str | None


def blocks(text: str) -> list[Block]:
    """Find the fenced ``python`` and ``bash`` blocks of a Markdown text, in order."""
    lines = text.splitlines()
    found: list[Block] = []
    k = 0
    while k < len(lines):
        m = OPEN.match(lines[k])
        if m is None:
            other = FENCE.match(lines[k])
            if other is not None:  # a fenced block of another language: skip to its end
                k = _closing(lines, k + 1, other["fence"])
            k += 1
            continue
        end = _closing(lines, k + 1, m["fence"])
        body = [line[len(m["indent"]):] if line.startswith(m["indent"]) else line.lstrip()
                for line in lines[k + 1:end]]
        marker = NOT_RUN.match(lines[k - 1]) if k > 0 else None
        found.append(Block(m["lang"], k + 1, textwrap.dedent("\n".join(body)) + "\n",
                           None if marker is None else marker["reason"].strip()))
        k = end + 1
    return found


def _closing(lines: list[str], start: int, fence: str) -> int:
    """Index of the line closing a block opened by ``fence`` (the last line if unclosed)."""
    for k in range(start, len(lines)):
        m = FENCE.match(lines[k])
        if m is not None and m["fence"][0] == fence[0] and len(m["fence"]) >= len(fence) \
                and not m["info"].strip():
            return k
    return len(lines) - 1


def pages() -> list[Path]:
    """README.md and every Markdown page of the documentation site."""
    skip = {"_build", "_generated"}
    docs = [p for p in sorted((REPO / "docs").rglob("*.md"))
            if not skip & set(p.relative_to(REPO / "docs").parts)]
    return [REPO / "README.md", *docs]


def test_blocks_are_found_with_their_markers():
    """Fences inside other blocks, indented fences and markers with and without a reason."""
    text = "\n".join([
        "intro", "```python", "a = 1", "```",
        "<!-- not run: needs a cluster -->", "```bash", "dask scheduler", "```",
        "```text", "```python", "```",          # a python fence inside a text block
        "- item", "", "   ```bash", "   echo $a", "   ```",
        "<!-- not run: -->", "```python", "b = 2", "```",
    ])
    got = blocks(text)
    assert [(b.lang, b.line, b.code, b.not_run) for b in got] == [
        ("python", 2, "a = 1\n", None),
        ("bash", 6, "dask scheduler\n", "needs a cluster"),
        ("bash", 14, "echo $a\n", None),
        ("python", 18, "b = 2\n", ""),
    ]


@pytest.mark.parametrize("page", pages(), ids=lambda p: str(p.relative_to(REPO)))
def test_page_examples_run(page, tmp_path, monkeypatch):
    """Run the page's runnable blocks in order; every not-run marker gives its reason."""
    found = blocks(page.read_text(encoding="utf-8"))
    name = page.relative_to(REPO)
    unexplained = [b.line for b in found if b.not_run == ""]
    assert not unexplained, f"{name}: '<!-- not run: REASON -->' without a reason above line(s) {unexplained}"
    runnable = [b for b in found if b.not_run is None]
    if not runnable:
        pytest.skip(f"{name}: no runnable example")
    monkeypatch.chdir(tmp_path)
    env = {**os.environ, "PATH": os.pathsep.join([str(Path(sys.executable).parent),
                                                  os.environ.get("PATH", "")])}
    namespace: dict = {"__name__": "__doc_example__"}
    for block in runnable:
        where = f"{name}:{block.line}"
        if block.lang == "python":
            exec(compile(block.code, where, "exec"), namespace)  # noqa: S102 (the page's own example)
            continue
        done = subprocess.run(["bash", "-euo", "pipefail", "-c", block.code], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=TIMEOUT_S)
        assert done.returncode == 0, f"{where}: exit code {done.returncode}\n{done.stderr[-2000:]}"
