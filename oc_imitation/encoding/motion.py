r"""The features recognition scores: each signal, its velocity and its acceleration (Sec. 2.2).

Positions alone say where the hand is, not which way it goes nor where it turns, so the
recognition HMM (:mod:`.recognition`) reads every signal with its first and second
derivatives with respect to the phase t / T of the demonstration (rate-independent), the
delta and delta-delta features of HMM speech recognisers. The derivatives are
Savitzky-Golay fits over half a Sec. 2.1 phase (:func:`velocity_window`,
:func:`acceleration_window`), so that sensor noise is not amplified and no two phases are
blurred together.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.signal import savgol_coeffs

from ..hmm.left_right import MAX_STATES

#: Feature blocks of :func:`motion_features`: the signals, their velocity, their acceleration.
MOTION_BLOCKS = 3

@functools.lru_cache(maxsize=64)
def _savgol_matrices(w: int, deriv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Savitzky-Golay derivative weights (quadratic, window w, unit spacing).

    The centred ones, and those of the first and last w // 2 samples, which SciPy's
    ``mode="interp"`` takes from the polynomial fitted to the first and last window.
    """
    order = min(2, w - 1)
    half = w // 2
    centre = savgol_coeffs(w, order, deriv=deriv, use="dot")
    head = np.stack([savgol_coeffs(w, order, deriv=deriv, pos=i, use="dot")
                     for i in range(half)])
    tail = np.stack([savgol_coeffs(w, order, deriv=deriv, pos=w - half + i, use="dot")
                     for i in range(half)])
    return centre, head, tail


def _savgol_derivative(X: np.ndarray, w: int, deriv: int = 1) -> np.ndarray:
    """Differentiate as ``scipy.signal.savgol_filter(X, w, 2, deriv=deriv, mode="interp")``.

    The same numbers (along axis 0) from cached weights: the filter refits the edge
    polynomials on every call, 4 times the cost of the rest, and recognition differentiates
    every demonstration for every model.
    """
    centre, head, tail = _savgol_matrices(w, deriv)
    half = w // 2
    out = np.empty_like(X)
    windows = np.lib.stride_tricks.sliding_window_view(X, w, axis=0)  # (N - w + 1, D, w)
    out[half:len(X) - half] = windows @ centre
    out[:half] = head @ X[:w]
    out[len(X) - half:] = tail @ X[-w:]
    return out


def velocity_window(n_samples: int) -> int:
    """Return the samples (odd, >= 3) of each velocity's Savitzky-Golay window.

    Half a phase of Sec. 2.1's 20 (1/40 of the demonstration), so that no derivative
    blurs two of them together (:func:`motion_features`).
    """
    return max(3, 2 * (n_samples // (4 * MAX_STATES)) + 1)


def acceleration_window(n_samples: int) -> int:
    """Return the samples of each acceleration's window: the velocity's plus 2.

    A quadratic through 3 samples fits them exactly and its curvature is the raw second
    difference, sensor noise times 2; 2 more samples average it.
    """
    return velocity_window(n_samples) + 2


def motion_features(X: np.ndarray) -> np.ndarray:
    """Each sample's signals, velocity and acceleration: the features recognition scores.

    The derivatives are with respect to the phase s = t / T in [0, 1] of the demonstration:
    Savitzky-Golay derivatives (quadratic, :func:`velocity_window`,
    :func:`acceleration_window`) times (N - 1) and (N - 1)^2, in the signals' own units.
    Per phase rather than per sample or per second, so that they do not vanish at high
    sampling rates and a slower demonstration of the same shape has the same ones. The
    velocity says which way the hand goes, the acceleration where it turns (the delta and
    delta-delta features of HMM speech recognisers): two gestures through the same places,
    one of them with a small dip or overshoot, differ most there. A fixed map of the
    demonstration, the same for every model, so that densities of it compare across models
    as densities of the signals do.

    Parameters
    ----------
    X : array, shape (n_samples, n_signals)

    Returns
    -------
    array, shape (n_samples, MOTION_BLOCKS n_signals)
        Zeros for the derivatives of fewer samples than their window.
    """
    X = np.asarray(X, dtype=float)
    N = len(X)
    zeros = np.zeros_like(X)
    if N < 3:
        return np.hstack([X, zeros, zeros])
    V = _savgol_derivative(X, velocity_window(N)) * (N - 1)
    wa = acceleration_window(N)
    A = _savgol_derivative(X, wa, deriv=2) * (N - 1) ** 2 if N >= wa else zeros
    return np.hstack([X, V, A])
