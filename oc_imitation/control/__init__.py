"""How to imitate (Sec. 2.4): the per-step optimal controller and its solver backends."""

from .lagrange import DEFAULT_DAMPING, quadratic_form, solve_closed_form

__all__ = ["DEFAULT_DAMPING", "quadratic_form", "solve_closed_form"]
