"""Kinematics of the imitator: robots from URDF (Pinocchio)."""

from .robot import Robot

__all__ = ["Robot"]
