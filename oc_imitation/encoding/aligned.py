"""Retrieval by averaging the demonstrations in aligned time (the shape they share).

The generalised trajectory is the demonstrations' mean taken where they do the same thing,
not at the same clock time, and smoothed at the scale the demonstrations support:

1. **Alignment.** Each demonstration is matched to a target by dynamic time warping
   (dtaidistance, squared Euclidean local cost on the standardised signals of Sec. 2.1); the
   first target is the reference demonstration the phases of W(t) are cut on
   (:mod:`~oc_imitation.metric.timevarying`), so the retrieved path runs on the reference's
   time and phase k of W(t) is where the path does what every demonstration did in phase k.
2. **Smooth warp.** A DTW path is a staircase that jumps to whichever sample fits the target
   best, noise included: averaging the samples it picks keeps the noise that agrees with the
   target (a peak grows by the noise's maximum). The warp is therefore read as a time map
   (the mean matched sample of each target sample), smoothed by a Gaussian of
   ``warp_sigma`` target samples, kept monotone, and each demonstration is interpolated at
   it (:func:`aligned_parts`).
3. **Mean and smoothing.** The aligned demonstrations are averaged, and the mean is smoothed
   by a Savitzky-Golay filter (a local polynomial, which keeps a peak's height where a moving
   average cuts it, :func:`smooth`) whose window is chosen per signal by
   leave-one-demonstration-out cross-validation (:func:`cross_validated_width`): the window
   at which the smoothed mean of the others best predicts the held-out demonstration. The
   noise of one demonstration is independent of the others', so this is the scale the data
   supports: none where the demonstrations agree to the sensor's resolution, wide where
   their noise dominates.
4. **Iteration.** The smoothed mean becomes the target and the (smoothed) demonstrations are
   aligned to it again, :data:`ITERATIONS` times in all, so that the alignment follows what
   the demonstrations share rather than the reference's own noise (DTW barycentre averaging's
   re-alignment, Petitjean et al. 2011, with the smoothed warps above).

The result keeps a cycle's amplitude, which a clock-time mean loses where the demonstrations'
cycles are out of phase, and a corner's, which key-points at the states' mid-times cut
(:mod:`.retrieval`).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from scipy.ndimage import convolve1d, gaussian_filter1d
from scipy.signal import savgol_coeffs

from ..preprocessing.scaling import Scaling

#: Alignments to the current mean (the first to the reference demonstration).
ITERATIONS = 2
#: Degree of the smoothing polynomial (:func:`smooth`).
POLYORDER = 5
#: Candidate smoothing windows [target samples]; the first is no smoothing.
WIDTHS = np.r_[0, np.arange(POLYORDER + 1 + POLYORDER % 2, 42, 2)]


class AlignedMean(NamedTuple):
    """Result of :func:`aligned_mean`.

    Attributes
    ----------
    values : array, shape (n_target, n_signals)
        The smoothed mean in aligned time, signal units, one row per sample of the reference
        demonstration (normalised time ``linspace(0, 1, n_target)``).
    width : array, shape (n_signals,)
        The smoothing window chosen for each signal [target samples] (:func:`smooth`).
    parts : array, shape (n_demos, n_target, n_signals)
        Each demonstration interpolated at its smoothed warp onto the mean, signal units.
    """

    values: np.ndarray
    width: np.ndarray
    parts: np.ndarray


def warping_path(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """DTW warping path between ``a`` (n_a, D) and ``b`` (n_b, D) (dtaidistance, C code).

    Returns
    -------
    array of int, shape (n_path, 2)
        Matched (index in ``a``, index in ``b``) pairs, both non-decreasing, from (0, 0) to
        (n_a - 1, n_b - 1).
    """
    from dtaidistance import dtw, dtw_ndim

    a = np.ascontiguousarray(a, dtype=np.double)
    b = np.ascontiguousarray(b, dtype=np.double)
    if a.shape[1] == 1:  # dtaidistance's C code takes one column as a 1-D series
        return np.array(dtw.warping_path(a[:, 0].copy(), b[:, 0].copy(), use_c=True))
    return np.array(dtw_ndim.warping_path(a, b, use_c=True))


def smooth(values: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Each column of ``values`` (n, D) smoothed over its ``width`` (D,) [samples].

    A Savitzky-Golay filter (scipy's ``savgol_filter``, its weights computed once a window):
    the least-squares polynomial of degree :data:`POLYORDER` over a window of ``width``
    samples (odd; <= POLYORDER: none), which follows a corner or a peak that a moving average of the same window would cut.
    The ends are extended by their value (``mode="nearest"``): a degree-5 polynomial fitted
    to a noisy window and evaluated at its edge swings by several times the noise. Windows
    longer than the curve are shortened to it.
    """
    out = np.array(values, dtype=float)
    n = len(out)
    for w in np.unique(width):
        window = int(min(w, n if n % 2 else n - 1))
        if window > POLYORDER:
            cols = width == w
            out[:, cols] = convolve1d(out[:, cols], _savgol(window), axis=0, mode="nearest")
    return out


@functools.lru_cache(maxsize=64)
def _savgol(window: int) -> np.ndarray:
    """Savitzky-Golay weights of :func:`smooth` (``savgol_filter``'s own, computed once)."""
    coeffs: np.ndarray = savgol_coeffs(window, POLYORDER)
    coeffs.setflags(write=False)
    return coeffs


def aligned_parts(demos: list[np.ndarray], aligned_on: list[np.ndarray], target: np.ndarray,
                  warp_sigma: float) -> np.ndarray:
    """Every demonstration interpolated at its smoothed DTW warp onto ``target``.

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
        The demonstrations, signal units (what is interpolated).
    aligned_on : list of array, shape (n_k, n_signals)
        The same demonstrations as DTW compares them (standardised, smoothed).
    target : array, shape (n_target, n_signals)
        What they are aligned to, in the unit of ``aligned_on``.
    warp_sigma : float
        Gaussian sigma [target samples] of the warp's smoothing (0: the DTW path's own).

    Returns
    -------
    array, shape (n_demos, n_target, n_signals)
    """
    n = len(target)
    out = np.empty((len(demos), n, demos[0].shape[1]))
    for j, (X, Z) in enumerate(zip(demos, aligned_on, strict=True)):
        path = warping_path(target, Z)
        tau = (np.bincount(path[:, 0], weights=path[:, 1], minlength=n)
               / np.bincount(path[:, 0], minlength=n))
        if warp_sigma > 0:
            tau = gaussian_filter1d(tau, warp_sigma, mode="nearest")
        tau = np.clip(np.maximum.accumulate(tau), 0.0, len(X) - 1)
        index = np.arange(len(X))
        out[j] = np.column_stack([np.interp(tau, index, X[:, i]) for i in range(X.shape[1])])
    return out


def cross_validated_width(parts: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Choose each signal's smoothing window by leave-one-demonstration-out cross-validation.

    Per signal, the :data:`WIDTHS` entry at which the smoothed mean of all demonstrations but
    one best predicts the one left out (mean squared error over all of them).

    Parameters
    ----------
    parts : array, shape (n_demos, n, n_signals)
        The demonstrations in aligned time (:func:`aligned_parts`), n_demos >= 2.
    scale : array, shape (n_signals,)
        Units the errors are measured in (> 0); the choice is per signal, so it only matters
        for ties.

    Returns
    -------
    array, shape (n_signals,)
        Windows [samples] for :func:`smooth`.
    """
    J, n, D = parts.shape
    error = np.zeros((len(WIDTHS), D))
    flat = np.moveaxis(parts, 0, 1).reshape(n, J * D)  # the filter is linear: smooth each once
    for i, w in enumerate(WIDTHS):
        smoothed = np.moveaxis(smooth(flat, np.full(J * D, w)).reshape(n, J, D), 1, 0)
        others = (smoothed.sum(axis=0) - smoothed) / (J - 1)
        error[i] = np.mean(((others - parts) / scale) ** 2, axis=(0, 1))
    return WIDTHS[np.argmin(error, axis=0)]  # the first (narrowest) of equal errors


def aligned_mean(demos: list[np.ndarray], scaling: Scaling, reference: int,
                 warp_sigma: float, columns: np.ndarray | None = None) -> AlignedMean:
    """Average the demonstrations in aligned time and smooth at the scale they support.

    See the module docstring for the four steps.

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
        The demonstrations, signal units (at least 2).
    scaling : Scaling
        The standardisation DTW compares in (the left-right HMM's of Sec. 2.1).
    reference : int
        Index in ``demos`` of the first target and of the time the result runs on.
    warp_sigma : float
        Gaussian sigma [reference samples] of the warps' smoothing.
    columns : array of bool, shape (n_signals,), optional
        The signals DTW compares (the task's kept signals: those the demonstrations share);
        every signal is averaged along the warps they give. Default: all.

    Returns
    -------
    AlignedMean
    """
    cols = np.ones(demos[0].shape[1], bool) if columns is None else np.asarray(columns, bool)
    aligned_on = [scaling.apply(X)[:, cols] for X in demos]
    target = aligned_on[reference]
    for _ in range(ITERATIONS):
        parts = aligned_parts(demos, aligned_on, target, warp_sigma)
        width = cross_validated_width(parts, scaling.scale)
        values = smooth(parts.mean(axis=0), width)
        target = scaling.apply(values)[:, cols]
        aligned_on = [scaling.apply(smooth(X, width))[:, cols] for X in demos]
    return AlignedMean(values, width, parts)
