"""An independent optimality check of the per-step box QP (Eq. 8 s.t. Eq. 7)."""

from __future__ import annotations

import numpy as np

from oc_imitation.control.lagrange import quadratic_form


def kkt_residual(J, c, d, W_theta, W_x, lower, upper, z) -> float:
    """Largest violation of the KKT conditions of the box QP at z (0 at the optimum).

    The natural residual |z - clip(z - (P z + g), lower, upper)|: the gradient where z is
    free, its wrong-signed part where z is at a bound, and no more than z's distance to the
    bound it should be at (an interior-point or augmented-Lagrangian answer 2e-8 inside an
    active bound is off by 2e-8, not by the bound's multiplier).
    """
    P, g = quadratic_form(J, c, d, W_theta, W_x)
    r = P @ z + g
    return float(np.abs(z - np.clip(z - r, lower, upper)).max(initial=0.0))
