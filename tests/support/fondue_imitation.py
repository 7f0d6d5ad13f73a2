"""A task learnt from its simulated demonstrations, for the sweep and reproduction tests
(conftest's session fixture ``learnt`` makes each shipped task once)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from oc_imitation.demonstrations.io import load_demo_folder
from oc_imitation.imitate import Imitation
from oc_imitation.model import TaskModel
from oc_imitation.tasks.config import TaskConfig, load_task
from oc_imitation.tasks.imitation import task_imitation
from oc_imitation.tasks.simulator import simulate_to_folder


class LearntTask(NamedTuple):
    """A task config, the model learnt from its simulated demonstrations, and the two bundled
    on the config's robot."""

    config: TaskConfig
    model: TaskModel
    imitation: Imitation


def learnt_imitation(folder: Path, task: str, overrides: dict | None = None) -> LearntTask:
    """Simulate ``task``'s demonstrations into ``folder``, learn them and bundle the task."""
    config = load_task(task, overrides=overrides)
    simulate_to_folder(config, folder / "demos")
    demos = load_demo_folder(folder / "demos")
    model = TaskModel(max_states=20, random_state=config.seed).fit(demos)
    return LearntTask(config, model, task_imitation(config, model))


def with_grid(task: LearntTask, n: tuple[int, int]) -> LearntTask:
    """``task`` with ``n`` cells along its cost map's two axes (what is learnt does not depend
    on the grid, so a task learnt once serves every grid)."""
    return task._replace(config=task.config._replace(grid=task.config.grid._replace(n=n)))
