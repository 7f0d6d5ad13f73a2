r"""DAQP's C entry point ``daqp_quadprog`` called from Numba-compiled code (the ``fast`` extra).

``daqp.solve`` builds DAQP's problem, settings and result structs and its output arrays in
Python on every call, which costs several times DAQP's own solve of an 8-joint step. The
wheel's extension exports the C API, so compiled code can fill the two structs itself and call
``daqp_quadprog(result, problem, NULL)``: NULL settings are DAQP's defaults, the same values
``daqp.solve`` passes by default, so both return the same solution bit for bit (the tests
compare them). The step kernel :func:`_daqp_step` runs Eq. 13 (:func:`.lagrange.eq13_step`)
and, when its step leaves the bounds, the bounded QP, in one call.

This module compiles only where :func:`.daqp_qp.c_kernels` has checked that the installed
``daqp`` is a release whose struct layout is the one written here (:data:`PROBLEM_WORDS`,
:data:`RESULT_WORDS`, from DAQP's ``types.h`` and ``api.h``) and whose answers agree with
``daqp.solve``; anywhere else :mod:`.daqp_qp` calls ``daqp.solve``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import daqp
import llvmlite.binding
import numba
import numba.extending
import numpy as np

from .box_qp import _clip
from .lagrange import OUTSIDE, _eq12_sums, compiled, compiled_eq13

#: 64-bit words of ``DAQPProblem``: ``int n, m, ms`` (+ padding), the pointers ``H, f, A,
#: bupper, blower, sense, break_points``, then ``int nh, problem_type``.
PROBLEM_WORDS = 10
#: 64-bit words of ``DAQPResult``: the pointers ``x, lam``, ``double fval, soft_slack``,
#: ``int exitflag, iter, nodes`` (+ padding), ``double solve_time, setup_time``.
RESULT_WORDS = 8
#: The word of ``DAQPResult`` whose low 32 bits are ``exitflag``.
EXITFLAG_WORD = 4

#: Status of :func:`daqp_step` when DAQP found no solution (see :mod:`.lagrange`'s codes).
DAQP_FAILED = 4

#: Eq. 13's compiled kernel, called by :func:`_daqp_step` as it is (not compiled again);
#: Numba is here (this module is imported only then), so it is never None.
_eq13: Callable = compiled_eq13()  # type: ignore[assignment]

llvmlite.binding.load_library_permanently(daqp.__file__)
#: Typed as Any: its stubs know no call of a type with arguments (Numba code calls it).
_quadprog: Any = numba.types.ExternalFunction(
    "daqp_quadprog", numba.types.void(numba.types.intp, numba.types.intp, numba.types.intp))


def _call_quadprog(P: np.ndarray, g: np.ndarray, A: np.ndarray, upper: np.ndarray,
                   lower: np.ndarray, x: np.ndarray) -> int:
    r"""DAQP on :math:`\min \tfrac12 x^T P x + g^T x` s.t. ``lower <= (x, A x) <= upper``.

    The first n entries of the bounds (m,) are simple bounds on x (n,), the other k = m - n
    bound the rows of A (k, n); the answer is written into ``x``. Every array C-contiguous
    float64 (Numba code only: it passes their addresses to C). Returns DAQP's exit flag
    (1: optimal).
    """
    n, m = g.shape[0], upper.shape[0]
    problem = np.zeros(PROBLEM_WORDS, dtype=np.int64)
    result = np.zeros(RESULT_WORDS, dtype=np.int64)
    sense = np.zeros(m, dtype=np.int32)
    problem[0] = n | (m << 32)  # int n, int m (little-endian)
    problem[1] = n  # int ms: the simple bounds
    problem[2] = P.ctypes.data
    problem[3] = g.ctypes.data
    problem[4] = A.ctypes.data if A.shape[0] else 0
    problem[5] = upper.ctypes.data
    problem[6] = lower.ctypes.data
    problem[7] = sense.ctypes.data
    result[0] = x.ctypes.data
    _quadprog(result.ctypes.data, problem.ctypes.data, 0)
    flag = result[EXITFLAG_WORD] & 0xFFFFFFFF
    return flag - (1 << 32) if flag >= (1 << 31) else flag


def _quadprog_arrays(P: np.ndarray, g: np.ndarray, A: np.ndarray, upper: np.ndarray,
                     lower: np.ndarray) -> tuple[np.ndarray, int]:
    """:func:`_call_quadprog` into a fresh x (n,): (x, exit flag); shapes as there."""
    x = np.zeros(g.shape[0])
    flag = _call_quadprog(P, g, A, upper, lower, x)
    return x, flag


def _daqp_step(J: np.ndarray, c: np.ndarray, d: np.ndarray, W_theta: np.ndarray,
               W_x: np.ndarray, damping: float, lower: np.ndarray,
               upper: np.ndarray) -> tuple[np.ndarray, int]:
    """Solve the step of :class:`.daqp_qp.DaqpSolver`: Eq. 13, or DAQP on Eq. 12 in the bounds.

    :func:`.lagrange.eq13_step` (its data checks included; the kernel of
    :func:`.lagrange.compiled_eq13`); when its step leaves the box, Eq. 12's P and g
    (:func:`.lagrange._eq12_sums`) solved by DAQP within ``lower``, ``upper`` (n,) and
    clipped into them (as :meth:`.backends.StepSolver.solve` clips). Returns
    (theta_dot (n,), status): :data:`.lagrange.OK`, :data:`.lagrange.OUTSIDE` (the bounded
    QP's step), :data:`DAQP_FAILED`, or the code of :func:`.lagrange.eq13_step`.
    """
    step, status = _eq13(J, c, d, W_theta, W_x, damping, lower, upper)
    if status != OUTSIDE:
        return step, status
    P, g = _eq12_sums(J, c, d, W_theta, W_x, damping)
    x, flag = _quadprog_arrays(P, g, np.zeros((0, g.shape[0])), upper, lower)
    if flag < 1 or not np.isfinite(x.sum()):
        return x, DAQP_FAILED
    for i in range(x.shape[0]):
        x[i] = _clip(x[i], lower[i], upper[i])
    return x, OUTSIDE


def kernels() -> tuple:
    """Compile (or load from Numba's cache) the kernels: (quadprog, step).

    ``quadprog(P, g, A, upper, lower)`` is :func:`_quadprog_arrays`; ``step`` is
    :func:`_daqp_step` with the signatures of :func:`.lagrange.compiled_eq13` that take
    bounds (J C- or Fortran-ordered, vectors contiguous; anything else raises ``TypeError``).
    """
    quadprog = compiled(_quadprog_arrays, _call_quadprog)
    vector = numba.float64[::1]
    signatures = [numba.types.Tuple((vector, numba.int64))(
        J, vector, vector, vector, vector, numba.float64, vector, vector)
        for J in (numba.float64[:, ::1], numba.float64[::1, :])]
    for f in (_call_quadprog, _quadprog_arrays, _clip, _eq12_sums):
        numba.extending.register_jitable(f)
    step = numba.njit(signatures, cache=True, nogil=True)(_daqp_step)
    return quadprog, step
