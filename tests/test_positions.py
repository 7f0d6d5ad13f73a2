"""pick_positions: 4 feasible positions from a cost map, two deep inside, two on the edge."""

from __future__ import annotations

import numpy as np

from oc_imitation.sweeps.cost_map import CostMap
from oc_imitation.tasks.positions import pick_positions


def _disc_map(n: int = 21, radius: float = 7.0) -> CostMap:
    u = np.linspace(-0.1, 0.1, n)
    v = np.linspace(-0.2, 0.0, n)
    ii, jj = np.mgrid[0:n, 0:n]
    r = np.hypot(ii - 12, jj - 6)  # a disc off the grid's centre
    H = np.where(r <= radius, 0.01 * r / radius, np.nan)
    return CostMap(("x", "y"), u, v, H, np.zeros_like(H))


def test_positions_feasible_two_central_two_on_edge():
    cm = _disc_map()
    pos = pick_positions(cm, [0.0, 0.0, -0.03])
    assert pos.shape == (4, 3) and np.all(pos[:, 2] == -0.03)
    cells = [(np.argmin(abs(cm.v - p[1])), np.argmin(abs(cm.u - p[0]))) for p in pos]
    r = np.array([np.hypot(i - 12, j - 6) for i, j in cells])
    assert all(np.isfinite(cm.H[c]) for c in cells)
    assert r[0] == 0 and 1 <= r[1] <= 4.5  # the centre, then a cell at least half as deep
    assert np.all(r[2:] > 6)  # on the disc's rim
    assert len(set(cells)) == 4
    # the two rim cells are far apart (not neighbours)
    assert np.hypot(*np.subtract(cells[2], cells[3])) > 7


def test_no_feasible_cell_gives_the_nominal_position():
    cm = _disc_map()
    cm = cm._replace(H=np.full_like(cm.H, np.nan))
    np.testing.assert_array_equal(pick_positions(cm, [0.1, 0.2, 0.3]), np.tile([0.1, 0.2, 0.3], (4, 1)))
