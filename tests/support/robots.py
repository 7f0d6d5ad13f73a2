"""The robots of the ``example-robot-data`` package (the test extra), which no one here wrote."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import pytest

PANDA = "panda_description/urdf/panda.urdf"
BAXTER = "baxter_description/urdf/baxter.urdf"


def erd(relative: str) -> Path:
    """A URDF of ``example-robot-data`` by its path below the package's ``robots`` folder; the
    calling test is skipped, with the reason, where the package is not installed."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed (pip install -e '.[test]')")
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))) / relative
