"""Where a robot's hand can go: the distance from a point to the hand's reachable set.

A reproduction can only be judged on a place the robot reaches: a pad beyond the arm's reach
is missed by any controller, whatever the weights. :func:`reach_gap` says by how much a point
is out of reach, by bounded least squares on the hand position alone (scipy's
``least_squares`` within the joint limits, Pinocchio's forward kinematics and Jacobian) from
several starts, since the hand's distance to a point has local minima at the joint limits.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import qmc

from .robot import Robot

#: A point the hand reaches to within this is reached [m] (far below a tracker's accuracy).
REACHED = 1e-6
#: Function evaluations of one least squares (a reachable point converges quadratically in a
#: dozen; one out of reach creeps along the limits of the reachable set).
MAX_EVALUATIONS = 50
#: Starts of the least squares beyond the middle of the joint ranges (a scrambled Halton set).
N_STARTS = 16


def reach_gap(robot: Robot, frame: str, points: np.ndarray, n_starts: int = N_STARTS,
              random_state: int | None = 0) -> np.ndarray:
    """Distance from each point to the nearest position ``frame`` takes within the joint limits.

    Parameters
    ----------
    robot : Robot
    frame : str
        One of ``robot.end_effectors``.
    points : array, shape (P, 3)
        Positions in the robot's base frame [m].
    n_starts : int
        Least-squares starts beyond the middle of the joint ranges, spread over the joint box.
    random_state : int or None
        Seed of the starts' scrambling.

    Returns
    -------
    array, shape (P,)
        [m]; 0 (to :data:`REACHED`) where the hand reaches the point.
    """
    rows = robot.frame_rows(frame)
    # only the joints between the base and the frame move it: the others stay at mid-range
    chain = np.array([robot.joint_index(j) for j in robot.chain_joints(frame)], dtype=int)
    lower, upper = robot.lower[chain], robot.upper[chain]
    box = qmc.Halton(d=len(chain), seed=random_state).random(n_starts)
    starts = np.vstack([robot.middle()[chain], lower + box * (upper - lower)])
    # least_squares wants strictly feasible starts
    inner = 1e-9 * np.maximum(upper - lower, 1.0)
    starts = np.clip(starts, lower + inner, upper - inner)
    posture = robot.middle()

    def hand(q: np.ndarray) -> np.ndarray:
        posture[chain] = q
        return robot.forward(posture)[rows]

    def jacobian(q: np.ndarray) -> np.ndarray:
        posture[chain] = q
        return robot.jacobian(posture)[rows][:, chain]

    out = np.empty(len(points))
    for p, point in enumerate(np.asarray(points, dtype=float).reshape(-1, 3)):
        best = np.inf
        for q0 in starts:
            fit = least_squares(lambda q, y=point: hand(q) - y, q0, jac=jacobian,
                                bounds=(lower, upper), max_nfev=MAX_EVALUATIONS)
            best = min(best, float(np.linalg.norm(fit.fun)))
            if best <= REACHED:
                break
        out[p] = best
    return out
