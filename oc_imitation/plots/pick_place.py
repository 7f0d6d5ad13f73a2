"""The pick-and-place comparison: ``pick_place.png``.

Left: the table seen from above (x-y), for the first placements of the two pads, the hand's
reproduced path with time-varying weights W(t) (solid, one colour a placement) and with the
constant weights of Eq. 5 (grey, dashed), the pads (square: where the cube is picked, triangle: where it is put) and the
hand at the grasp and release instants (dots). Right: every placement's grasp and release
error for both, with the 10 mm the task asks for.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ..metric.schedule import WeightMode
from .figures import plt, save_figure

#: Placements drawn on the left panel.
SHOWN = 3
_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")


class PadTrial(NamedTuple):
    """One reproduction of the comparison, as drawn.

    Attributes
    ----------
    weights : WeightMode
        W(t) or the constant weights of Eq. 5.
    places : dict of str to array, shape (3,)
        Where each pad was put [m].
    x : array, shape (N, m)
        The reproduced stacked hand paths [m], the acting end effector's first.
    grasp, release : int
        Samples of the demonstrated grasp and release instants.
    grasp_error_mm, release_error_mm : float
        The hand to the picked-from (put-on) pad's new place there [mm].
    feasible : bool
        Whether the reproduction has a solution (drawn as a cross when not).
    """

    weights: WeightMode
    places: dict[str, np.ndarray]
    x: np.ndarray
    grasp: int
    release: int
    grasp_error_mm: float
    release_error_mm: float
    feasible: bool


def pick_place_figure(task: str, placements: Sequence[PadTrial], ee_row: str,
                      pads: Sequence[str], path: str | os.PathLike) -> None:
    """Draw the comparison of :func:`~oc_imitation.tasks.pick_place.compare_weights`.

    Parameters
    ----------
    task : str
        Named in the title.
    placements : sequence of PadTrial
        Every new placement reproduced in each weights mode.
    ee_row : str
        The acting end effector (its rows are the first three of ``x``).
    pads : sequence of str
        The two objects' names, picked-from first.
    path : path-like
        PNG to write.
    """
    fig, (ax, ax_e) = plt.subplots(1, 2, figsize=(11.0, 4.6), gridspec_kw={"width_ratios": [1.1, 1]})
    places = list(dict.fromkeys(str(r.places) for r in placements))
    for run in placements:
        k = places.index(str(run.places))
        if k >= SHOWN:
            continue
        solid = run.weights.over_time
        # the constant weights' paths in grey: with the absolute description chosen they
        # are one and the same path wherever the pads are
        c = _COLOURS[k % len(_COLOURS)] if solid else "0.4"
        x = 1e3 * run.x[:, :3]
        ax.plot(x[:, 0], x[:, 1], color=c, lw=1.8 if solid else 1.2, ls="-" if solid else "--")
        for i in (run.grasp, run.release):
            ax.plot(x[i, 0], x[i, 1], "o", color=c, ms=4, mfc=c if solid else "white")
        if solid:
            a, b = (1e3 * np.asarray(run.places[p]) for p in pads)
            ax.plot(a[0], a[1], "s", ms=11, mfc="none", mec=c, mew=2)
            ax.plot(b[0], b[1], "^", ms=11, mfc="none", mec=c, mew=2)
    ax.plot([], [], "k-", lw=1.8, label="time-varying W(t)")
    ax.plot([], [], "--", color="0.4", lw=1.2, label="constant (Eq. 5)")
    ax.plot([], [], "ks", mfc="none", label=f"{pads[0]} (grasp)")
    ax.plot([], [], "k^", mfc="none", label=f"{pads[1]} (release)")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"{ee_row} on the table, {min(SHOWN, len(places))} new placements", fontsize=9)

    modes = list(dict.fromkeys(r.weights for r in placements))
    for m, mode in enumerate(modes):
        mine = [r for r in placements if r.weights == mode]
        feasible = np.array([r.feasible for r in mine])
        for j, errors in enumerate(([r.grasp_error_mm for r in mine],
                                    [r.release_error_mm for r in mine])):
            pos = j * (len(modes) + 1) + m
            values = np.array(errors)
            jitter = np.linspace(-0.2, 0.2, len(values))
            ax_e.scatter(pos + jitter[feasible], values[feasible], color=f"C{m}", s=18,
                         label=mode.value if j == 0 else None)
            ax_e.scatter(pos + jitter[~feasible], values[~feasible], color=f"C{m}", s=18,
                         marker="x", label=f"{mode.value}, infeasible" if j == 0 and (~feasible).any() else None)
            ax_e.hlines(np.median(values), pos - 0.3, pos + 0.3, color=f"C{m}", lw=2)
    ax_e.axhline(10.0, color="gray", ls=":", lw=1, label="10 mm")
    ax_e.set_xticks([0.5 * (len(modes) - 1), len(modes) + 1 + 0.5 * (len(modes) - 1)],
                    ["at the grasp", "at the release"])
    ax_e.set_ylabel("hand to the pad's new place [mm] (bar: median)")
    ax_e.set_ylim(bottom=0)
    ax_e.legend(fontsize=7)
    ax_e.set_title(f"{len(places)} placements, both pads moved independently", fontsize=9)
    fig.suptitle(f"{task}: time-varying against constant weights")
    save_figure(fig, path)
