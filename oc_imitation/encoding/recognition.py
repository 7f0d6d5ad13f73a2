"""Recognition (Sec. 2.2): does a new demonstration belong to the learned task?

The forward algorithm (hmmlearn's ``score``) gives log p(x_1 .. x_N | model); divided by N it
becomes a per-sample log-likelihood, comparable across lengths. For a
:class:`~oc_imitation.preprocessing.scaling.Scaling` the log-Jacobian of the standardisation is
added back (signal units); the task model's
:class:`~oc_imitation.encoding.space.GestureSpace` scores the latent coordinates themselves.

Threshold: leave-one-out over the training demonstrations. Each demonstration is scored by
a model of the chosen number of states fitted on the others; a new demonstration belongs if
its per-sample log-likelihood is at least

    threshold = min_k LOO_k - margin,   margin = max(MIN_MARGIN, spread of the LOO_k),

so a fresh demonstration is judged against how well unseen demonstrations of the same task
are explained, not against the (over-fitted) training scores.
"""

from __future__ import annotations

import numpy as np
from hmmlearn.hmm import GaussianHMM

from ..preprocessing.floor import quiet_em
from ..preprocessing.scaling import Scaling
from .hmm import fit_full_hmm
from .space import GestureSpace

#: Smallest margin below the worst leave-one-out score, nats per sample.
MIN_MARGIN = 1.0


def per_sample_log_likelihood(hmm: GaussianHMM, scaling: Scaling | GestureSpace,
                              X: np.ndarray) -> float:
    """Forward-algorithm log-likelihood of one demonstration, per sample (see module doc).

    Parameters
    ----------
    X : array, shape (n_samples, n_features)
        The demonstration's kept signals.
    """
    with quiet_em():
        total = hmm.score(scaling.apply(X))
    return float(total / X.shape[0] + scaling.log_jacobian())


def leave_one_out_scores(demos: list[np.ndarray], scaling: Scaling | GestureSpace,
                         n_states: int) -> np.ndarray:
    """Per-sample log-likelihood of each demo under a model fitted on the others.

    Returns
    -------
    array, shape (K,)
    """
    scores = []
    for k in range(len(demos)):
        rest = [d for j, d in enumerate(demos) if j != k]
        lengths = [d.shape[0] for d in rest]
        K = max(1, min(n_states, min(lengths) // 2))
        hmm = fit_full_hmm(scaling.apply(np.concatenate(rest), lengths), lengths, K)
        scores.append(per_sample_log_likelihood(hmm, scaling, demos[k]))
    return np.array(scores)


def belongs_threshold(loo_scores: np.ndarray) -> float:
    """Threshold on the per-sample log-likelihood (formula in the module docstring)."""
    finite = loo_scores[np.isfinite(loo_scores)]
    if finite.size == 0:
        return -np.inf
    margin = max(MIN_MARGIN, float(finite.max() - finite.min()))
    return float(finite.min() - margin)
