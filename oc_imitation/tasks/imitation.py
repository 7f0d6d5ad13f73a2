"""From a learnt task model to a reproduction with the object somewhere else (Sec. 3).

The model (issue *what to imitate*) gives the weights w_i, which signals are kept, and the
retrieved trajectories of every signal. Sec. 3: for each hand, the absolute or the relative
description is reproduced, whichever has the larger weights
(the model's ``representations_``). With the object at a new position p,
the desired hand path is then

* relative chosen: x_d(t) = p + o_d(t) + x_rel_d(t), with x_rel_d the retrieved path relative
  to the object and o_d its retrieved motion from where it started (0 for a still object; the
  ball's lift in Sec. 4.3, where the object moves with the hands);
* absolute chosen: x_d(t) = x_abs_d(t) (the retrieved absolute path),

and theta_d(t) is the retrieved joint trajectory. The controller weights are the model's
(0 for dropped signals and for the representation not chosen). The hand-to-hand signals of the
ball task (``hands_rel_*``) are implied by the two hands' relative paths and have no row of
their own in the controller.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..control.reproduce import Desired, Reproduction, TaskWeights, reproduce
from ..kinematics.robot import Robot
from .config import TaskConfig

#: Rows of the desired hand path for an end effector ``ee``: its signals are ``<ee>_<axis>``
#: (absolute) and ``<ee>_rel_<axis>`` (relative to the task's object).
AXES = "xyz"


class Imitation(NamedTuple):
    """Everything needed to reproduce a learnt task anywhere.

    Attributes
    ----------
    config : TaskConfig
    robot : Robot
    names : list of str
        Signal names, in the model's column order.
    weight : array, shape (n_signals,)
        w_i of Eq. 5 (reported).
    control_weight : array, shape (n_signals,)
        Weights the controller uses (0 for dropped or not-chosen signals).
    retrieved : array, shape (n_samples, n_signals)
        Generalised trajectories (Sec. 2.2) of every signal.
    reps : list of Representation
        The absolute/relative choice per hand (Sec. 3).
    object_motion : array, shape (n_samples, n_signals)
        The object's retrieved displacement from its start, in the relative signals' columns
        (:meth:`~oc_imitation.model.TaskModel.retrieve_object_motion`).
    """

    config: TaskConfig
    robot: Robot
    names: list
    weight: np.ndarray
    control_weight: np.ndarray
    retrieved: np.ndarray
    reps: list
    object_motion: np.ndarray


def imitation_from_model(config: TaskConfig, robot: Robot, model, n_samples: int) -> Imitation:
    """Bundle a fitted :class:`~oc_imitation.model.TaskModel` with the task for reproduction."""
    return Imitation(config, robot, [s.name for s in model.signals_],
                     np.asarray(model.weights_, dtype=float),
                     np.asarray(model.controller_weights_, dtype=float),
                     np.asarray(model.retrieve(n_samples), dtype=float),
                     list(model.representations_),
                     np.asarray(model.retrieve_object_motion(n_samples), dtype=float))


def chosen(imitation: Imitation, ee: str) -> str:
    """``"relative"`` or ``"absolute"``: the description reproduced for hand ``ee``."""
    for rep in imitation.reps:
        if rep.hand == ee:
            return rep.chosen
    return "absolute"


def desired_at(imitation: Imitation, position: np.ndarray) -> tuple[Desired, TaskWeights]:
    """Desired trajectories and controller weights with the task's object at ``position`` (3,) [m]."""
    robot, names = imitation.robot, imitation.names
    N = imitation.retrieved.shape[0]
    sig = {s.name: s for s in imitation.config.signals}
    col = {n: k for k, n in enumerate(names)}
    theta_d = np.tile(robot.neutral(), (N, 1))
    w_theta = np.zeros(robot.n)
    rho_theta = robot.upper - robot.lower
    for j, joint in enumerate(robot.joint_names):
        if joint in col:
            theta_d[:, j] = imitation.retrieved[:, col[joint]]
            w_theta[j] = imitation.control_weight[col[joint]]
            rho_theta[j] = sig[joint].range
    x_d = np.zeros((N, robot.m))
    w_x = np.zeros(robot.m)
    rho_x = np.ones(robot.m)
    for k, ee in enumerate(robot.end_effectors):
        relative = chosen(imitation, ee) == "relative"
        for a, axis in enumerate(AXES):
            name = f"{ee}_rel_{axis}" if relative else f"{ee}_{axis}"
            if name not in col:
                continue
            row = 3 * k + a
            x_d[:, row] = imitation.retrieved[:, col[name]]
            if relative:
                x_d[:, row] += position[a] + imitation.object_motion[:, col[name]]
            w_x[row] = imitation.control_weight[col[name]]
            rho_x[row] = sig[name].range
    return Desired(theta_d, x_d), TaskWeights(w_theta, w_x, rho_theta, rho_x)


class TaskReproduction(NamedTuple):
    """A reproduction at one object position and whether the task has a solution there.

    ``feasible`` is the task's criterion of Figs. 13-24 ("no solution: not reachable"): after
    the first :data:`APPROACH` of the steps (the arm starts from theta_d(0), wherever the
    object is), every hand coordinate with weight >= ``significant`` stays within
    ``tolerance`` x its range of the desired path, and no joint limit is exceeded. The joint
    trajectories may deviate: trading them for the hand path is the point of Sec. 2.4.
    """

    reproduction: Reproduction
    desired: Desired
    feasible: bool


#: Fraction of the steps allowed for reaching the displaced task from theta_d(0).
APPROACH = 0.1


def reproduce_at(imitation: Imitation, position, backend: str | None = None,
                 tolerance: float = 0.1, significant: float = 0.5) -> TaskReproduction:
    """Reproduce the task with its object at ``position`` (3,) [m] (:func:`reproduce`)."""
    desired, weights = desired_at(imitation, np.asarray(position, dtype=float))
    backend = imitation.config.reproduction.backend if backend is None else backend
    rep = reproduce(imitation.robot, desired, weights, backend=backend,
                    dt=1.0 / imitation.config.simulator.rate_hz)
    return task_reproduction(rep, desired, weights, tolerance, significant)


def task_reproduction(rep: Reproduction, desired: Desired, weights: TaskWeights,
                      tolerance: float = 0.1, significant: float = 0.5) -> TaskReproduction:
    """A finished reproduction judged by the task's criterion (see :class:`TaskReproduction`);
    shared by :func:`reproduce_at` and the batched sweep."""
    after = int(np.ceil(APPROACH * len(rep.x)))
    must = weights.w_x >= significant
    error = np.abs(rep.x[after:, must] - desired.x_d[after:, must])
    reached = bool(np.all(error <= tolerance * weights.rho_x[must]))
    return TaskReproduction(rep, desired, reached and rep.joint_limit_violation <= 1e-9)
