r"""The space the fully-connected HMM encodes (Sec. 2.2): the gesture, without its context.

Each demonstration is centred on its own mean, each signal divided by its declared range,
and the result projected on the principal components that explain :data:`VARIANCE_KEPT` of
the variance, whitened:

.. math::
    z(t) = \bigl((x(t) - \bar x) / r\bigr)\, V \Lambda^{-1/2}.

Why not the raw kept signals, as Sec. 2.2 prints it:

* The offsets between demonstrations are the context the demonstrator varied on purpose
  (where the pan or the nail was); the weights (Eq. 5) have already measured them. Left in,
  they dominate a full-covariance HMM: where the joints differ more between
  demonstrations than within one (the fondue's right arm), BIC chooses a few states that
  each hold whole demonstrations, and the retrieved trajectory does not stir.
* A full covariance in D dimensions costs D (D + 3) / 2 parameters a state; with 19 kept
  signals and 5 demonstrations BIC (Eq. 3) cannot afford more than a few states. The
  paper's own footnote 1 names this limit; projecting on a few principal components first
  is the remedy its authors adopted later (Calinon, Guenter & Billard 2007, IEEE SMC-B).
* Dividing by the range (``signals.toml``) rather than the standard deviation keeps sensor
  noise small: standardised, a signal that is only tracker noise weighs as much in the PCA
  as the gesture itself.

The HMM's states are then phases of the gesture (the shipped fondue's 3 states cycle once a
turn; the hammer's 2 states alternate once a slam); retrieval reads each state's value in signal units as
the posterior-weighted mean of the raw demonstrations (:func:`state_means`), so the
regenerated trajectory carries both the gesture and its typical context. Recognition
(:mod:`.recognition`) scores the same latent coordinates, completed into a density of the
demonstration in signal units: the directions left out (:meth:`GestureSpace.residual_log_pdf`),
the change of variables (:meth:`GestureSpace.log_jacobian`), and, outside this space, the
dropped signals and where the demonstration was made.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from hmmlearn.hmm import GaussianHMM
from sklearn.decomposition import PCA

from ..hmm.engine import quiet_em

#: Fraction of the centred, range-scaled variance the principal components keep.
VARIANCE_KEPT = 0.95


class GestureSpace(NamedTuple):
    """``z = ((x - mean over the demonstration) / range) @ projection`` (see module doc).

    Attributes
    ----------
    scale : array, shape (n_signals,)
        Each signal's range, signal units.
    projection : array, shape (n_signals, n_latent)
        Principal directions divided by their standard deviation (whitened).
    residual_var : float
        Variance, in range units squared, of each of the ``n_signals - n_latent`` principal
        directions left out (their mean variance: probabilistic PCA's maximum-likelihood
        estimate, Tipping & Bishop 1999), floored like the kept ones. Gives the
        demonstration a density off the latent subspace, see :meth:`residual_log_pdf`.
    """

    scale: np.ndarray
    projection: np.ndarray
    residual_var: float

    def apply(self, X: np.ndarray, lengths: list[int] | None = None) -> np.ndarray:
        """Latent coordinates, array, shape (n_samples, n_latent).

        Parameters
        ----------
        X : array, shape (n_samples, n_signals)
            One demonstration, or several concatenated with their ``lengths``; each is
            centred on its own mean.
        lengths : list of int, optional
        """
        return self._centred(X, lengths) @ self.projection

    def _centred(self, X: np.ndarray, lengths: list[int] | None) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        parts = np.split(X, np.cumsum(lengths)[:-1]) if lengths is not None else [X]
        return np.concatenate([P - P.mean(axis=0) for P in parts]) / self.scale

    def log_jacobian(self) -> float:
        r"""Return what turns a log-density of ``z`` into one of the signals, per sample.

        Added to a log-density of ``z`` (per sample), it gives one of the centred signals'
        component on the latent subspace, in signal units.

        With ``u = (x - \bar x) / r`` and ``z = V^T u / \sigma`` (V orthonormal principal
        directions, :math:`\sigma` their standard deviations), the map from the subspace
        spanned by V to z has determinant :math:`\prod_j 1/\sigma_j` and ``x -> u`` has
        :math:`\prod_i 1/r_i`: the log-Jacobian is
        :math:`-\sum_j \log \sigma_j - \sum_i \log r_i`. The directions left out are
        scored by :meth:`residual_log_pdf`, so that the two together are a density of every
        kept signal whatever the number of components.
        """
        sigma = 1.0 / np.linalg.norm(self.projection, axis=0)
        return float(-np.sum(np.log(sigma)) - np.sum(np.log(self.scale)))

    def residual_log_pdf(self, X: np.ndarray, lengths: list[int] | None = None) -> np.ndarray:
        r"""Log-density of each sample's component off the latent subspace, range units.

        :math:`e = u - V V^T u` is isotropic Gaussian in the :math:`m = D - L` directions
        left out: :math:`-\tfrac{m}{2}\log(2\pi s^2) - |e|^2 / (2 s^2)`, s^2 =
        ``residual_var``. 0 when every direction is kept.

        Returns
        -------
        array, shape (n_samples,)
        """
        D, L = self.projection.shape
        if L >= D:
            return np.zeros(len(X))
        u = self._centred(X, lengths)
        V = self.projection / np.linalg.norm(self.projection, axis=0)
        e2 = np.maximum((u ** 2).sum(axis=1) - ((u @ V) ** 2).sum(axis=1), 0.0)
        m = D - L
        return -0.5 * (m * np.log(2 * np.pi * self.residual_var) + e2 / self.residual_var)


def fit_gesture_space(demos: list[np.ndarray], ranges: np.ndarray, resolutions: np.ndarray,
                      variance_kept: float | None = VARIANCE_KEPT,
                      max_components: int | None = None) -> GestureSpace:
    """Principal components of the centred, range-scaled demonstrations (scikit-learn PCA).

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
        The kept signals of each demonstration, signal units.
    ranges, resolutions : array, shape (n_signals,)
        From ``signals.toml``; ranges > 0.
    variance_kept : float or None
        Keep the fewest components that explain this fraction of the variance. None: keep
        every component the sensors resolve (standard deviation above the finest
        resolution, range units), at least one.
    max_components : int, optional
        At most this many components.

    A component's standard deviation is floored at the finest resolution (in range units),
    so constant or nearly constant data give a finite projection: motion below what the
    sensors resolve is not a gesture.
    """
    ranges = np.asarray(ranges, dtype=float)
    Z = np.concatenate([(D - D.mean(axis=0)) / ranges for D in demos])
    n_max = min(Z.shape)
    with np.errstate(invalid="ignore", divide="ignore"):  # all-constant data: 0 / 0 ratios
        pca = PCA(n_components=n_max, svd_solver="full").fit(Z)
    floor = float(np.min(np.asarray(resolutions, dtype=float) / ranges))
    variances = np.maximum(pca.explained_variance_, 0.0)
    if variance_kept is None:
        n_latent = int(np.sum(variances > floor ** 2))
    else:
        ratio = np.nan_to_num(pca.explained_variance_ratio_, nan=0.0)
        n_latent = int(np.searchsorted(np.cumsum(ratio), variance_kept * ratio.sum()) + 1)
    n_latent = min(max(n_latent, 1), n_max, max_components or n_max)
    std = np.maximum(np.sqrt(variances[:n_latent]), floor)
    left_out = variances[n_latent:]
    residual_var = max(float(left_out.mean()) if left_out.size else 0.0, floor ** 2)
    return GestureSpace(scale=ranges, projection=pca.components_[:n_latent].T / std,
                        residual_var=residual_var)


def state_posteriors(hmm: GaussianHMM, space: GestureSpace,
                     demos: list[np.ndarray]) -> np.ndarray:
    """Each sample's state posterior (forward-backward), array, shape (n_samples, n_states).

    Parameters
    ----------
    demos : list of array, shape (n_k, n_signals)
        The training demonstrations' kept signals, signal units, concatenated in order.
    """
    lengths = [len(D) for D in demos]
    with quiet_em():
        return hmm.predict_proba(space.apply(np.concatenate(demos), lengths), lengths)


def state_means(gamma: np.ndarray, values: list[np.ndarray]) -> np.ndarray:
    """Each state's mean of per-sample ``values``, weighted by its posterior.

    Parameters
    ----------
    gamma : array, shape (n_samples, n_states)
        :func:`state_posteriors` of the demonstrations.
    values : list of array, shape (n_k, n_values)
        Per-sample quantities of the same demonstrations: their raw signals (what retrieval
        interpolates) or the object's motion (:func:`oc_imitation.model.object_motion`).

    Returns
    -------
    array, shape (n_states, n_values)
        Signal units. A state no sample visits (posterior mass 0) gets the overall mean.
    """
    V = np.concatenate(values)
    mass = gamma.sum(axis=0)
    means = (gamma.T @ V) / np.maximum(mass, 1e-300)[:, None]
    return np.where((mass > 1e-12)[:, None], means, V.mean(axis=0))
