"""Time normalisation: every demonstration mapped onto normalised time s in [0, 1].

Used where demonstrations must be compared sample by sample without an HMM: the naive
Euclidean variability of Sec. 2.1 and the mean curve that stands in for dropped signals.
"""

from __future__ import annotations

import numpy as np


def normalised_time(n_samples: int) -> np.ndarray:
    """``n_samples`` evenly spaced instants of normalised time, array, shape (n_samples,)."""
    return np.linspace(0.0, 1.0, n_samples)


def resample(values: np.ndarray, n_samples: int) -> np.ndarray:
    """Linearly resample one demonstration to ``n_samples`` in normalised time.

    Parameters
    ----------
    values : array, shape (n_in, n_signals)
    n_samples : int

    Returns
    -------
    array, shape (n_samples, n_signals)
    """
    s_in, s_out = normalised_time(values.shape[0]), normalised_time(n_samples)
    return np.column_stack([np.interp(s_out, s_in, col) for col in values.T])


def resampled_stack(demos_values: list[np.ndarray], n_samples: int | None = None) -> np.ndarray:
    """All demonstrations resampled to a common length, array, shape (K, n_samples, n_signals).

    ``n_samples`` defaults to the rounded mean length of the demonstrations.
    """
    n = n_samples or int(round(np.mean([v.shape[0] for v in demos_values])))
    return np.stack([resample(v, n) for v in demos_values])
