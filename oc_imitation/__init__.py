"""oc-imitation: discriminative and adaptive imitation (Calinon & Billard).

The pipeline of the paper's Fig. 3, one subpackage a stage:

``demonstrations`` -> ``preprocessing`` -> ``encoding`` -> ``metric`` -> ``control`` -> ``smoothing``,

then ``tasks`` (simulated kinesthetic demonstrations and the paper's experiments), ``sweeps``
(cost maps), ``plots`` and ``cli``. Eq. 13 lives in :mod:`oc_imitation.control.lagrange`.
"""

from .exceptions import (BackendError, ConfigError, DemonstrationError, InputError,
                         ModelFileError, OcImitationError, RobotError, SolverError)
from .kinematics import Robot
from .control import available_backends, reproduce, solve_step
from .smoothing import smooth
from .model import TaskModel, learn

__version__ = "0.1.0"

__all__ = [
    "BackendError", "ConfigError", "DemonstrationError", "InputError", "ModelFileError",
    "OcImitationError", "Robot", "RobotError", "SolverError", "__version__",
    "available_backends", "reproduce", "smooth", "solve_step",
    "TaskModel", "learn",
]
