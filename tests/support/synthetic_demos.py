"""Synthetic demonstration sets with known invariants, shared by the what-to-imitate tests.

Signals (all on range 2.5, resolution 0.02):
- ``inv_a``, ``inv_b``: the same curves in every demo, time-warped differently (invariant);
- ``obj_a``, ``obj_b``: the same curves shifted by a per-demo object offset;
- ``rnd_a``, ``rnd_b``: uniform noise on [-1, 1] (irrelevant).
"""

from __future__ import annotations

import numpy as np

from oc_imitation.demonstrations import Demonstration, DemonstrationSet, Signal

NAMES = ["inv_a", "inv_b", "obj_a", "obj_b", "rnd_a", "rnd_b"]


def warp(u: np.ndarray, a: float) -> np.ndarray:
    """A monotone time warp of [0, 1] onto itself (|a| < 0.5); a = 0 is the identity."""
    return np.clip(u + a * 2 * np.sin(np.pi * u) / np.pi, 0.0, 1.0)


def shapes(s: np.ndarray) -> np.ndarray:
    """The two invariant curves, array, shape (len(s), 2)."""
    return np.column_stack([np.sin(2 * np.pi * s), np.cos(np.pi * s)])


def synthetic_set(n_demos: int = 5, seed: int = 0, warp_amount: float = 0.35,
                  shift: float = 0.25, noise: float = 0.01) -> DemonstrationSet:
    rng = np.random.default_rng(seed)
    demos = []
    for _ in range(n_demos):
        n = int(rng.integers(120, 180))
        u = np.linspace(0.0, 1.0, n)
        inv = shapes(warp(u, rng.uniform(-warp_amount, warp_amount)))
        obj = inv + rng.normal(0.0, shift, size=2)
        rnd = rng.uniform(-1.0, 1.0, size=(n, 2))
        values = np.column_stack([inv, obj, rnd]) + rng.normal(0.0, noise, (n, 6))
        demos.append(Demonstration(t=u * n / 15.0, values=values))
    signals = tuple(Signal(name, "other", 2.5, 0.02) for name in NAMES)
    return DemonstrationSet(signals=signals, demos=demos, rate_hz=15.0)


def with_columns(demo_set: DemonstrationSet, signals: list[Signal], make) -> DemonstrationSet:
    """``demo_set`` with extra columns ``make(demo_index, demo) -> array (n, len(signals))``."""
    demos = [Demonstration(d.t, np.column_stack([d.values, make(k, d)]), d.source)
             for k, d in enumerate(demo_set.demos)]
    return DemonstrationSet(tuple(demo_set.signals) + tuple(signals), demos, demo_set.rate_hz)
