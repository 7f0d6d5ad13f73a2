"""How long ``oc-imitation run`` will take, estimated from its config before anything runs.

A run whose estimate exceeds :data:`MAX_SECONDS` is refused (a typo such as ``n = [2000,
2000]`` would otherwise hold the machine for an hour) unless forced (``--force``) or given a
Dask cluster (``--scheduler``), which spreads the cost map over its workers.

The estimate is a fixed start-up cost plus per-unit costs measured on the development machine
(2 cores shared by several users, fondue on the HOAP-2: 8 joints, 2 hands; between an idle
machine and a loaded one):

* simulation: one demonstrator QP step per simulated sample (settling included);
* learning: per recorded sample (HMM fits over the BIC scan);
* cost map: per reproduction step per cell (the batched sweep; the serial sweep costs more).
"""

from __future__ import annotations

from .config import TaskConfig
from .simulator import SETTLE_STEPS

#: Longest estimated run accepted without ``--force`` or a Dask cluster [s].
MAX_SECONDS = 600.0
#: Start-up, figures and the four reproductions [s].
FIXED_S = 5.0
#: Seconds per demonstrator QP step (simulation).
SIM_STEP_S = 4e-4
#: Seconds per recorded sample (learning).
LEARN_SAMPLE_S = 2e-3
#: Seconds per reproduction step of one cost-map cell, per engine.
CELL_STEP_S = {"batched": 1.5e-5, "dask": 1.5e-5, "serial": 1.5e-4}


def estimate_seconds(config: TaskConfig, engine: str | None = None) -> float:
    """Rough duration [s] of ``run`` on ``config`` (see the module docstring).

    Parameters
    ----------
    config : TaskConfig
    engine : {"serial", "batched", "dask"}, optional
        Cost-map engine; defaults to the config's ``[grid] backend``.
    """
    sim = config.simulator
    longest = sim.duration[1]
    simulated = sim.n_demos * (SETTLE_STEPS + longest * sim.sim_rate_hz)
    recorded = sim.n_demos * longest * sim.rate_hz
    cells = config.grid.n[0] * config.grid.n[1]
    per_cell = CELL_STEP_S.get(engine or config.grid.backend, CELL_STEP_S["serial"])
    return (FIXED_S + simulated * SIM_STEP_S + recorded * LEARN_SAMPLE_S
            + (cells + 4) * config.reproduction.n_samples * per_cell)


def duration_text(seconds: float) -> str:
    """``"75 min"``, ``"3.2 h"``, ``"40 s"``."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h" if seconds < 1e6 * 3600 else f"{seconds / 3600:.1e} h"
