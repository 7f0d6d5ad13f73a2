"""The paper's figures with matplotlib.

Weights (Fig. 12) and cost map (Figs. 13, 18, 20, 24); the reproductions are in
:mod:`.trajectories`, the S figure of Figs. 1-2 in :mod:`.sfigure`.

Every function draws into a new figure and writes it to ``path`` atomically (PNG).
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from typing import Any

# No matplotlib.use() here: importing the library must not switch a notebook user's backend.
# Every figure is closed right after it is saved, so none is ever shown; where there is no
# display matplotlib falls back to Agg by itself.
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import ArrayLike

from ..demonstrations.dataset import Signal
from ..demonstrations.kinds import GROUP_TITLES
from ..fileio import atomic_write_bytes


def save_figure(fig: Any, path: str | os.PathLike) -> None:
    """Write ``fig`` to ``path`` as a PNG (atomically) and close it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def paper_label(name: str, group: str) -> str:
    """Fig. 12's label of a signal.

    ``r_saa`` -> ``R SAA``, ``l_hand_rel_y`` -> ``L yr``, ``r_hand_rel_cube_x`` -> ``R xr cube``.

    The side is the leading ``r``/``l`` of the end effector's (or joint's) name, as HOAP-2
    names its arms; other names are shown with the axis after them. Each kind draws its own
    (:meth:`~oc_imitation.demonstrations.kinds.SignalKind.label`).
    """
    sig = Signal(name, group)
    return sig.kind.label(name, sig.parts)


def _side(name: str, group: str) -> str:
    """``r``, ``l`` or ``""``: the arm of a HOAP-2-style signal name, for its bar's colour."""
    label = paper_label(name, group)
    return label[0].lower() if label[:2] in ("R ", "L ") else ""


def weights_figure(task: str, signals: Sequence[Signal], weights: ArrayLike, kept: ArrayLike,
                   n_demos: int, path: str | os.PathLike) -> None:
    """Bar chart of the weights w_i per signal, grouped as in Fig. 12 (dropped signals hatched).

    Parameters
    ----------
    task : str
        Named in the title.
    signals : sequence of Signal
    weights : array-like, shape (n_signals,)
        w_i = f(d_i) of Eq. 5.
    kept : array-like of bool, shape (n_signals,)
        False for the signals dropped (f < 0.1).
    n_demos : int
        Demonstrations learnt from (in the title).
    path : path-like
        PNG to write.
    """
    w, keep = np.asarray(weights, dtype=float), np.asarray(kept, dtype=bool)
    groups = [g for g in GROUP_TITLES if any(s.group == g for s in signals)]
    fig, axes = plt.subplots(1, len(groups), figsize=(3.2 + 2.2 * len(groups), 3.6), sharey=True,
                             gridspec_kw={"width_ratios": [sum(s.group == g for s in signals)
                                                           for g in groups]})
    axes = np.atleast_1d(axes)
    colours = {"r": "tab:red", "l": "tab:blue"}
    for ax, g in zip(axes, groups):
        mine = [i for i, s in enumerate(signals) if s.group == g]
        x = np.arange(len(mine))
        c = [colours.get(_side(signals[i].name, g), "tab:gray") for i in mine]
        bars = ax.bar(x, w[mine], color=c, edgecolor="black")
        for b, i in zip(bars, mine):
            if not keep[i]:
                b.set_hatch("//")
                b.set_alpha(0.5)
        ax.set_xticks(x, [paper_label(signals[i].name, g) for i in mine], rotation=60, fontsize=8)
        ax.set_title(GROUP_TITLES[g], fontsize=9)
        ax.set_ylim(0, 1.05)
        ax.axhline(0.1, color="gray", lw=0.8, ls=":")
    axes[0].set_ylabel("weight $w_i = f(d_i)$")
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours["r"]),
               plt.Rectangle((0, 0), 1, 1, color=colours["l"]),
               plt.Rectangle((0, 0), 1, 1, fc="white", ec="black", hatch="//"),
               plt.Line2D([0], [0], color="gray", ls=":")]
    # Under the panels, not inside one: high bars fill every corner of the relative panel.
    fig.legend(handles, ["right arm", "left arm", "dropped (f < 0.1)", "drop threshold"],
               fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=4, frameon=False)
    fig.suptitle(f"{task}: weights after {n_demos} demonstrations (Fig. 12)")
    save_figure(fig, path)


def cost_map_figure(task: str, axes: tuple[str, str], u: ArrayLike, v: ArrayLike, H: ArrayLike,
                    objects: ArrayLike, path: str | os.PathLike) -> None:
    """Map of H over object positions, blank where infeasible, the positions marked 1, 2, ...

    Parameters
    ----------
    task : str
        Named in the title.
    axes : tuple of str
        The grid's two moved coordinates, e.g. ``("x", "y")``
        (:class:`~oc_imitation.sweeps.cost_map.CostMap`).
    u, v : array-like, shape (n_u,), (n_v,)
        Grid values along ``axes[0]`` and ``axes[1]`` [m].
    H : array-like, shape (n_v, n_u)
        Cost H; NaN where the task has no solution.
    objects : array-like, shape (k, 3)
        The object at the reproductions shown [m].
    path : path-like
        PNG to write.
    """
    au, av = axes
    u, v = np.asarray(u, dtype=float) * 1000, np.asarray(v, dtype=float) * 1000
    H = np.asarray(H, dtype=float)
    fig, ax = plt.subplots(figsize=(5.6, 4.6))
    du, dv = (u[1] - u[0]) / 2, (v[1] - v[0]) / 2
    im = ax.imshow(np.ma.masked_invalid(H), origin="lower", cmap="viridis", aspect="auto",
                   extent=(u[0] - du, u[-1] + du, v[0] - dv, v[-1] + dv), interpolation="nearest")
    fig.colorbar(im, ax=ax, label="cost H (0 = perfect reproduction)")
    iu, iv = "xyz".index(au), "xyz".index(av)
    for k, p in enumerate(np.asarray(objects, dtype=float).reshape(-1, 3) * 1000, 1):
        ax.plot(p[iu], p[iv], "o", mfc="white", mec="red", ms=13)
        ax.annotate(str(k), (p[iu], p[iv]), ha="center", va="center", fontsize=8, color="red",
                    weight="bold")
    ax.set_xlabel(f"object {au} [mm]")
    ax.set_ylabel(f"object {av} [mm]")
    ax.set_title(f"{task}: optimal cost H over object positions\n"
                 "(blank: no solution, out of reach or joint limits)", fontsize=10)
    save_figure(fig, path)
