"""Jerk-limited smoothing of reproduced trajectories with Ruckig, before dispatch."""
