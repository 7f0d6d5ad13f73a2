"""``oc-imitation run`` as a sequence of steps: the robot's URDF is read once per run."""

from __future__ import annotations

import collections
import json
from pathlib import Path

import pinocchio as pin

from oc_imitation import cli
from oc_imitation.resources import problems_dir


def test_run_parses_the_task_urdf_once(tmp_path, monkeypatch, lasa_dir, capsys):
    """The config check, the simulation, the reproductions and the S figure's own step all use
    the robot the config was validated against (it used to be parsed 5 times here)."""
    config = tmp_path / "small.toml"
    text = (problems_dir() / "sfigure.toml").read_text()
    small = {"n = [21, 21]": "n = [3, 3]", "n_demos = 5": "n_demos = 3", "n_samples = 100": "n_samples = 40"}
    for big, smaller in small.items():
        assert big in text
        text = text.replace(big, smaller)
    config.write_text(text)
    parsed: collections.Counter = collections.Counter()
    build = pin.buildModelFromUrdf

    def counting(path, *args, **kwargs):
        parsed[Path(path).name] += 1
        return build(path, *args, **kwargs)

    monkeypatch.setattr(pin, "buildModelFromUrdf", counting)
    out = tmp_path / "out"
    assert cli.main(["run", str(config), "--out", str(out)]) == 0
    assert parsed["planar2_imitator.urdf"] == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["task"] == "sfigure" and set(summary["sfigure_hand_rmse"]) == {
        "joints", "hand", "learnt"}
    assert (out / "sfigure.png").stat().st_size > 10_000
