"""Per-signal affine scaling applied before any HMM sees the data.

Signals of different modalities differ by orders of magnitude (rad, mm, m); hmmlearn's single
scalar covariance floor only makes sense once they share a scale. Every HMM of the pipeline
works on ``(x - center) / scale`` and reports results back in the signal's own unit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Scaling(NamedTuple):
    """``z = (x - center) / scale`` per signal.

    Attributes
    ----------
    center : array, shape (n_signals,)
    scale : array, shape (n_signals,)
        Strictly positive, in the signal's unit.
    """

    center: np.ndarray
    scale: np.ndarray

    def apply(self, X: np.ndarray, lengths: list[int] | None = None) -> np.ndarray:
        """Scaled data, array, shape (n_samples, n_signals).

        ``lengths`` (of concatenated demonstrations) is accepted for the same call as
        :meth:`oc_imitation.encoding.space.GestureSpace.apply`; one affine map serves all.
        """
        return (X - self.center) / self.scale

    def invert(self, Z: np.ndarray) -> np.ndarray:
        """Map data back to signal units, array, shape (n_samples, n_signals)."""
        return Z * self.scale + self.center

    def log_jacobian(self) -> float:
        """Return log |dz/dx| per sample: add it to a log-density of ``z`` to get one of ``x``."""
        return float(-np.sum(np.log(self.scale)))


def fit_scaling(X: np.ndarray, floor: np.ndarray) -> Scaling:
    """Centre on the mean, scale by the standard deviation but never below ``floor``.

    Parameters
    ----------
    X : array, shape (n_samples, n_signals)
    floor : array, shape (n_signals,)
        Smallest scale per signal, > 0 (e.g. its resolution), so a constant signal is
        scaled by its resolution rather than divided by zero.
    """
    center = X.mean(axis=0)
    # max(std, floor) computed in units of the floor: squares of signals far from unit scale
    # (1e-160, 1e160) would under- or overflow in their own units.
    spread = ((X - center) / floor).std(axis=0)
    return Scaling(center=center, scale=np.maximum(spread, 1.0) * floor)
