"""Helpers shared by the test modules (``from tests.support import ROBOTS``).

- :mod:`tests.support.synthetic_demos`: demonstration sets with known invariants;
- :mod:`tests.support.fondue_imitation`: a task simulated, learnt and bundled on its robot.

Fixtures live in ``tests/conftest.py``; this package holds what is imported.
"""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ROBOTS = REPO / "robots"
PROBLEMS = REPO / "problems"
