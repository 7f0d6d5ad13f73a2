"""Imitate a learnt model on a robot: the core layer between the model and the experiments.

A :class:`~oc_imitation.model.TaskModel` (what to imitate) and a
:class:`~oc_imitation.kinematics.Robot` (who imitates) are bundled by :func:`imitate` into an
:class:`Imitation`; :func:`desired_at` turns it into the controller's desired trajectories and
weights with the objects wherever they are now, :func:`reproduce_at` reproduces it once and
:func:`reproduce_many` at many object positions in lockstep (the cost-map sweeps). Everything
is read from the model's own signals (their end effectors, axes and what they are relative
to), nothing from a task config: the same model reproduces on any robot whose frames play
its end effectors.
"""

from .imitation import Imitation, chosen, desired_at, imitate
from .reproduction import (
                           APPROACH,
                           TaskReproduction,
                           reach_weights,
                           reproduce_at,
                           reproduce_many,
                           task_reproduction,
                           tracker_tolerance,
)

__all__ = ["APPROACH", "Imitation", "TaskReproduction", "chosen", "desired_at", "imitate",
           "reach_weights", "reproduce_at", "reproduce_many", "task_reproduction",
           "tracker_tolerance"]
