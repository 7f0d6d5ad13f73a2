"""The fondue task learnt once from its simulated demonstrations, for the sweep tests."""

from __future__ import annotations

from pathlib import Path

from oc_imitation.demonstrations.io import load_demo_folder
from oc_imitation.model import TaskModel
from oc_imitation.tasks.config import load_task
from oc_imitation.tasks.imitation import Imitation, imitation_from_model
from oc_imitation.tasks.simulator import simulate_to_folder


def fondue_imitation(folder: Path, grid: tuple[int, int] = (6, 5)) -> Imitation:
    """Simulate, learn and bundle the fondue task with a small cost-map grid."""
    config = load_task("fondue", overrides={"grid": {"n": list(grid)}})
    simulate_to_folder(config, folder / "demos")
    demos = load_demo_folder(folder / "demos")
    model = TaskModel(max_states=20, random_state=config.seed).fit(demos)
    return imitation_from_model(config, config.robot(), model, config.reproduction.n_samples)
