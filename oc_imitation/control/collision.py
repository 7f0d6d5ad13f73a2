r"""Collision avoidance as a :class:`~.limits.Limit` of the step (Sec. 2.4): a velocity damper.

Every pair of :class:`~oc_imitation.kinematics.collision.CollisionModel` closer than the
influence distance :math:`d_i` gives one inequality row on the step: its distance d may
shrink only as fast as the damper of Faverjon and Tournassoud allows,

.. math::
    \dot d \ge -\xi\,\frac{d - d_s}{d_i - d_s},

with :math:`d_s` the safety margin (as mink's ``CollisionAvoidanceLimit`` and pink's
barriers). theta_dot is the step of one control period dt, so with
:math:`\xi = \gamma\,(d_i - d_s)/dt` the row reads
:math:`-\nabla d^T \dot\theta \le \gamma\,(d - d_s)`: one step closes at most the fraction
:math:`\gamma` of the gap to the margin, and a pair inside the margin is pushed out. Pairs
farther than :math:`d_i` give no row.

The rows are added to the step problem of Eq. 12 (:func:`step_within_rows`): a step of
Eq. 13 (or of the bounded QP) that satisfies every row is the optimum with the rows too (the
problem is strictly convex), so it is kept as it is; only a step that violates a row is
replaced by the QP with the rows, solved by the reproduction's backend
(:meth:`.backends.StepSolver.solve`).

Only the pairs that can be within :math:`d_i` are measured: coal computes the distance of a
pair only when the bounding spheres of its objects are closer than :math:`d_i`
(:meth:`~oc_imitation.kinematics.collision.CollisionModel.near`), which gives the same rows as
measuring every pair.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..exceptions import SolverError
from ..kinematics.collision import CollisionModel
from .backends import StepSolver
from .limits import Inequalities, Limit, StepBounds


@dataclass(frozen=True)
class CollisionSettings:
    """The damper of :mod:`.collision`.

    Attributes
    ----------
    margin : float
        Safety margin d_s [m]: the distance the damper keeps every pair at.
    influence : float
        Influence distance d_i [m] (> margin): pairs farther apart give no row. It must exceed
        what one control step can close (an arm at its velocity limits moves a hand 0.1-0.15 m
        in one step of the paper's 15 Hz), else a pair could cross it and the margin at once.
    gain : float
        gamma in (0, 1]: the fraction of the gap to the margin one step may close.
    """

    margin: float = 0.01
    influence: float = 0.15
    gain: float = 0.5


class CollisionLimit(Limit):
    """The velocity damper of every close pair as inequality rows on theta_dot.

    Parameters
    ----------
    collision : CollisionModel
        The robot's pairs (self and environment).
    settings : CollisionSettings
    """

    def __init__(self, collision: CollisionModel, settings: CollisionSettings = CollisionSettings()):
        if not 0 <= settings.margin < settings.influence or not 0 < settings.gain <= 1:
            raise ValueError("collision settings need 0 <= margin < influence and 0 < gain <= 1")
        self.collision = collision
        self.settings = settings

    def inequalities(self, theta: np.ndarray) -> Inequalities:
        r"""Return the rows :math:`-\nabla d^T \dot\theta \le \gamma (d - d_s)` of the close pairs.

        Parameters
        ----------
        theta : array, shape (n,) or (B, n)
            Angles theta(t-1) [rad].

        Returns
        -------
        Inequalities
            G (k, n) [m/rad] and h (k,) [m] for one posture; with a batch axis each posture's
            rows padded with zero rows (0 <= 0) to the largest k.
        """
        theta = np.asarray(theta, dtype=float)
        if theta.ndim == 1:
            return self._rows(theta)
        rows = [self._rows(row) for row in theta]
        k = max((len(r.h) for r in rows), default=0)
        G = np.zeros((len(rows), k, theta.shape[-1]))
        h = np.zeros((len(rows), k))
        for b, r in enumerate(rows):
            G[b, :len(r.h)], h[b, :len(r.h)] = r.G, r.h
        return Inequalities(G, h)

    def admits(self, theta: np.ndarray, after: np.ndarray) -> bool:
        """Tell whether no pair is deeper at ``after`` than the deeper of 0 and its depth at ``theta``.

        The damper's rows bound the distances to first order; a large step of a turning link
        can still close more than they predict, so the loop checks the true distances of the
        posture it reaches and shortens a step that would enter an obstacle. Both postures'
        pairs are those :meth:`inequalities` measured or the next step's rows will read
        (:meth:`~oc_imitation.kinematics.collision.CollisionModel.near` remembers them).
        """
        influence = self.settings.influence
        before = self.collision.near(theta, influence).distance
        now = self.collision.near(after, influence).distance
        floor = min(0.0, float(before.min())) if len(before) else 0.0
        return not len(now) or float(now.min()) >= floor

    def _rows(self, theta: np.ndarray) -> Inequalities:
        s = self.settings
        pairs = self.collision.near(theta, s.influence)
        return Inequalities(-pairs.jacobian, s.gain * (pairs.distance - s.margin))


def step_within_rows(solver: StepSolver, J: np.ndarray, c: np.ndarray, d: np.ndarray,
                     W_theta: np.ndarray, W_x: np.ndarray, bounds: StepBounds | None,
                     rows: Inequalities) -> np.ndarray:
    r"""Eq. 12's step subject to rows :math:`G \dot\theta \le h` and the joint bounds.

    Solved by the reproduction's own backend (:meth:`.backends.StepSolver.solve` with
    ``rows``: its step without the rows when that satisfies them, else the QP with the rows
    and the Tikhonov term :data:`.backends.ROW_DAMPING`; ``closed-form`` hands that QP to
    DAQP). Rows that no step within the bounds can satisfy (a pair deep inside its margin)
    are relaxed to :math:`G \dot\theta \le \max(h, 0)`, which the step 0 satisfies: the
    pair is then held, not pushed out.

    Parameters
    ----------
    solver : StepSolver
        The reproduction's solver.
    J, c, d, W_theta, W_x
        As in :func:`.lagrange.quadratic_form`.
    bounds : StepBounds or None
        Joint bounds on theta_dot [rad per step].
    rows : Inequalities
        G (k, n), h (k,).

    Returns
    -------
    array, shape (n,)
        The step [rad per step].

    Raises
    ------
    SolverError
        The backend found no step even with the relaxed rows.
    """
    lower, upper = (None, None) if bounds is None else bounds
    try:
        return solver.solve(J, c, d, W_theta, W_x, lower, upper, rows).theta_dot
    except SolverError:
        relaxed = Inequalities(rows.G, np.maximum(rows.h, 0.0))
        return solver.solve(J, c, d, W_theta, W_x, lower, upper, relaxed).theta_dot
