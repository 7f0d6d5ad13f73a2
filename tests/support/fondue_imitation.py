"""A task learnt from its simulated demonstrations, for the sweep and reproduction tests
(conftest's session fixture ``learnt`` makes each shipped task once)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from oc_imitation.imitate import Imitation
from oc_imitation.model import TaskModel
from oc_imitation.tasks.config import TaskConfig, load_task
from oc_imitation.tasks.imitation import learn_task


class LearntTask(NamedTuple):
    """A task config, the model learnt from its simulated demonstrations, and the two bundled
    on the config's robot."""

    config: TaskConfig
    model: TaskModel
    imitation: Imitation


def learnt_imitation(folder: Path, task: str, overrides: dict | None = None) -> LearntTask:
    """Simulate ``task``'s demonstrations into ``folder / "demos"``, learn them and bundle the
    task, as ``oc-imitation run`` does (:func:`~oc_imitation.tasks.imitation.learn_task`)."""
    learnt = learn_task(load_task(task, overrides=overrides), folder / "demos")
    return LearntTask(learnt.config, learnt.model, learnt.imitation)


def with_grid(task: LearntTask, n: tuple[int, int]) -> LearntTask:
    """``task`` with ``n`` cells along its cost map's two axes (what is learnt does not depend
    on the grid, so a task learnt once serves every grid)."""
    return task._replace(config=task.config._replace(grid=task.config.grid._replace(n=n)))
