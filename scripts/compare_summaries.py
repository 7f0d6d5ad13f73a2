"""Compare two trees of ``summary.json`` files (``oc-imitation run`` outputs), ignoring timings.

Usage::

    python scripts/compare_summaries.py BEFORE AFTER [--ignore KEY ...]

Every ``summary.json`` under BEFORE is matched with the one at the same relative path under
AFTER; the two must be equal once every key named ``seconds`` (and each ``--ignore KEY``) is
removed, at any depth. Prints one line per difference (its file and JSON path) and exits 1 if
there is any, 2 if a file is missing or unreadable, 0 if the trees agree.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterator
from pathlib import Path

#: Keys that measure the machine, not the result.
TIMING_KEYS = ("seconds",)


def differences(a: object, b: object, ignore: frozenset[str], where: str = "$") -> Iterator[str]:
    """Yield the JSON paths at which ``a`` and ``b`` differ, keys in ``ignore`` skipped."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key in ignore:
                continue
            if key not in a or key not in b:
                yield f"{where}.{key}: only in {'after' if key not in a else 'before'}"
            else:
                yield from differences(a[key], b[key], ignore, f"{where}.{key}")
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            yield f"{where}: {len(a)} items before, {len(b)} after"
        for k, (x, y) in enumerate(zip(a, b, strict=False)):
            yield from differences(x, y, ignore, f"{where}[{k}]")
    elif isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return
    elif a != b or type(a) is not type(b):
        yield f"{where}: {a!r} before, {b!r} after"


def compare_trees(before: Path, after: Path, ignore: frozenset[str]) -> tuple[list[str], int]:
    """List every difference between the two trees' summaries, and count the files."""
    found = sorted(p.relative_to(before) for p in before.rglob("summary.json"))
    if not found:
        raise FileNotFoundError(f"{before}: no summary.json under it")
    out = []
    for rel in found:
        with open(before / rel) as fa, open(after / rel) as fb:
            a, b = json.load(fa), json.load(fb)
        out += [f"{rel}: {d}" for d in differences(a, b, ignore)]
    return out, len(found)


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module's docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--ignore", action="append", default=[], metavar="KEY",
                        help="another key to ignore at any depth (repeatable)")
    args = parser.parse_args(argv)
    try:
        diffs, n = compare_trees(args.before, args.after,
                                 frozenset(TIMING_KEYS) | frozenset(args.ignore))
    except (OSError, json.JSONDecodeError) as exc:
        print(f"compare_summaries: {exc}", file=sys.stderr)
        return 2
    for line in diffs:
        print(line)
    print(f"{n} summary.json compared, {len(diffs)} difference(s)", file=sys.stderr)
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
