"""Demonstrations: in-memory sets, demo folders on disk, the LASA handwriting data."""

from .dataset import GROUPS, Demonstration, DemonstrationSet, Signal

__all__ = ["GROUPS", "Demonstration", "DemonstrationSet", "Signal"]
