"""A task config's learnt model on the config's robot: the experiment's :class:`Imitation`.

The reproduction itself lives in the core layer :mod:`oc_imitation.imitate`, which reads
everything from the model; a paper experiment only adds its config's robot, control period
(the simulator's rate), solver backend and the objects' nominal places.
"""

from __future__ import annotations

from ..imitate import Imitation, imitate
from ..kinematics.robot import Robot
from .config import TaskConfig


def task_imitation(config: TaskConfig, model, backend: str | None = None,
                   robot: Robot | None = None, weights: str | None = None) -> Imitation:
    """Bundle a fitted :class:`~oc_imitation.model.TaskModel` with the task's robot.

    Parameters
    ----------
    config : TaskConfig
    model : TaskModel
        Fitted on the task's demonstrations.
    backend : str, optional
        Solver backend overriding ``[reproduction] backend``.
    robot : Robot, optional
        The task's robot, if already loaded (``config.robot()``).
    weights : {"constant", "time-varying"}, optional
        What the controller weighs by, overriding ``[reproduction] weights``.
    """
    return imitate(model, config.robot() if robot is None else robot,
                   config.reproduction.n_samples, 1.0 / config.simulator.rate_hz,
                   config.reproduction.backend if backend is None else backend,
                   objects={o.name: o.position for o in config.objects},
                   weights=config.reproduction.weights if weights is None else weights)
