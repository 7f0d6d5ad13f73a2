"""A task config's learnt model on the config's robot: the experiment's :class:`Imitation`.

The reproduction itself lives in the core layer :mod:`oc_imitation.imitate`, which reads
everything from the model; a paper experiment only adds its config's robot, control period
(the simulator's rate), solver backend and the objects' nominal places.

:func:`learn_task` is the experiments' one way from a config to a learnt task (simulate the
demonstrations, write and read them back as a demo folder, learn, bundle on the robot): used by
``oc-imitation run``, the findings, the tests and the benchmark.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from ..demonstrations.dataset import DemonstrationSet
from ..imitate import Imitation, imitate
from ..kinematics.robot import Robot
from ..metric.schedule import WeightMode
from .config import TaskConfig
from .simulator import simulate, simulate_to_folder

if TYPE_CHECKING:
    from ..model import TaskModel

#: Largest number of HMM states the BIC scan of the experiments tries (Sec. 2.1).
MAX_STATES = 20


class Learnt(NamedTuple):
    """A task learnt from its simulated demonstrations.

    Attributes
    ----------
    config : TaskConfig
    demos : DemonstrationSet
        The demonstrations the model was learnt from (as read back from the demo folder when
        one was written).
    model : TaskModel
        Fitted on ``demos``.
    imitation : Imitation
        ``model`` bundled with the config's robot (:func:`task_imitation`).
    """

    config: TaskConfig
    demos: DemonstrationSet
    model: TaskModel
    imitation: Imitation


def task_imitation(config: TaskConfig, model: TaskModel, backend: str | None = None,
                   robot: Robot | None = None, weights: WeightMode | None = None) -> Imitation:
    """Bundle a fitted :class:`~oc_imitation.model.TaskModel` with the task's robot.

    Parameters
    ----------
    config : TaskConfig
    model : TaskModel
        Fitted on the task's demonstrations.
    backend : str, optional
        Solver backend overriding ``[reproduction] backend``.
    robot : Robot, optional
        The task's robot (default: ``config.robot()``).
    weights : WeightMode, optional
        What the controller weighs by, overriding ``[reproduction] weights``.
    """
    return imitate(model, config.robot() if robot is None else robot,
                   config.reproduction.n_samples, 1.0 / config.simulator.rate_hz,
                   config.reproduction.backend if backend is None else backend,
                   objects={o.name: o.position for o in config.objects},
                   weights=config.reproduction.weights if weights is None else weights)


def learn_task(config: TaskConfig, folder: str | os.PathLike | None = None,
               random_state: int | None = None,
               progress: Callable[[str], None] | None = None, run_id: str = "") -> Learnt:
    """Simulate the task's demonstrations, learn them and bundle the model on the robot.

    Parameters
    ----------
    config : TaskConfig
    folder : path-like, optional
        Where to write the demonstrations as a demo folder (CSV + ``signals.toml``); the
        model is then learnt from the folder as read back, as a user's recordings would be.
        None: learnt from the simulated set directly (nothing written).
    random_state : int, optional
        Seed of the simulation and of the learning; defaults to the config's ``seed``.
    progress : callable(str), optional
        Told when the learning starts.
    run_id : str
        The run id the model carries (``run``'s, :mod:`~oc_imitation.provenance`); "" for none.

    Returns
    -------
    Learnt
        The model learns ``[reproduction] weights`` (constant or W(t)) with up to
        :data:`MAX_STATES` states.
    """
    from ..demonstrations.io import load_demo_folder
    from ..model import TaskModel  # the *what to imitate* stage

    seed = config.seed if random_state is None else random_state
    if folder is None:
        demos = simulate(config, random_state=seed)
    else:
        simulate_to_folder(config, Path(folder), random_state=seed)
        demos = load_demo_folder(folder)
    if progress is not None:
        progress(f"[{config.name}] learning (HMMs, BIC over up to {MAX_STATES} states)")
    demonstrator = config.simulator.params.demonstrator
    model = TaskModel(max_states=MAX_STATES, random_state=seed,
                      weights=config.reproduction.weights,
                      robot=str(config.urdf if demonstrator is None else demonstrator))
    model.fit(demos, run_id=run_id)
    return Learnt(config, demos, model, task_imitation(config, model))
