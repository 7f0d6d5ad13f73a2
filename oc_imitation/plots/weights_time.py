"""W(t), the weights over the task (the paper's Sec. 5): ``weights_over_time.png``.

One heat-map row per signal, grouped as in Fig. 12 (joint angles, absolute hand path, hand
path relative to the objects), time normalised to [0, 1] left to right, colour = w_i(t) from 0
(free) to 1 (strict). Beside each group, one column with the constant weight w_i = f(d_i) of
Eq. 5 for the same signals: where a row changes along the task and its constant weight sits
in between, the constant metric has blurred a constraint that holds in one phase only.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..demonstrations.dataset import Signal
from ..demonstrations.kinds import GROUP_TITLES
from .figures import paper_label, plt, save_figure


def weights_over_time_figure(task: str, signals: Sequence[Signal], weights: ArrayLike,
                             t: ArrayLike, weights_over_time: ArrayLike,
                             path: str | os.PathLike, title: str | None = None) -> None:
    """Draw W(t) beside the constant weights.

    E.g. of a fitted :class:`~oc_imitation.model.TaskModel`: ``signals_``, ``weights_`` and
    ``retrieve_weights(len(t))``.

    Parameters
    ----------
    task : str
        Named in the default title.
    signals : sequence of Signal
    weights : array-like, shape (n_signals,)
        The constant weights w_i = f(d_i) of Eq. 5.
    t : array-like, shape (n_t,)
        Normalised time of the task, in [0, 1].
    weights_over_time : array-like, shape (n_t, n_signals)
        w_i(t) at ``t``.
    path : path-like
        PNG to write.
    title : str, optional
        Figure title (default: the task's W(t)).
    """
    t = np.asarray(t, dtype=float)
    w, W_t = np.asarray(weights, dtype=float), np.asarray(weights_over_time, dtype=float)
    groups = [g for g in GROUP_TITLES if any(s.group == g for s in signals)]
    counts = [sum(s.group == g for s in signals) for g in groups]
    fig, axes = plt.subplots(len(groups), 2, figsize=(9.0, 1.1 + 0.24 * sum(counts) + 0.4 * len(groups)),
                             squeeze=False, sharex="col",
                             gridspec_kw={"height_ratios": counts, "width_ratios": [14, 1],
                                          "hspace": 0.25, "wspace": 0.06})
    images = []
    for (ax, ax_c), g in zip(axes, groups):
        mine = [i for i, s in enumerate(signals) if s.group == g]
        images.append(ax.imshow(W_t[:, mine].T, aspect="auto", cmap="viridis", vmin=0.0,
                                vmax=1.0, extent=(t[0], t[-1], len(mine) - 0.5, -0.5),
                                interpolation="nearest"))
        ax.set_yticks(range(len(mine)), [paper_label(signals[i].name, g) for i in mine],
                      fontsize=7)
        ax.set_ylabel(GROUP_TITLES[g], fontsize=8)
        ax_c.imshow(w[mine][:, None], aspect="auto", cmap="viridis",
                    vmin=0.0, vmax=1.0, interpolation="nearest")
        ax_c.set_xticks([])
        ax_c.set_yticks([])
    axes[0, 1].set_title("Eq. 5\nconst.", fontsize=7)
    axes[-1, 0].set_xlabel("normalised time of the task")
    fig.colorbar(images[0], ax=axes[:, 1], fraction=0.8, pad=0.6, label="weight")
    fig.suptitle(title or f"{task}: weights over time W(t) "
                 "(left) and constant weights (right)", fontsize=10)
    save_figure(fig, path)
