"""Jerk-limited smoothing of reproduced trajectories with Ruckig, before dispatch."""

from .ruckig_smooth import Rates, Smoothed, Timing, smooth, smooth_timed

__all__ = ["Rates", "Smoothed", "Timing", "smooth", "smooth_timed"]
