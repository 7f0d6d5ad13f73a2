"""Where to show the reproductions: 4 object positions picked from the computed cost map.

The paper reproduces each task at 4 object positions over the feasible area of its cost map,
two near its centre and two near its edge (Figs. 13-14, 18-19, 20-21, 24-25), to show that H
grows towards the edge of the workspace. :func:`pick_positions` makes that choice from the
map itself, so the positions are feasible by construction whatever the robot and the task:

1. the centre: the feasible cell farthest from any infeasible or off-grid cell (Euclidean
   distance transform of the feasible mask, in cells; ties go to the lowest H);
2. a second central cell: among cells at least half as deep as the centre, the one farthest
   from position 1;
3. an edge cell (a feasible cell next to an infeasible or off-grid one) farthest from the
   centre;
4. the edge cell farthest from positions 1-3 (the largest smallest distance).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.ndimage import distance_transform_edt

from ..demonstrations.dataset import AXES
from ..sweeps.cost_map import CostMap


def pick_positions(cmap: CostMap, nominal: Any) -> np.ndarray:
    """Four feasible object positions from a cost map, centre, centre, edge, edge.

    Parameters
    ----------
    cmap : CostMap
        The computed map (NaN H where infeasible).
    nominal : array, shape (3,)
        The object's nominal position [m]; the coordinate off the grid's axes is kept.

    Returns
    -------
    array, shape (4, 3)
        Object positions [m]; fewer distinct cells are repeated when the feasible area has
        fewer than 4 cells. With no feasible cell at all, the nominal position 4 times.
    """
    feasible = np.isfinite(cmap.H)
    out = np.tile(np.asarray(nominal, dtype=float), (4, 1))
    if not feasible.any():
        return out
    depth = distance_transform_edt(np.pad(feasible, 1))[1:-1, 1:-1]
    cells = np.argwhere(feasible)  # (i_v, j_u) pairs
    d = depth[feasible]
    H = cmap.H[feasible]
    first = np.lexsort((H, -d))[0]
    chosen = [first]

    def farthest(candidates: np.ndarray) -> int:
        gaps = np.linalg.norm(cells[candidates, None, :] - cells[None, chosen, :], axis=2)
        return int(candidates[np.argmax(gaps.min(axis=1))])

    deep = np.flatnonzero(d >= 0.5 * d[first])
    chosen.append(farthest(deep) if len(deep) > 1 else first)
    edge = np.flatnonzero(d <= 1.0)
    edge = edge if len(edge) else np.arange(len(cells))
    gaps = np.linalg.norm(cells[edge] - cells[first], axis=1)
    chosen.append(int(edge[np.argmax(gaps)]))
    chosen.append(farthest(edge))
    iu, iv = AXES.index(cmap.axes[0]), AXES.index(cmap.axes[1])
    for k, c in enumerate(chosen):
        out[k, iu] = cmap.u[cells[c, 1]]
        out[k, iv] = cmap.v[cells[c, 0]]
    return out
