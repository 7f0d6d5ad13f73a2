"""oc-imitation: discriminative and adaptive imitation (Calinon & Billard).

The pipeline of the paper's Fig. 3, one subpackage a stage:

``demonstrations`` -> ``preprocessing`` -> ``encoding`` -> ``metric`` -> ``control`` -> ``smoothing``,

then ``tasks`` (simulated kinesthetic demonstrations and the paper's experiments), ``sweeps``
(cost maps), ``plots`` and ``cli``. Eq. 13 lives in :mod:`oc_imitation.control.lagrange`.

The public names below are imported on first use (PEP 562), so that ``import oc_imitation``
(and every command that fails on bad input) does not pay for hmmlearn, Pinocchio and the QP
solvers it does not need.
"""

from __future__ import annotations

import importlib

from .exceptions import (
    BackendError,
    ConfigError,
    DemonstrationError,
    InputError,
    ModelFileError,
    OcImitationError,
    RobotError,
    SolverError,
    StepDataError,
)

__version__ = "0.1.0"

#: public name -> submodule that defines it
_LAZY = {
    "Robot": ".kinematics",
    "available_backends": ".control", "reproduce": ".control", "solve_step": ".control",
    "smooth": ".smoothing",
    "TaskModel": ".model", "learn": ".model",
    "deploy": ".deploy",
}

__all__ = [
    "BackendError", "ConfigError", "DemonstrationError", "InputError", "ModelFileError",
    "OcImitationError", "Robot", "RobotError", "SolverError", "StepDataError", "__version__",
    "available_backends", "reproduce", "smooth", "solve_step",
    "TaskModel", "learn", "deploy",
]


def __getattr__(name: str) -> object:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
