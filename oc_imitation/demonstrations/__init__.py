"""Demonstrations: in-memory sets, demo folders on disk, the LASA handwriting data."""

from .dataset import GROUPS, Demonstration, DemonstrationSet, Signal
from .io import load_demo_csv, load_demo_folder, save_demo_folder
from .lasa import lasa_names, load_lasa
from .sensors import read_signals_toml

__all__ = ["GROUPS", "Demonstration", "DemonstrationSet", "Signal", "lasa_names",
           "load_demo_csv", "load_demo_folder", "load_lasa", "read_signals_toml",
           "save_demo_folder"]
