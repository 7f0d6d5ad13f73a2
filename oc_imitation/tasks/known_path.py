"""Demonstrations of a known path, and how faithfully a retrieved path keeps it.

The path: a hand circling ``turns`` times at ``radius`` in x-y, then lifting by ``lift`` in z
and coming back down (a stir, then a strike). Each demonstration runs it at its own pace (a
monotone time warp), at 15 Hz, with white Gaussian noise of ``noise`` metres on every
sample (:func:`known_path_set`). A retrieved path is compared with the true one after a DTW
alignment (:func:`path_error`): its RMS distance, the circle's radius and the lift's height
it keeps, as fractions of the true ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..demonstrations.dataset import Demonstration, DemonstrationSet, Signal
from ..encoding.aligned import warping_path

#: The hand's signals: position [m] on a 0.2 m range, 1 mm resolution.
SIGNALS = tuple(Signal(f"r_hand_{a}", "hand", 0.2, 0.001) for a in "xyz")
#: Samples of the true path the retrieved one is aligned to.
TRUE_SAMPLES = 400


@dataclass(frozen=True)
class KnownPath:
    """The known path and how it is demonstrated.

    Attributes
    ----------
    radius : float
        The circle's radius [m].
    turns : float
        Turns of the circle, over normalised time ``circle``.
    circle : tuple of float
        Normalised times the circle starts and ends at.
    lift : float
        Height of the lift [m], a Gaussian bump centred at normalised time ``peak_at``...
    peak_at, peak_width : float
        ... of standard deviation ``peak_width`` (normalised time).
    n_demos : int
    samples : tuple of int
        Lowest and highest number of samples of a demonstration (uniform), at ``rate_hz``.
    warp : float
        Largest amplitude of the time warp: the pace varies within 1 +- warp.
    rate_hz : float
    """

    radius: float = 0.025
    turns: float = 1.5
    circle: tuple[float, float] = (0.1, 0.65)
    lift: float = 0.04
    peak_at: float = 0.83
    peak_width: float = 0.05
    n_demos: int = 5
    samples: tuple[int, int] = (60, 90)
    warp: float = 0.45
    rate_hz: float = 15.0


class KnownSet(NamedTuple):
    """Result of :func:`known_path_set`.

    Attributes
    ----------
    demos : DemonstrationSet
        The noisy demonstrations (signals :data:`SIGNALS`).
    clean : list of array, shape (n_k, 3)
        Each demonstration without its noise [m].
    """

    demos: DemonstrationSet
    clean: list[np.ndarray]


class PathError(NamedTuple):
    """Result of :func:`path_error`.

    Attributes
    ----------
    rms : float
        RMS distance [m] between the DTW-matched samples of the true and retrieved paths.
    radius : float
        Mean radius of the retrieved circle / the true radius.
    lift : float
        The retrieved lift above the path's start / the true lift.
    """

    rms: float
    radius: float
    lift: float


def true_path(s: np.ndarray, shape: KnownPath) -> np.ndarray:
    """Sample the known path at normalised times ``s`` (n,): array, shape (n, 3) [m]."""
    a, b = shape.circle
    phi = 2 * np.pi * shape.turns * np.clip((s - a) / (b - a), 0.0, 1.0)
    z = shape.lift * np.exp(-0.5 * ((s - shape.peak_at) / shape.peak_width) ** 2)
    return np.column_stack([shape.radius * np.cos(phi), shape.radius * np.sin(phi), z])


def known_path_set(shape: KnownPath, noise: float, seed: int) -> KnownSet:
    """Demonstrations of the known path, time-warped and noisy.

    Each demonstration's normalised time is ``u = s + a sin(2 pi k s) / (2 pi k)`` with
    ``a`` uniform in +-``warp`` and ``k`` 1 or 2 (monotone for ``warp`` < 1).

    Parameters
    ----------
    shape : KnownPath
    noise : float
        Standard deviation of the white noise on every sample [m].
    seed : int
        Seed of the lengths, warps and noise.
    """
    rng = np.random.default_rng(seed)
    demos, clean = [], []
    for _ in range(shape.n_demos):
        n = int(rng.integers(shape.samples[0], shape.samples[1] + 1))
        s = np.linspace(0.0, 1.0, n)
        k = int(rng.integers(1, 3))
        u = s + rng.uniform(-shape.warp, shape.warp) * np.sin(2 * np.pi * k * s) / (2 * np.pi * k)
        path = true_path(u, shape)
        clean.append(path)
        demos.append(Demonstration(np.arange(n) / shape.rate_hz,
                                   path + rng.normal(0.0, noise, path.shape)))
    return KnownSet(DemonstrationSet(SIGNALS, demos, shape.rate_hz), clean)


def path_error(path: np.ndarray, shape: KnownPath) -> PathError:
    """How faithfully ``path`` (n, 3) [m] keeps the known path (see :class:`PathError`).

    The path is aligned to :data:`TRUE_SAMPLES` samples of the true one by DTW; the radius is
    measured on the samples matched to the circle's middle (away from its ends), the lift as
    the path's highest z above the median of its first tenth.
    """
    s = np.linspace(0.0, 1.0, TRUE_SAMPLES)
    truth = true_path(s, shape)
    pairs = warping_path(truth, path)
    gap = np.linalg.norm(truth[pairs[:, 0]] - path[pairs[:, 1]], axis=1)
    a, b = shape.circle
    inner = pairs[(s[pairs[:, 0]] > a + 0.05 * (b - a)) & (s[pairs[:, 0]] < b - 0.05 * (b - a)), 1]
    radius = float(np.mean(np.hypot(path[inner, 0], path[inner, 1]))) / shape.radius
    start = np.median(path[: max(1, len(path) // 10), 2])
    return PathError(float(np.sqrt(np.mean(gap ** 2))), radius,
                     float(path[:, 2].max() - start) / shape.lift)
