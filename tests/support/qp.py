"""An independent optimality check of the per-step box QP (Eq. 8 s.t. Eq. 7)."""

from __future__ import annotations

import numpy as np

from oc_imitation.control.lagrange import quadratic_form


def kkt_residual(J, c, d, W_theta, W_x, lower, upper, z) -> float:
    """Largest violation of the KKT conditions of the box QP at z (0 at the optimum)."""
    P, g = quadratic_form(J, c, d, W_theta, W_x)
    r = P @ z + g
    at_lower, at_upper = np.isclose(z, lower, atol=1e-9), np.isclose(z, upper, atol=1e-9)
    free = ~(at_lower | at_upper)
    pinned = at_lower & at_upper  # a zero-width box: its multiplier may have either sign
    at_lower, at_upper = at_lower & ~pinned, at_upper & ~pinned
    return float(max(np.abs(r[free]).max(initial=0.0), (-r[at_lower]).max(initial=0.0),
                     r[at_upper].max(initial=0.0)))
