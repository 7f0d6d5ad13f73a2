r"""Body constraints of the step (Sec. 2.4) as :class:`Limit` s; joint limits as bounds on theta_dot.

A :class:`Limit` gives inequality rows :math:`G \dot\theta \le h` on the step at the current
posture (:meth:`Limit.inequalities`, as mink's ``Limit``); a :class:`BoxLimit` bounds each
joint's step on its own, :math:`\text{lower} \le \dot\theta \le \text{upper}`, which every
QP backend takes as its simple bounds. :class:`JointLimits` is the box limit of the joints'
position and velocity limits.

Over one control step of length dt the step :math:`\dot\theta(t) = \theta(t) - \theta(t-1)`
must keep the joints within their position limits and move no faster than their velocity
limits:

.. math::
    \max(\theta^{lo} - \theta,\; -v\,dt) \le \dot\theta \le \min(\theta^{hi} - \theta,\; v\,dt).

A joint already outside its position limits (a start outside them) would make these bounds
empty and the QP infeasible (the pitfall of pink #206). Such a joint is instead brought back
towards its range as fast as its velocity limit allows: the bounds then force a step of
exactly :math:`\pm v\,dt` towards the range until it is back inside, and the excursion is
reported by :func:`limit_excursion`.
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import numpy as np


class StepBounds(NamedTuple):
    """Bounds on one step, arrays of shape (n,) [rad per step]."""

    lower: np.ndarray
    upper: np.ndarray


class Inequalities(NamedTuple):
    r"""Inequality rows on a step, :math:`G \dot\theta \le h`.

    Attributes
    ----------
    G : array, shape (..., k, n)
    h : array, shape (..., k) [rad per step, for joint rows]
    """

    G: np.ndarray
    h: np.ndarray

    def violated_by(self, theta_dot: np.ndarray, tolerance: float = 1e-12) -> bool:
        """Whether the step theta_dot (n,) breaks one of the rows (of one posture, (k, n))."""
        return bool(len(self.h)) and float((self.G @ theta_dot - self.h).max()) > tolerance


class Limit(abc.ABC):
    """A body constraint of the control step: inequality rows on theta_dot at a posture.

    A subclass implements :meth:`inequalities`; :meth:`advance` takes a step within them.
    """

    @abc.abstractmethod
    def inequalities(self, theta: np.ndarray) -> Inequalities:
        r"""Return the inequality rows at a posture.

        Return the rows :math:`G \dot\theta \le h` at the angles theta(t-1), shape (n,) or
        (batch, n) [rad].
        """

    def advance(self, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
        """Theta + theta_dot, the posture after a step within :meth:`inequalities`."""
        return theta + theta_dot

    def admits(self, theta: np.ndarray, after: np.ndarray) -> bool:
        """Tell whether the posture ``after`` (n,), reached from ``theta`` (n,), keeps the limit.

        The rows are the limit linearised at ``theta``; a limit whose condition is not linear
        in theta checks it here at the posture a step reaches (every posture by default).
        """
        return True


class BoxLimit(Limit):
    """A limit that bounds each joint's step on its own (the QP backends' simple bounds)."""

    @abc.abstractmethod
    def bounds(self, theta: np.ndarray) -> StepBounds:
        """Bounds on theta_dot at the angles theta(t-1), shape (n,) or (batch, n) [rad]."""

    def inequalities(self, theta: np.ndarray) -> Inequalities:
        r"""Return the bounds as inequality rows.

        :meth:`bounds` as rows: :math:`I \dot\theta \le` upper and
        :math:`-I \dot\theta \le -` lower.
        """
        lower, upper = self.bounds(theta)
        n = lower.shape[-1]
        eye = np.eye(n)
        G = np.broadcast_to(np.concatenate([eye, -eye]), lower.shape[:-1] + (2 * n, n))
        return Inequalities(G, np.concatenate([upper, -lower], axis=-1))


class JointLimits(BoxLimit):
    """Position and velocity limits turned into step bounds, prepared once for a control loop.

    Parameters
    ----------
    lower, upper : array, shape (n,)
        Joint position limits [rad].
    velocity_limit : array, shape (n,)
        Joint velocity limits [rad/s]. Infinite, zero or negative means no velocity
        limit: URDF parsers report 0 where a joint's ``<limit velocity>`` is missing, and
        taking that literally would freeze the joint.
    dt : float
        Control period [s].
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray, velocity_limit: np.ndarray,
                 dt: float):
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        v = np.asarray(velocity_limit, dtype=float)
        self.v_dt = np.where(v > 0, v, np.inf) * dt
        self._minus_v_dt = -self.v_dt

    def bounds(self, theta: np.ndarray) -> StepBounds:
        """Bounds on theta_dot at the current angles theta(t-1), shape (n,) or (batch, n) [rad].

        ``lower <= upper`` everywhere, so the bounded QP is always feasible.
        """
        lo = np.maximum(self.lower - theta, self._minus_v_dt)
        hi = np.minimum(self.upper - theta, self.v_dt)
        crossed = lo > hi
        if crossed.any():
            # Outside by more than one step's travel: move back at full speed (v_dt is
            # finite here: with no velocity limit the bounds cannot cross).
            back = np.where(theta > self.upper, self._minus_v_dt, self.v_dt)
            lo = np.where(crossed, back, lo)
            hi = np.where(crossed, back, hi)
        return StepBounds(lo, hi)

    def advance(self, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
        """Theta + theta_dot for a step within :meth:`bounds`, without its last rounding.

        A step bounded by ``upper - theta`` lands on the limit only up to rounding (4e-16
        past it); the sum is clipped to the limits, widened to include ``theta`` so that a
        joint being brought back from outside is not moved. Shapes (n,) or (batch, n) [rad].
        """
        return np.clip(theta + theta_dot, np.minimum(self.lower, theta),
                       np.maximum(self.upper, theta))


def step_bounds(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                velocity_limit: np.ndarray, dt: float) -> StepBounds:
    """Bounds on theta_dot for one step; :class:`JointLimits` for a whole loop.

    Parameters as in :class:`JointLimits` and :meth:`JointLimits.bounds`.
    """
    return JointLimits(lower, upper, velocity_limit, dt).bounds(np.asarray(theta, dtype=float))


def limit_excursion(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Largest distance past a position limit, 0.0 when every angle is within its limits.

    Parameters
    ----------
    theta : array, shape (..., n)
        Joint angles [rad].
    lower, upper : array, shape (n,)
        Joint position limits [rad].
    """
    theta = np.asarray(theta, dtype=float)
    if theta.size == 0:
        return 0.0
    return float(limit_excursions(theta.reshape(1, -1, theta.shape[-1]), lower, upper)[0])


def limit_excursions(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """:func:`limit_excursion` of each of B trajectories ``theta`` (B, N, n), shape (B,)."""
    theta = np.asarray(theta, dtype=float)
    if theta.size == 0:
        return np.zeros(len(theta))
    return np.maximum(np.maximum(lower - theta, theta - upper), 0.0).max(axis=(1, 2))
