"""The command line run two ways: in this process through :func:`oc_imitation.cli.main` (fast),
and as the installed ``oc-imitation`` console script in a fresh process (the entry point, the
exit status the shell sees, and a process that shares no state with the suite)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path
from typing import NamedTuple

from oc_imitation.cli import main


class Ran(NamedTuple):
    """What one command did: its exit code and everything written to fds 1 and 2."""

    returncode: int
    stdout: str
    stderr: str


def in_process(capfd, *argv: str) -> Ran:
    """``oc-imitation ARGV`` through ``cli.main``; ``capfd`` (pytest's fixture) captures the file
    descriptors, so output of native libraries counts as output too. What was captured before
    the call is dropped."""
    capfd.readouterr()
    code = main(list(argv))
    out, err = capfd.readouterr()
    return Ran(code, out, err)


def console_script() -> Path:
    """The installed ``oc-imitation`` executable (``[project.scripts]`` in pyproject.toml)."""
    name = "oc-imitation.exe" if os.name == "nt" else "oc-imitation"
    here = Path(sysconfig.get_path("scripts")) / name
    found = here if here.is_file() else shutil.which("oc-imitation")
    assert found, f"no {name} console script beside {sys.executable} or on PATH: is the package installed?"
    return Path(found)


def console(*argv: str, cwd: Path | None = None, timeout: float = 300,
            text: bool = True) -> subprocess.CompletedProcess:
    """``oc-imitation ARGV`` as the installed console script in a new process."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([str(console_script()), *argv], cwd=cwd, env=env, capture_output=True,
                          text=text, timeout=timeout)
