"""An output folder is one run's complete set: staged beside it and swapped in whole, ended
by SIGINT or SIGTERM with one line (exit 130 or 143), every output of a run carrying the run
id of its inputs and settings; ``trajectory.csv`` is RFC 4180 CSV.

The signals are sent at several moments of ``reproduce`` and ``run`` (when the staged folder
first holds a given file); the folder is then compared with the complete set of the run
before, byte for byte.
"""

from __future__ import annotations

import csv
import errno
import io
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from oc_imitation.cli import main
from oc_imitation.demonstrations import save_demo_folder
from oc_imitation.fileio import TEMP_MARK
from oc_imitation.imitate.dispatch import OUTPUTS, trajectory_csv
from oc_imitation.model import TaskModel
from oc_imitation.modelfields import MAX_TEXT
from oc_imitation.modelfile import read_model_file, write_model_file
from oc_imitation.smoothing import smooth
from tests.support.cli import console_script
from tests.support.synthetic_demos import synthetic_set
from tests.test_faults import one_error_line, small_config


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _staged(parent: Path, name: str) -> bool:
    """Whether a staging folder beside the output folder holds ``name`` yet."""
    try:
        return any((p / name).exists() for p in parent.iterdir()
                   if p.is_dir() and p.name.endswith(TEMP_MARK))
    except FileNotFoundError:
        return False


def _stopped(argv: list[str], parent: Path, staged: str, sig: int) -> subprocess.CompletedProcess:
    """``oc-imitation ARGV`` in a process of its own, sent ``sig`` once a staging folder in
    ``parent`` holds ``staged``."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([str(console_script()), *argv], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 300
    while proc.poll() is None and not _staged(parent, staged) and time.monotonic() < end:
        time.sleep(0.01)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(argv, proc.returncode, out, err)


@pytest.fixture(scope="module")
def model(task_run) -> Path:
    return task_run("fondue")[0] / "model.npz"


def test_reproduce_stopped_at_any_moment_leaves_the_earlier_set(model, tmp_path):
    out = tmp_path / "out"
    argv = ["reproduce", str(model), "--robot", "hoap2", "--out", str(out)]
    assert main(argv) == 0
    before = _files(out)
    assert sorted(before) == sorted(OUTPUTS)
    first_id = json.loads(before["reproduction.json"])["run_id"]
    other = [*argv, "--rate-hz", "250"]  # another run: another id, other files
    for staged, sig, code in (("trajectory.csv", signal.SIGINT, 130),
                              ("reproduction.json", signal.SIGTERM, 143),
                              ("reproduction.png", signal.SIGINT, 130)):
        ended = _stopped(other, tmp_path, staged, sig)
        assert ended.returncode == code, ended.stderr
        assert len(ended.stderr.strip().splitlines()) == 1 and "Traceback" not in ended.stderr
        assert "stopped by SIG" in ended.stderr
        assert _files(out) == before  # the earlier complete set, untouched
        assert not [p for p in tmp_path.iterdir() if p.name.endswith(TEMP_MARK)]
    assert main(other) == 0
    after = _files(out)
    assert json.loads(after["reproduction.json"])["run_id"] != first_id
    assert after["trajectory.csv"] != before["trajectory.csv"]
    # the same run again: the same id and the same files (the page and figure included)
    assert main(argv) == 0
    assert _files(out) == before


@pytest.mark.parametrize(("name", "raise_signal", "code"),
                         [("SIGTERM", "_terminate", 143), ("SIGINT", "_interrupt", 130)])
def test_a_signal_that_surfaces_as_another_error_still_ends_the_command(
        monkeypatch, capsys, name, raise_signal, code):
    """A signal during a C extension's initialisation reaches the caller as an ImportError."""
    import oc_imitation.cli as cli

    def stopped_in_an_import(argv):
        try:
            getattr(cli, raise_signal)(getattr(signal, name), None)
        except BaseException as exc:
            raise ImportError("initialization failed") from exc

    monkeypatch.setattr(cli, "_main", stopped_in_an_import)
    assert main(["inspect", "x"]) == code
    err = capsys.readouterr().err.strip()
    assert f"stopped by {name}" in err and len(err.splitlines()) == 1

    def failed_on_its_own(argv):
        raise ImportError("initialization failed")

    monkeypatch.setattr(cli, "_main", failed_on_its_own)  # no signal: the error is the error
    with pytest.raises(ImportError):
        main(["inspect", "x"])


def test_run_stopped_leaves_the_earlier_set(tmp_path):
    config = small_config(tmp_path, 2)
    out = tmp_path / "out"
    argv = ["run", str(config), "--out", str(out)]
    assert main(argv) == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["run_id"]) == 16
    assert TaskModel.load(out / "model.npz").run_id_ == summary["run_id"]  # one id per run
    (tmp_path / "other").mkdir()
    other = small_config(tmp_path / "other", 3)  # three demonstrations: another run
    for staged, sig, code in (("demos", signal.SIGTERM, 143), ("model.npz", signal.SIGINT, 130),
                              ("trajectories.png", signal.SIGTERM, 143)):
        ended = _stopped(["run", str(other), "--out", str(out)], tmp_path, staged, sig)
        assert ended.returncode == code, ended.stderr
        assert "Traceback" not in ended.stderr
        assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("learn") / "demos"
    save_demo_folder(synthetic_set(seed=1, n_demos=3), d)
    return d


def _learn(demo_dir: Path, out: Path, *settings: str) -> str:
    """``learn`` to ``out``; the model's run id."""
    assert main(["learn", str(demo_dir), "--out", str(out), "--max-states", "3", *settings]) == 0
    return TaskModel.load(out).run_id_


def test_learn_writes_the_run_id_of_its_inputs_and_settings(demo_dir, tmp_path, capsys):
    out = tmp_path / "task.model"
    first = _learn(demo_dir, out)
    assert len(first) == 16 and int(first, 16) >= 0
    before = out.read_bytes()
    assert _learn(demo_dir, out) == first and out.read_bytes() == before  # identical runs
    capsys.readouterr()
    assert main(["inspect", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["run_id"] == first
    assert _learn(demo_dir, out, "--retrieval", "keypoints") != first  # another setting
    changed = tmp_path / "demos"
    changed.mkdir()
    for f in demo_dir.iterdir():
        (changed / f.name).write_bytes(f.read_bytes())
    elsewhere = tmp_path / "elsewhere.model"  # the same data and settings, other paths
    assert _learn(changed, elsewhere) == first and elsewhere.read_bytes() == before
    csv_file = next(changed.glob("*.csv"))
    csv_file.write_bytes(csv_file.read_bytes() + b"\n")  # other bytes, the same data
    rid = _learn(changed, out)
    assert rid != first and _learn(changed, out) == rid
    assert TaskModel(max_states=3).fit(synthetic_set(seed=1, n_demos=3)).run_id_ == ""  # no run


@pytest.mark.parametrize("bad", ["ab\x1b]0;owned\x07", "a" * (MAX_TEXT + 1)])
def test_a_model_whose_run_id_is_unprintable_or_too_long_is_refused(demo_dir, tmp_path, capsys,
                                                                     bad):
    good = tmp_path / "good.model"
    _learn(demo_dir, good)
    arrays, meta = read_model_file(good)
    write_model_file(tmp_path / "bad.model", arrays, {**meta, "run_id": bad})  # checksum valid
    err = one_error_line(capsys, ["inspect", str(tmp_path / "bad.model")])
    assert "bad.model" in err and "'run_id'" in err and "\x1b" not in err


def test_a_joint_name_with_a_comma_and_a_quote_round_trips():
    joints = ['a,"b', "c"]
    smoothed = smooth(np.array([[0.0, 0.0], [0.1, 0.2], [0.2, 0.3]]), rate_hz=10.0, v_max=1.0)
    rows = list(csv.reader(io.StringIO(trajectory_csv(joints, smoothed))))
    assert rows[0] == ["t", 'a,"b', "c", 'a,"b_vel', "c_vel", 'a,"b_acc', "c_acc"]
    assert {len(r) for r in rows} == {7}
    assert np.allclose(np.array(rows[1:], dtype=float)[:, 1:3], smoothed.position)


def test_a_full_disk_is_one_line_and_leaves_nothing(model, tmp_path, monkeypatch, capfd):
    real = Path.write_bytes

    def full(self, data):
        if TEMP_MARK in str(self):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full)
    capfd.readouterr()
    code = main(["reproduce", str(model), "--robot", "hoap2", "--out", str(tmp_path / "out")])
    err = capfd.readouterr().err
    assert code == 1 and len(err.strip().splitlines()) == 1, err
    assert "No space left on device" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_tiny_jerk_limits_are_one_line(model, tmp_path, capfd):
    capfd.readouterr()
    code = main(["reproduce", str(model), "--robot", "hoap2", "--max-jerk", "1e-6",
                 "--out", str(tmp_path / "out")])
    err = capfd.readouterr().err
    assert code == 1 and len(err.strip().splitlines()) == 1, err
    assert "ruckig" in err and "--max-jerk" in err
    assert not (tmp_path / "out").exists()
