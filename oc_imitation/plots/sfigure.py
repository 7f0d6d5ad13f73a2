"""The S figure of Figs. 1-2: what to imitate, and how, drawn with planar arms.

Left panel (Fig. 1): the demonstrator draws the S twice, from two starting configurations
(elbow up, elbow down): its arm at a few instants (thin, darkening with time) and the hand
path (thick). The hand path is the same, the joint trajectories are not.

Right panels (Fig. 2): the imitator (other link lengths) reproduces the task with the
demonstration's joint trajectories and hand path as targets, weighted three ways: only the
joints (W_x = 0), only the hand path (W_theta -> 0), and the weights learnt from the
demonstrations (Eq. 5). Satisfying the joints draws a distorted S with the imitator's other
body; following the hand draws the S; the learnt weights side with the hand, which is what
the demonstrations say matters.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .figures import plt, save_figure

#: Instants at which the arm is drawn, as fractions of the motion.
INSTANTS = (0.0, 0.25, 0.5, 0.75, 1.0)


def _arm(ax: Any, chain: np.ndarray, fractions: Any = INSTANTS, colour: str = "tab:blue") -> None:
    """Draw the arm base-elbow-hand at a few instants; ``chain`` array, shape (N, 2 frames, 2) [m]."""
    for f in fractions:
        k = int(round(f * (len(chain) - 1)))
        pts = np.vstack([[0.0, 0.0], chain[k]]) * 1000
        ax.plot(pts[:, 0], pts[:, 1], "-o", color=colour, lw=1.0, ms=3,
                alpha=0.25 + 0.75 * f)


def sfigure_figure(demonstrations: list[np.ndarray], reproductions: dict,
                   target: np.ndarray, path: str | os.PathLike) -> None:
    """Figs. 1-2: the demonstrator's two branches and the imitator under three weightings.

    Parameters
    ----------
    demonstrations : list of array, shape (N_k, 2, 2)
        Per demonstration shown, elbow and hand positions (x, y) [m] over time.
    reproductions : dict of str to array, shape (N, 2, 2)
        Label (e.g. ``"joints only (W_x = 0)"``) -> the imitator's elbow and hand over time.
    target : array, shape (N, 2)
        The hand path the imitator is given [m] (dashed in every panel).
    """
    n = 1 + len(reproductions)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.9), sharex=True, sharey=True)
    colours = ["tab:blue", "tab:orange"]
    ax = axes[0]
    for k, chain in enumerate(demonstrations):
        col = colours[k % 2]
        _arm(ax, chain, colour=col)
        ax.plot(chain[:, 1, 0] * 1000, chain[:, 1, 1] * 1000, color=col, lw=2.5,
                label=f"demonstration {k + 1}")
    ax.set_title("Fig. 1: demonstrator, two starts", fontsize=10)
    ax.legend(fontsize=7, loc="lower left")
    for ax, (label, chain) in zip(axes[1:], reproductions.items()):
        _arm(ax, chain, colour="tab:green")
        ax.plot(target[:, 0] * 1000, target[:, 1] * 1000, color="black", lw=0.8, ls="--",
                label="demonstrated hand path")
        ax.plot(chain[:, 1, 0] * 1000, chain[:, 1, 1] * 1000, color="tab:green", lw=2.5,
                label="imitator's hand")
        ax.set_title(f"Fig. 2: {label}", fontsize=10)
        ax.legend(fontsize=7, loc="lower left")
    for ax in axes:
        ax.plot(0, 0, "ks", ms=6)
        ax.set_xlabel("x [mm]")
        ax.set_aspect("equal", adjustable="box")
    axes[0].set_ylabel("y [mm]")
    fig.suptitle("sfigure: what to imitate (Fig. 1) and how (Fig. 2); arm drawn at "
                 "0, 1/4, 1/2, 3/4, 1 of the motion (darker = later)", fontsize=10)
    save_figure(fig, path)
