"""The optional ``fast`` extra: Numba, when it is installed and not switched off.

Numba compiles the kernels of the hot paths (Eq. 13 in :mod:`oc_imitation.control.lagrange`,
the forward kinematics in :mod:`oc_imitation.kinematics.compiled`); every one of them has a
NumPy or Pinocchio path that runs without it. ``OC_IMITATION_NUMBA=0`` in the environment
switches all of them off.
"""

from __future__ import annotations

import os
from typing import Any

#: Set this environment variable to ``0`` to run without Numba even where it is installed.
NUMBA_ENV = "OC_IMITATION_NUMBA"


def numba_module() -> Any:
    """Return the ``numba`` module, or None when it is missing or switched off (:data:`NUMBA_ENV`)."""
    if os.environ.get(NUMBA_ENV, "1") == "0":
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba
