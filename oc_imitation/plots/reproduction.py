"""``reproduction.png`` of ``oc-imitation reproduce``.

The hands' reproduced and desired paths in three projections, and the dispatched joint angles over
time.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np

from .figures import plt, save_figure

_PLANES = ((0, 1), (0, 2), (1, 2))


class HandPaths(NamedTuple):
    """The hands' reproduced and desired paths of :func:`reproduction_figure`.

    Attributes
    ----------
    end_effectors : list of str
        Model end effector per 3 rows of ``x``.
    x, x_d : array, shape (N, 3E)
        Reproduced and desired hand positions [m].
    w_x : array, shape (3E,) or (N, 3E)
        Controller weights of the rows (a hand with none is drawn without its desired path).
    """

    end_effectors: list[str]
    x: np.ndarray
    x_d: np.ndarray
    w_x: np.ndarray


class JointPaths(NamedTuple):
    """The dispatched joint angles of :func:`reproduction_figure`.

    Attributes
    ----------
    t : array, shape (n_out,)
        Dispatched times [s].
    theta : array, shape (n_out, n)
        Dispatched joint angles [rad].
    joints : list of str
    """

    t: np.ndarray
    theta: np.ndarray
    joints: list[str]


def reproduction_figure(hands: HandPaths, dispatched: JointPaths, title: str,
                        path: str | os.PathLike, approach: int = 0) -> None:
    """Draw the figure to ``path``.

    Parameters
    ----------
    hands : HandPaths
    dispatched : JointPaths
    title : str
    path : path-like
        PNG to write.
    approach : int
        Controller steps of the approach from the start posture, drawn thin and grey so that
        the task's own motion stays readable.
    """
    end_effectors, x, x_d, w_x = hands
    t, theta, joints = dispatched
    fig = plt.figure(figsize=(13, 7.5))
    grid = fig.add_gridspec(2, 3, height_ratios=[1.1, 1])
    colours = plt.cm.tab10(np.arange(max(1, len(end_effectors))))
    for p, (a, b) in enumerate(_PLANES):
        ax = fig.add_subplot(grid[0, p])
        for k, (ee, col) in enumerate(zip(end_effectors, colours)):
            rows = slice(3 * k, 3 * k + 3)
            xs = x[:, rows] * 1000
            ax.plot(xs[:approach + 1, a], xs[:approach + 1, b], color="grey", lw=0.6, ls=":",
                    label="approach" if k == 0 and approach else None)
            ax.plot(xs[approach:, a], xs[approach:, b], color=col, lw=1.8,
                    label=f"{ee} reproduced")
            if np.any(np.atleast_2d(w_x)[:, rows] > 0):
                ds = x_d[approach:, rows] * 1000
                ax.plot(ds[:, a], ds[:, b], color="black", lw=0.8, ls="--",
                        label=f"{ee} desired" if p == 0 else None)
        ax.set_xlabel(f"{'xyz'[a]} [mm]")
        ax.set_ylabel(f"{'xyz'[b]} [mm]")
        task = x[approach:] * 1000  # a square window on the task, not on the approach
        ua, ub = task[:, a::3], task[:, b::3]
        half = 0.6 * max(float(np.ptp(ua)), float(np.ptp(ub)), 20.0)
        ca, cb = 0.5 * (ua.min() + ua.max()), 0.5 * (ub.min() + ub.max())
        ax.set_xlim(ca - half, ca + half)
        ax.set_ylim(cb - half, cb + half)
        ax.set_aspect("equal", adjustable="box")
        ax.set_title(f"{'xyz'[a]}-{'xyz'[b]} projection", fontsize=10)
        if p == 0:
            ax.legend(fontsize=7, loc="best")
    ax = fig.add_subplot(grid[1, :])
    for j, name in enumerate(joints):
        ax.plot(t, theta[:, j], lw=1.2, label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("joint angle [rad]")
    ax.set_title("dispatched joint trajectory (Ruckig, jerk-limited)", fontsize=10)
    ax.legend(fontsize=7, ncol=min(7, max(1, len(joints))), loc="upper right")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    save_figure(fig, path)
