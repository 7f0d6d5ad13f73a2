r"""The measurement noise of each signal, estimated from the demonstrations themselves.

A tracker adds noise that is independent from sample to sample (Sec. 4: the stereo vision
measures hands and objects to 10 mm at 15 Hz), while a demonstrated motion is smooth at that
rate. Second differences :math:`\Delta^2 x_t = x_{t+1} - 2 x_t + x_{t-1}` all but cancel the
smooth motion and leave :math:`6 \sigma^2` of white noise of variance :math:`\sigma^2`; their
median square (divided by the median of :math:`\chi^2_1`, 0.455) is robust to the few samples
where the motion itself accelerates. This is the classical difference-based noise estimate
(Rice, 1984; von Neumann's mean square successive difference), used so that the spread of a
phase across demonstrations (:func:`~oc_imitation.metric.timevarying.phase_spread`) measures
the gesture, not the sensor, and so that a still object is told from its tracked jitter
(:func:`~oc_imitation.model.object_motion`).
"""

from __future__ import annotations

import numpy as np

#: Median of chi-square with one degree of freedom: median(z^2) for z ~ N(0, 1).
_MEDIAN_CHI2_1 = 0.45493642311957


def noise_variance(X: np.ndarray, lengths: list[int]) -> np.ndarray:
    """White-noise variance of each column of the stacked demonstrations ``X``.

    Parameters
    ----------
    X : array, shape (sum(lengths), n_signals)
        Demonstrations one after the other, any unit.
    lengths : list of int
        Samples of each demonstration (second differences never straddle two of them).

    Returns
    -------
    array, shape (n_signals,)
        In the squared unit of ``X``; 0 for a signal without three consecutive samples or
        without noise (a smooth or piecewise-linear signal).
    """
    X = np.asarray(X, dtype=float)
    bounds = np.cumsum([0, *lengths])
    d2 = [X[a + 2:b] - 2.0 * X[a + 1:b - 1] + X[a:b - 2]
          for a, b in zip(bounds[:-1], bounds[1:]) if b - a >= 3]
    if not d2:
        return np.zeros(X.shape[1])
    return np.median(np.concatenate(d2) ** 2, axis=0) / (6.0 * _MEDIAN_CHI2_1)
