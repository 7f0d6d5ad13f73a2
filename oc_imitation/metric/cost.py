r"""The cost normalisation, in one place.

How the weights w_i of Eq. 5 enter the controller (Eq. 6) and how the reported cost H of Eq. 4
stays in [0, 1].

Signals come in different units (rad, m) and spans. Each signal i has a sensor range
:math:`\rho_i` (its :attr:`~oc_imitation.demonstrations.dataset.Signal.range`), and errors are
measured in range-normalised units :math:`e_i / \rho_i`:

* **Controller** (Eq. 6, used by Eqs. 8-13): the diagonal weights are
  :math:`W_{ii} = w_i / \rho_i^2`, so that
  :math:`\tfrac12 e^T W e = \tfrac12 \sum_i w_i (e_i/\rho_i)^2` is Eq. 6 evaluated in
  range-normalised units and joints (rad) and hands (m) are traded fairly.
* **Reported cost** (Eq. 4): per step
  :math:`H(t) = \frac1K \sum_{i=1}^K w_i \min\!\left(1, (e_i(t)/\rho_i)^2\right)`
  with K the number of signals, and the total H is the mean of H(t) over the steps.
  Each term is in [0, w_i] with w_i in [0, 1], so H is in [0, 1] as Eq. 4 promises;
  the saturation at 1 only acts on errors larger than a whole sensor range, where Eq. 6
  (a raw quadratic form) would be unbounded.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class NormalisedCost(NamedTuple):
    """Reported cost of a reproduction (Eq. 4).

    Attributes
    ----------
    H_steps : array, shape (n_steps,)
        H(t), each in [0, 1].
    H : float
        Mean of H(t) over the steps, in [0, 1] (0 for no steps).
    """

    H_steps: np.ndarray
    H: float


def _positive_ranges(rho: np.ndarray) -> np.ndarray:
    rho = np.asarray(rho, dtype=float)
    if np.any(~np.isfinite(rho)) or np.any(rho <= 0):
        raise ValueError(f"signal ranges rho must be finite and > 0, got {rho}")
    return rho


def controller_weights(w: np.ndarray, rho: np.ndarray) -> np.ndarray:
    r"""Diagonal of the controller's weight matrix, :math:`W_{ii} = w_i / \rho_i^2` (Eq. 6).

    Parameters
    ----------
    w : array, shape (K,) or (n_steps, K)
        Signal weights w_i in [0, 1] (Eq. 5), constant or one row per step (W(t)).
    rho : array, shape (K,)
        Sensor ranges rho_i (> 0), in the signals' units.

    Returns
    -------
    array, shape of ``w``
        Weights per squared unit (rad^-2 for joints, m^-2 for hand coordinates).
    """
    rho = _positive_ranges(rho)
    return np.asarray(w, dtype=float) / rho**2


def normalised_cost(errors: np.ndarray, w: np.ndarray, rho: np.ndarray) -> NormalisedCost:
    r"""Return the reported cost of Eq. 4 in range-normalised units, bounded in [0, 1].

    Parameters
    ----------
    errors : array, shape (n_steps, K)
        Reproduced minus desired signal values e_i(t), in the signals' units.
    w : array, shape (K,) or (n_steps, K)
        Signal weights w_i in [0, 1], constant or one row per step (time-varying w_i(t)).
    rho : array, shape (K,)
        Sensor ranges rho_i (> 0).

    Returns
    -------
    NormalisedCost
        ``H_steps`` (n_steps,) and their mean ``H``.
    """
    errors = np.atleast_2d(np.asarray(errors, dtype=float))
    rho = _positive_ranges(rho)
    w = np.asarray(w, dtype=float)
    K = errors.shape[1]
    if w.shape not in ((K,), errors.shape) or rho.shape != (K,):
        raise ValueError(f"errors have shape {errors.shape} but w has shape {w.shape} "
                         f"and rho {rho.shape}")
    saturated = np.minimum(1.0, (errors / rho) ** 2)
    if w.ndim == 1:
        H_steps = saturated @ w / max(K, 1)
    else:  # w_i(t): one weighted sum per step
        H_steps = np.einsum("tk,tk->t", saturated, w) / max(K, 1)
    return NormalisedCost(H_steps, float(H_steps.mean()) if len(H_steps) else 0.0)
