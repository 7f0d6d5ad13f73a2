"""Jerk-limited smoothing of reproduced trajectories with Ruckig, before dispatch."""

from .ruckig_smooth import Smoothed, smooth

__all__ = ["Smoothed", "smooth"]
