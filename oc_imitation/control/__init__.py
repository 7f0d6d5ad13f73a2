"""How to imitate (Sec. 2.4): the per-step optimal controller and its solver backends."""

from .backends import StepResult, StepSolver, available_backends, make_solver, solve_step
from .lagrange import DEFAULT_DAMPING, quadratic_form, solve_closed_form
from .reproduce import Desired, Reproduction, TaskWeights, reproduce

__all__ = ["DEFAULT_DAMPING", "Desired", "Reproduction", "StepResult", "StepSolver", "TaskWeights",
           "available_backends", "make_solver", "quadratic_form", "reproduce", "solve_closed_form",
           "solve_step"]
