"""The transfer function f of Fig. 6: variability d_i -> a weight in [0, 1].

With r the sensor's resolution and u = ``cutoff_fraction`` x range the variability at which a
signal carries no information any more,

    f(d) = 1                                     if d <= r
    f(d) = (1 + cos(pi (d - r) / (u - r))) / 2   if r < d < u
    f(d) = 0                                     if d >= u

a raised cosine: continuous with a continuous slope, strictly decreasing between r and u.
Signals with f(d_i) < :data:`DROP_THRESHOLD` are dropped (Sec. 2.1).

The default ``cutoff_fraction`` = 0.15 puts u just below the spread of pure noise: a signal
uniformly distributed over its range has a standard deviation of 0.29 x range, Gaussian noise
whose range is its observed span about 0.17 x range; both get f = 0.
"""

from __future__ import annotations

import numpy as np

#: Signals whose weight f(d_i) falls below this are dropped (Sec. 2.1).
DROP_THRESHOLD = 0.1
#: Default u / range of the transfer function.
DEFAULT_CUTOFF_FRACTION = 0.15


def transfer(d: np.ndarray, resolution: np.ndarray, range_: np.ndarray,
             cutoff_fraction: float = DEFAULT_CUTOFF_FRACTION) -> np.ndarray:
    """f(d_i) of Fig. 6 (formula in the module docstring).

    Parameters
    ----------
    d : array, shape (n_signals,)
        Variability d_i (Eq. 2), in each signal's unit.
    resolution, range_ : array, shape (n_signals,)
        Sensor resolution r and range, same unit as ``d``, > 0.
    cutoff_fraction : float
        u = cutoff_fraction x range, in (0, 1]. If u <= r (a very coarse sensor) the
        function becomes a step at r.

    Returns
    -------
    array, shape (n_signals,)
        Values in [0, 1].
    """
    d, r = np.asarray(d, float), np.asarray(resolution, float)
    u = cutoff_fraction * np.asarray(range_, float)
    span = np.where(u > r, u - r, 1.0)
    s = np.clip((d - r) / span, 0.0, 1.0)
    f = 0.5 * (1.0 + np.cos(np.pi * s))
    return np.where(d <= r, 1.0, np.where(u > r, f, 0.0))
