"""Faults and misuse (issue 13): nothing stale, nothing poisoned, nothing silent, one clear line.

Each case goes through the command line (:func:`oc_imitation.cli.main` in process, a real
subprocess where a signal or a pipe is involved) as a user meets it.
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
import tracemalloc
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest

from oc_imitation.cli import main
from oc_imitation.demonstrations import load_demo_folder, save_demo_folder
from oc_imitation.exceptions import ConfigError
from oc_imitation.fileio import TEMP_MARK
from oc_imitation.modelfile import MAX_BYTES, VERSION
from oc_imitation.tasks.budget import MAX_SECONDS, estimate_seconds
from oc_imitation.tasks.config import load_task
from oc_imitation.tasks.run import check_budget
from tests.support import PROBLEMS, ROBOTS
from tests.support.synthetic_demos import synthetic_set

#: A fondue small enough to run in a few seconds (2 short demonstrations, a 4 x 4 grid).
SMALL = {"n_demos": 2, "duration": "[2.0, 2.5]", "n": "[4, 4]", "n_samples": 20}


def small_config(folder: Path, n_demos: int = 2, **edits: str) -> Path:
    """problems/fondue.toml made small, with line edits ``old=new`` applied."""
    text = (PROBLEMS / "fondue.toml").read_text()
    text = text.replace("n_demos = 5", f"n_demos = {n_demos}")
    text = text.replace("duration = [6.0, 8.0]", f"duration = {SMALL['duration']}")
    text = text.replace("n = [21, 21]", f"n = {SMALL['n']}")
    text = text.replace("n_samples = 100", f"n_samples = {SMALL['n_samples']}")
    for old, new in edits.items():
        assert old in text, old
        text = text.replace(old, new)
    path = folder / f"fondue-small-{n_demos}.toml"
    path.write_text(text)
    return path


def one_error_line(capsys, argv: list[str], code: int = 2) -> str:
    assert main(argv) == code
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("faults") / "demos"
    save_demo_folder(synthetic_set(seed=1, n_demos=3), d)
    return d


@pytest.fixture(scope="module")
def model_file(demo_dir, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("model") / "task.model"
    assert main(["learn", str(demo_dir), "--out", str(path), "--max-states", "3"]) == 0
    return path


# -- every output folder holds exactly what its command made ---------------------------------

def test_run_replaces_the_demonstrations_of_an_earlier_run(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(small_config(tmp_path, 3)), "--out", str(out)]) == 0
    assert len(list((out / "demos").glob("*.csv"))) == 3
    assert main(["run", str(small_config(tmp_path, 2)), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_demos"] == 2
    assert sorted(p.name for p in (out / "demos").iterdir()) == [
        "demo_000.csv", "demo_001.csv", "signals.toml"]
    assert not [p for p in out.rglob("*") if TEMP_MARK in p.name]


def _wait_for(predicate, proc: subprocess.Popen, timeout: float = 60.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        if predicate():
            return True
        time.sleep(0.005)
    return False


def _temps(folder: Path) -> list[Path]:
    # the command being watched renames and removes its staged folders while we list them:
    # a folder vanishing mid-walk is retried, not a failure (a race seen in CI)
    for _ in range(1000):
        try:
            return [p for p in folder.rglob("*") if TEMP_MARK in p.name] if folder.exists() else []
        except FileNotFoundError:
            continue
    raise AssertionError(f"{folder} kept changing while it was listed")


def test_a_killed_run_or_learn_never_poisons_its_folder(tmp_path):
    """SIGKILL ``run`` while its staged demonstrations exist, while a temporary figure exists
    and at fixed moments, and ``learn`` likewise; the same commands then succeed and leave no
    temporary file."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "oc_imitation.cli", "run", str(small_config(tmp_path, 2)),
           "--out", str(out)]

    def killed(when) -> None:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            if callable(when):
                _wait_for(when, proc)
            else:
                time.sleep(when)
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait()

    staging = lambda: any(p.is_dir() for p in _temps(out))  # noqa: E731
    argv = cmd[3:]  # the same command, rerun in process (no second start-up)
    killed(staging)
    assert staging()  # killed while the staged folder existed
    assert main(argv) == 0 and not _temps(out)
    killed(staging)  # a rerun killed mid-simulation: the finished demos are untouched
    assert len(load_demo_folder(out / "demos").demos) == 2
    model = tmp_path / "m.model"
    learn = ["learn", str(out / "demos"), "--out", str(model), "--max-states", "3"]
    assert main(learn) == 0
    killed(lambda: any(p.suffix == ".png" for p in _temps(out)))
    assert main(argv) == 0
    assert json.loads((out / "summary.json").read_text())["n_demos"] == 2
    assert not _temps(out)

    proc = subprocess.Popen(cmd[:3] + learn, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # the temporary model file of a learn killed while writing it (a window of microseconds)
    stale = tmp_path / f".m.model.abcd1234{TEMP_MARK}.model"
    stale.write_bytes(b"")
    assert main(learn) == 0
    assert not stale.exists() and not _temps(tmp_path)
    assert main(["inspect", str(model)]) == 0


# -- the demo loader -------------------------------------------------------------------------

def test_hidden_and_odd_csv_entries(demo_dir, tmp_path, capsys):
    d = tmp_path / "demos"
    shutil.copytree(demo_dir, d)
    shutil.copy(d / "demo_000.csv", d / ".hidden_backup.csv")   # a valid but hidden copy
    (d / ".~lock.demo_001.csv#").write_text(",root,host,01.01.2026;")
    (d / ".#demo_002.csv").write_text("not,a\ncsv")             # an editor's lock, hidden
    (d / "gone.csv").symlink_to(tmp_path / "nowhere.csv")       # dangling link
    os.mkfifo(d / "pipe.csv")
    (d / "folder.csv").mkdir()
    assert len(load_demo_folder_quiet(d).demos) == 3
    assert main(["learn", str(d), "--out", str(tmp_path / "m.model"), "--max-states", "3"]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "warning" in ln]
    assert len(lines) == 1, err
    assert all(s in lines[0] for s in ("folder.csv (not a regular file)",
                                       "gone.csv (a dangling link)", "pipe.csv (not a regular file)"))
    assert ".hidden_backup" not in lines[0] and ".~lock" not in lines[0]


def load_demo_folder_quiet(d: Path):
    with pytest.warns(UserWarning):
        return load_demo_folder(d)


def test_an_outlier_is_reported_and_never_sets_the_default_range(demo_dir, tmp_path, capsys):
    clean, spiked = tmp_path / "clean", tmp_path / "spiked"
    for d in (clean, spiked):
        shutil.copytree(demo_dir, d)
        (d / "signals.toml").unlink()  # default ranges: each signal's span
    lines = (spiked / "demo_001.csv").read_text().splitlines()
    header = lines[0].split(",")
    j = header.index("rnd_a")
    row = lines[6].split(",")
    row[j] = "1e50"
    lines[6] = ",".join(row)
    (spiked / "demo_001.csv").write_text("\n".join(lines) + "\n")
    summaries = []
    for d in (clean, spiked):
        model = tmp_path / f"{d.name}.model"
        assert main(["learn", str(d), "--out", str(model), "--max-states", "3"]) == 0
        capsys.readouterr() if d is clean else None
        if d is spiked:
            err = capsys.readouterr().err
            assert len(err.strip().splitlines()) == 1, err  # one warning line
            assert f"{spiked / 'demo_001.csv'}:7 (rnd_a = 1e+50)" in err
        assert main(["inspect", "--json", str(model)]) == 0
        summaries.append(json.loads(capsys.readouterr().out))
    ranges = [{s.name: s.range for s in load_demo_folder(clean).signals}]
    with pytest.warns(UserWarning, match="outlying"):
        ranges.append({s.name: s.range for s in load_demo_folder(spiked).signals})
    assert ranges[1]["rnd_a"] <= ranges[0]["rnd_a"] * 1.0001 and ranges[1]["rnd_a"] > 0.5 * ranges[0]["rnd_a"]
    w = [{s["name"]: s["weight"] for s in summary["signals"]} for summary in summaries]
    assert w[0]["rnd_a"] < 0.1 and w[1]["rnd_a"] < 0.1  # still dropped, as without the glitch


# -- configs ---------------------------------------------------------------------------------

@pytest.mark.parametrize("edit, needles", [
    ({"backend = \"daqp\"": "backendd = \"osqp\""},
     ["[reproduction] backendd: unknown key", "did you mean 'backend'?"]),
    ({"n = [4, 4]": "nn = [3, 3]"}, ["[grid] nn: unknown key", "did you mean 'n'?"]),
    ({"n_demos = 2": "n_demo = 2"}, ["[simulator] n_demo: unknown key", "did you mean 'n_demos'?"]),
    ({"[reproduction]": "[solver]\nbackend = \"osqp\"\n[reproduction]"},
     ["[solver]: unknown section", "[reproduction] backend"]),
    ({"[sensors.hand]": "[sensors.hand]\nresolutoin = 1"},
     ["[sensors.hand] resolutoin: unknown key", "did you mean 'resolution'?"]),
    ({"seed = 3": "seed = -1"}, ["seed: expected an integer in [0, 4294967295], got -1"]),
    ({"n = [4, 4]": "n = [9223372036854775807, 2]"}, ["[grid] n: expected two integers in [2, 1000]"]),
    ({"n_samples = 20": "n_samples = 100000000"}, ["[reproduction] n_samples: expected an integer"]),
    ({"duration = [2.0, 2.5]": "duration = [2.0, 1e12]"}, ["[simulator] duration: expected at most"]),
    ({"sim_rate_hz = 60": "sim_rate_hz = 1e9"}, ["[simulator] sim_rate_hz: expected at most"]),
    ({"n = [4, 4]": "n = [1000, 1000]", "n_samples = 20": "n_samples = 1000"},
     ["this run would take about", "--force", "--scheduler"]),
])
def test_config_mistakes_are_one_line(tmp_path, capsys, edit, needles):
    err = one_error_line(capsys, ["run", str(small_config(tmp_path, **edit)), "--out",
                                  str(tmp_path / "out")])
    assert all(n in err for n in needles), err
    assert not (tmp_path / "out").exists()


def test_the_time_budget(tmp_path):
    big = load_task(small_config(tmp_path, **{"n = [4, 4]": "n = [1000, 1000]",
                                              "n_samples = 20": "n_samples = 1000"}))
    assert estimate_seconds(big) > MAX_SECONDS > estimate_seconds(load_task("fondue"))
    check_budget(big, force=True)  # forced, or spread over a Dask cluster: accepted
    check_budget(big, scheduler="tcp://head:8786")
    with pytest.raises(Exception, match="would take about"):
        check_budget(big)


def test_seed_flag_is_range_checked(demo_dir, tmp_path, capsys):
    err = one_error_line(capsys, ["learn", str(demo_dir), "--out", str(tmp_path / "m"), "--seed", "-1"])
    assert "--seed: expected an integer in [0, 4294967295], got -1" in err


def test_a_urdf_joint_without_limits_fails_up_front(tmp_path, capsys):
    urdf = (ROBOTS / "planar2_imitator.urdf").read_text()
    limited = re.search(r'<limit lower="[^"]*" upper="[^"]*"', urdf).group(0)
    (tmp_path / "arm.urdf").write_text(urdf.replace(limited, "<limit", 1))
    cfg = tmp_path / "s.toml"
    cfg.write_text((PROBLEMS / "sfigure.toml").read_text().replace(
        'urdf = "planar2_imitator"', 'urdf = "arm.urdf"'))
    err = one_error_line(capsys, ["run", str(cfg), "--out", str(tmp_path / "out")])
    assert "arm.urdf" in err and "shoulder" in err and "no position limits" in err
    assert not (tmp_path / "out").exists()  # before simulating or learning anything


# -- model files -----------------------------------------------------------------------------

def rewrite(src: Path, dest: Path, change) -> Path:
    """Copy the model ``src`` to ``dest`` with ``change(name, bytes) -> bytes or list``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for info in zin.infolist():
            out = change(info.filename, zin.read(info.filename))
            for data in out if isinstance(out, list) else [out]:
                zout.writestr(info.filename, data)
    return dest


def test_altered_metadata_is_refused(model_file, tmp_path, capsys):
    def threshold(name, data):
        if name != "meta.json":
            return data
        meta = json.loads(data)
        meta["threshold"] = meta["threshold"] - 100.0
        return json.dumps(meta).encode()
    err = one_error_line(capsys, ["inspect", str(rewrite(model_file, tmp_path / "t.model", threshold))])
    assert "checksum mismatch" in err


def test_duplicate_members_are_refused(model_file, tmp_path, capsys):
    def twice(name, data):
        if name != "meta.json":
            return data
        meta = json.loads(data)
        return [data, json.dumps({**meta, "threshold": 0.0}).encode()]
    with pytest.warns(UserWarning, match="Duplicate name"):
        bad = rewrite(model_file, tmp_path / "d.model", twice)
    err = one_error_line(capsys, ["inspect", str(bad)])
    assert "'meta.json' appears twice" in err


def test_an_array_declaring_a_trillion_elements(model_file, tmp_path, capsys):
    def huge(name, data):
        if name != "means.npy":
            return data
        f = io.BytesIO(data)
        np.lib.format.read_magic(f)
        _, _, dtype = np.lib.format.read_array_header_1_0(f)
        head = io.BytesIO()
        np.lib.format.write_array_header_1_0(head, {"descr": np.lib.format.dtype_to_descr(dtype),
                                                    "fortran_order": False, "shape": (10**12,)})
        return head.getvalue() + data[f.tell():]
    err = one_error_line(capsys, ["inspect", str(rewrite(model_file, tmp_path / "h.model", huge))])
    assert "declares an array of shape (1000000000000,)" in err


def _bomb(path: Path, meta: bytes, gib: int = 2) -> None:
    """A ZIP whose ``means.npy`` inflates to ``gib`` GiB of zeros (a few MB deflated), written
    by hand: the deflate stream is one compressed MiB of zeros repeated (full flushes make the
    copies independent), so building it costs nothing. The CRC is left 0: a reader that
    inflates before checking what the entry declares has already paid."""
    mib = 2**20
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(head, {"descr": "<f8", "fortran_order": False,
                                                "shape": (gib * 2**30 // 8,)})
    z = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = z.compress(head.getvalue() + bytes(mib - len(head.getvalue()))) + z.flush(zlib.Z_FULL_FLUSH)
    chunk = z.compress(bytes(mib)) + z.flush(zlib.Z_FULL_FLUSH)
    body = first + chunk * (gib * 1024 - 2) + z.compress(bytes(mib - len(head.getvalue()))) + z.flush()
    size = gib * 2**30 + len(head.getvalue()) - len(head.getvalue())
    import struct
    entries, blob = [], b""
    for name, data, usize, method, crc in [(b"meta.json", meta, len(meta), 0, zlib.crc32(meta)),
                                           (b"means.npy", body, size, 8, 0)]:
        entries.append((name, len(blob), len(data), usize, method, crc))
        blob += struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, method, 0, 0x21, crc, len(data),
                            usize, len(name), 0) + name + data
    central = b"".join(struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, method, 0, 0x21,
                                   crc, csize, usize, len(name), 0, 0, 0, 0, 0, off) + name
                       for name, off, csize, usize, method, crc in entries)
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, len(entries), len(entries), len(central),
                      len(blob), 0)
    path.write_bytes(blob + central + end)


def test_a_zip_bomb_is_refused_unread_in_little_memory(model_file, tmp_path, capsys):
    with zipfile.ZipFile(model_file) as zf:
        meta = zf.read("meta.json")
    bomb = tmp_path / "bomb.model"
    _bomb(bomb, meta)
    assert bomb.stat().st_size < 8 * 2**20
    with zipfile.ZipFile(bomb) as zf:  # a well-formed ZIP that declares 2 GiB
        assert zf.getinfo("means.npy").file_size > MAX_BYTES
    tracemalloc.start()
    try:
        err = one_error_line(capsys, ["inspect", str(bomb)])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "ZIP bomb" in err
    assert peak < 16 * 2**20, peak  # nothing inflated: far below the 2 GiB it declares


def test_model_format_version_in_the_formats_page():
    page = (PROBLEMS.parent / "docs" / "formats.md").read_text()
    assert f"a format `version` (now {VERSION})" in page


# -- outputs ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["demo_000.csv", "new.csv", "signals.toml"])
def test_learn_never_writes_over_its_own_input(demo_dir, tmp_path, capsys, name):
    d = tmp_path / "demos"
    shutil.copytree(demo_dir, d)
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    err = one_error_line(capsys, ["learn", str(d), "--out", str(d / name)])
    assert "input of this command" in err
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before


def test_learn_never_replaces_a_device_or_fifo(demo_dir, tmp_path, capsys):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    err = one_error_line(capsys, ["learn", str(demo_dir), "--out", str(fifo)])
    assert "not a regular file" in err and stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_an_existing_output_keeps_its_permissions(demo_dir, tmp_path, capsys):
    out = tmp_path / "private.model"
    out.write_bytes(b"old")
    out.chmod(0o600)
    assert main(["learn", str(demo_dir), "--out", str(out), "--max-states", "3"]) == 0
    assert stat.S_IMODE(out.stat().st_mode) == 0o600 and out.read_bytes() != b"old"


def _as_other_user(cmd: list[str]) -> list[str]:
    """Root writes everywhere: run as the unprivileged user of a new user namespace."""
    if os.geteuid() != 0:
        return cmd
    if shutil.which("unshare") is None or subprocess.run(["unshare", "-U", "true"]).returncode:
        pytest.skip("running as root without user namespaces: cannot make a folder unwritable")
    return ["unshare", "-U", *cmd]


@pytest.mark.parametrize("command", ["run", "learn"])
def test_an_unwritable_output_is_found_before_any_work(demo_dir, command):
    base = Path(tempfile.mkdtemp())  # world-traversable, so the other user reaches it
    try:
        base.chmod(0o755)
        locked = base / "locked"
        locked.mkdir(mode=0o755)
        shutil.copytree(demo_dir, base / "demos")
        for p in [base / "demos", *(base / "demos").iterdir()]:
            p.chmod(0o755)
        argv = (["run", "fondue", "--out", str(locked)] if command == "run" else
                ["learn", str(base / "demos"), "--out", str(locked / "m.model")])
        locked.chmod(0o555)
        proc = subprocess.run(_as_other_user([sys.executable, "-m", "oc_imitation.cli", *argv]),
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert f"cannot write in {locked}" in proc.stderr  # and no "simulating" line before it
        assert list(locked.iterdir()) == []
    finally:
        shutil.rmtree(base, ignore_errors=True)


def test_a_broken_pipe_ends_quietly(model_file):
    read, write = os.pipe()
    os.close(read)  # the reader has gone (``| head -1`` after its line)
    try:
        proc = subprocess.run([sys.executable, "-m", "oc_imitation.cli", "inspect", "--json",
                               str(model_file)], stdout=write, stderr=subprocess.PIPE, text=True,
                              timeout=120)
    finally:
        os.close(write)
    assert proc.returncode in (0, 141) and proc.stderr == "", proc.stderr


def test_run_checks_every_output_before_any_work(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "summary.json")
    err = one_error_line(capsys, ["run", str(small_config(tmp_path)), "--out", str(out)])
    assert "summary.json: is not a regular file" in err
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]  # nothing simulated


def test_reproduce_checks_its_outputs_before_any_work(model_file, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "trajectory.csv")
    err = one_error_line(capsys, ["reproduce", str(model_file), "--robot", "hoap2", "--out", str(out)])
    assert "trajectory.csv: is not a regular file" in err
    assert stat.S_ISFIFO(os.stat(out / "trajectory.csv").st_mode)


def test_a_sensor_as_coarse_as_its_range_is_accepted_by_configs_as_by_signals_toml():
    """Task configs and signals.toml share one rule, 0 < resolution <= range (f is a step at
    the resolution when the sensor is that coarse); a resolution above the range is refused."""
    config = load_task("fondue", overrides={"sensors": {"hand": {"range": 0.2, "resolution": 0.2}}})
    hand = [s for s in config.signals if s.group == "hand"]
    assert hand and all(s.resolution == s.range == 0.2 for s in hand)
    with pytest.raises(ConfigError, match="resolution <= range"):
        load_task("fondue", overrides={"sensors": {"hand": {"range": 0.2, "resolution": 0.3}}})
