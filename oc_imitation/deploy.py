"""The path from a learnt model to a robot, as one function: :func:`deploy`.

It is ``oc-imitation reproduce`` (the model placed on the robot of a URDF, reproduced with
the objects where they are now, smoothed for dispatch: :mod:`oc_imitation.imitate.dispatch`)
and, optionally, ``oc-imitation simulate`` (the dispatched trajectory played in MuJoCo:
:mod:`oc_imitation.simulate`), without files: the arrays of ``trajectory.csv``, the fields of
``reproduction.json`` and those of ``simulation.json``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, NamedTuple

from .export.ros2 import JointTrajectory

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from .kinematics.collision import Obstacle
    from .model import TaskModel
    from .simulate import Simulation, SimulationSettings


class Deployment(NamedTuple):
    """What :func:`deploy` returns.

    Attributes
    ----------
    trajectory : JointTrajectory
        The dispatched trajectory: ``trajectory.csv``'s columns as arrays.
    reproduction : dict
        ``reproduction.json``'s fields.
    simulation : oc_imitation.simulate.Simulation or None
        The simulated run sampled at every MuJoCo step, when asked for.
    simulation_summary : dict or None
        ``simulation.json``'s fields, when simulated.
    """

    trajectory: JointTrajectory
    reproduction: dict
    simulation: Simulation | None
    simulation_summary: dict | None


def deploy(model: TaskModel | str | os.PathLike, urdf: str | os.PathLike, frames: Mapping[str, str] | None = None,
           objects: Mapping[str, ArrayLike] | None = None,
           simulation: SimulationSettings | None = None,
           obstacles: Sequence[Obstacle] = ()) -> Deployment:
    """Reproduce a learnt model on a robot and, if asked, simulate the result.

    As ``reproduce`` with its defaults (start posture, DAQP, 500 Hz, the default limits).

    Parameters
    ----------
    model : TaskModel or path-like
        A fitted :class:`~oc_imitation.model.TaskModel`, or its file (``learn``, ``run``).
    urdf : path-like
        The robot's URDF.
    frames : mapping of str to str, optional
        Model end effector -> the robot frame that plays it (``--end-effector``).
    objects : mapping of str to array-like (3,), optional
        Where the objects are now [m] (``--object``).
    simulation : SimulationSettings, optional
        Simulate with these settings (:class:`oc_imitation.simulate.SimulationSettings`;
        its ``free_objects`` name the objects the task moves); None: do not simulate.
    obstacles : sequence of Obstacle
        The table and obstacles the links keep out of (``--table``, ``--obstacle``;
        :class:`oc_imitation.kinematics.collision.Obstacle`); the simulation has them too.

    Returns
    -------
    Deployment

    Raises
    ------
    InputError
        As ``reproduce`` and ``simulate`` would (bad frames, objects, joints, URDF).
    """
    from .imitate.dispatch import DispatchSettings, dispatch_summary, reproduce_on_robot
    from .model import TaskModel  # noqa: F811 (the run-time import of the annotation's name)

    if isinstance(model, TaskModel):
        fitted, source = model, None
    else:
        source = os.fspath(model)
        fitted = TaskModel.load(source)
    dispatch = reproduce_on_robot(fitted, urdf, frames, objects,
                                  settings=DispatchSettings(obstacles=tuple(obstacles)),
                                  source=source)
    summary = dispatch_summary(dispatch, source or "", os.fspath(urdf))
    sm = dispatch.smoothed
    trajectory = JointTrajectory(tuple(dispatch.placement.robot.joint_names), sm.t, sm.position,
                                 sm.velocity, sm.acceleration)
    if simulation is None:
        return Deployment(trajectory, summary, None, None)
    from .simulate import simulate, simulation_summary
    from .simulate.run import free_objects, scene_from

    scene = scene_from(urdf, trajectory, dispatch.placement.frames, dispatch.placement.locked,
                       dispatch.objects, dispatch.obstacles
                       )._replace(moving=tuple(summary["moving_objects"]))
    sim = simulate(scene, simulation)
    return Deployment(trajectory, summary, sim,
                      simulation_summary(sim, scene, free_objects(scene, simulation),
                                         simulation.carry))
