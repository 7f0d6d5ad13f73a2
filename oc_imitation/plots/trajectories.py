"""Reproductions at the 4 object positions and the hand speed (Figs. 14, 19, 21, 25).

Left panel, as in the paper: for each position k = 1..4, the demonstrated hand path in the
object's frame transported to the object's new position (thin grey line), the reproduced path
(thick, colour k, numbered k at its start) and the object (a square). Only the task's *acting*
hands are drawn: those whose reproduced path, after the approach, moves by more than
:data:`ACTING_EXTENT` at some position (the stirring or hammering right hand; both hands
grasping the ball). A hand that only holds something still (the left hand on the pan's handle)
would pile the tracker's noise on the plot without showing anything. The reproduced path
decides, not the demonstrated one: the tracker's 10 mm noise a sample makes a still hand's
demonstrated path span ~60 mm (the fondue's left hand: 60 mm measured, 4.5-8.5 mm reproduced).

The plane is the cost map's grid plane (the table x-y; x-z for the ball in front of the
torso) unless the gesture moves mostly out of it, as the hammer's slam does along z: then the
grid's first axis against the out-of-plane one (x-z).

Right panel: the amplitude of the acting hands' velocity over time (|dx/dt|, mm/s).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ..demonstrations.dataset import AXES
from .figures import plt, save_figure

#: Colour of the transported demonstration.
DEMO_GREY = "0.6"

#: Extent (largest ptp over the axes) of a reproduced hand path above which the hand acts [m].
ACTING_EXTENT = 0.01


def acting_hands(paths: dict[str, list[np.ndarray]]) -> list[str]:
    """Return the hands whose reproduced paths move by more than :data:`ACTING_EXTENT`.

    The paths are arrays (n, 3) [m], one per position; a hand is acting if it moves in at least
    one of them (all hands are if none does).
    """
    moving = [ee for ee, ps in paths.items()
              if max((np.ptp(p, axis=0).max() for p in ps if len(p)), default=0.0) > ACTING_EXTENT]
    return moving or list(paths)


def plot_plane(grid_axes: tuple[str, str], paths: list[np.ndarray]) -> tuple[int, int]:
    """Return the indices (u, v) of the plotted axes.

    The grid plane, or its first axis against the out-of-plane axis when the paths (arrays (n, 3))
    extend further out of the plane.
    """
    iu, iv = AXES.index(grid_axes[0]), AXES.index(grid_axes[1])
    off = ({0, 1, 2} - {iu, iv}).pop()
    extent = np.max([np.ptp(p, axis=0) for p in paths], axis=0)
    return (iu, off) if extent[off] > max(extent[iu], extent[iv]) else (iu, iv)


class DemonstratedPaths(NamedTuple):
    """One demonstration's hand paths, drawn under the reproductions.

    Attributes
    ----------
    paths : dict of str to array, shape (n_samples, 3)
        One demonstration's hand path per end effector [m], relative to the task's object
        where ``relative[ee]`` is true (then transported to each position), else absolute.
    relative : dict of str to bool, optional
        Whether ``paths[ee]`` is in the object's frame (default: all are).
    """

    paths: dict[str, np.ndarray]
    relative: dict[str, bool] | None = None


def trajectories_figure(task: str, grid_axes: tuple[str, str], objects: ArrayLike,
                        reproduced: Sequence[np.ndarray], demonstrated_paths: DemonstratedPaths,
                        path: str | os.PathLike, rate_hz: float, approach: float = 0.0) -> None:
    """Reproduced hand paths at the 4 positions over the transported demonstration, and speed.

    Parameters
    ----------
    task : str
        Named in the title.
    grid_axes : tuple of str
        The cost map's two moved coordinates, e.g. ``("x", "y")``: the plotted plane.
    objects : array-like, shape (k, 3)
        The object at each reproduction [m].
    reproduced : sequence of array, shape (N, m)
        Per position, the reproduced stacked hand paths [m] (3 rows per end effector, in the
        order of ``demonstrated_paths.paths``).
    demonstrated_paths : DemonstratedPaths
        The demonstration's hand paths (in the order of the rows of ``reproduced``).
    path : path-like
        PNG to write.
    rate_hz : float
        Reproduction rate, for the time axis and the speed.
    approach : float
        Leading fraction of each reproduction left out (the approach from theta_d(0)).
    """
    demonstrated, relative = demonstrated_paths
    ees = list(demonstrated)
    relative = {ee: True for ee in ees} if relative is None else relative
    skip = int(np.ceil(approach * len(reproduced[0]))) if len(reproduced) else 0
    at = np.asarray(objects, dtype=float).reshape(-1, 3)
    hand = {ee: [x[skip:, 3 * ees.index(ee):3 * ees.index(ee) + 3] for x in reproduced]
            for ee in ees}
    acting = acting_hands(hand)
    iu, iv = plot_plane(grid_axes, [demonstrated[ee] for ee in acting])
    fig, (ax, ax_speed) = plt.subplots(1, 2, figsize=(11.5, 4.8),
                                       gridspec_kw={"width_ratios": [1.25, 1]})
    colours = plt.cm.tab10(np.arange(len(reproduced)))
    styles = ["-", "--", ":"]
    for r, (obj, col) in enumerate(zip(at, colours), 1):
        ax.plot(obj[iu] * 1000, obj[iv] * 1000, "s", color=col, mfc="none", ms=9, mew=1.5)
        for h, ee in enumerate(acting):
            demo = (demonstrated[ee] + (obj if relative[ee] else 0.0)) * 1000
            # Grey under the reproductions: the tracker's noise makes it a scribble that black
            # drawn on top hid the reproduced paths in.
            ax.plot(demo[:, iu], demo[:, iv], color=DEMO_GREY, lw=0.6, zorder=1)
            x = hand[ee][r - 1] * 1000
            ax.plot(x[:, iu], x[:, iv], color=col, lw=2.4, ls=styles[h % 3], alpha=0.9, zorder=3)
            ax.annotate(str(r), x[0, [iu, iv]], xytext=(-10, 6), textcoords="offset points",
                        color=col, weight="bold", fontsize=11)
    handles = [plt.Line2D([], [], color=DEMO_GREY, lw=0.6),
               plt.Line2D([], [], color="gray", lw=2.4),
               plt.Line2D([], [], color="gray", marker="s", mfc="none", ls="none")]
    labels = ["demonstrated (moved with the object)", "reproduced", "object at position k"]
    if len(acting) > 1:
        handles += [plt.Line2D([], [], color="gray", lw=2, ls=styles[h % 3])
                    for h in range(len(acting))]
        labels += [f"{ee.replace('_', ' ')}" for ee in acting]
    ax.legend(handles, labels, fontsize=7, loc="best")
    ax.set_xlabel(f"{AXES[iu]} [mm]")
    ax.set_ylabel(f"{AXES[iv]} [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{', '.join(a.replace('_', ' ') for a in acting)} path at positions 1-4 "
                 f"({AXES[iu]}-{AXES[iv]} plane)", fontsize=10)
    for r, col in enumerate(colours, 1):
        for h, ee in enumerate(acting):
            x = hand[ee][r - 1]
            speed = np.linalg.norm(np.diff(x, axis=0), axis=1) * rate_hz * 1000
            ax_speed.plot((skip + np.arange(1, len(x))) / rate_hz, speed, color=col,
                          ls=styles[h % 3], label=f"position {r}" if h == 0 else None)
    ax_speed.set_xlabel("time [s]")
    ax_speed.set_ylabel("hand speed |dx/dt| [mm/s]")
    ax_speed.set_title("amplitude of the hand's velocity", fontsize=10)
    ax_speed.legend(fontsize=7)
    fig.suptitle(f"{task}: reproductions with the object moved (Figs. 14, 19, 21, 25)")
    save_figure(fig, path)
