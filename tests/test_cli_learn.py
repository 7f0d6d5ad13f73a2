"""Command line: learn -> inspect -> score round trip, and one-line errors with exit code 2.

The first learn runs as the console script in a process of its own, the rest in this process
through ``cli.main``: the same bytes from both say no process state leaks into a model file."""

from __future__ import annotations

import json

import pytest

from oc_imitation.cli import main
from oc_imitation.demonstrations import save_demo_folder
from tests.support.cli import console, in_process
from tests.support.synthetic_demos import synthetic_set

GOOD = "t,a,b\n0,1,2\n1,2,3\n2,3,4\n3,4,4\n"


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli") / "demos"
    save_demo_folder(synthetic_set(seed=1, n_demos=4), d)
    return d


def test_round_trip_through_the_console(demo_dir, tmp_path, capfd):
    model = tmp_path / "task.model"
    learned = console("learn", str(demo_dir), "--out", str(model), "--max-states", "8", "--seed", "1")
    assert learned.returncode == 0, learned.stderr
    inspected = in_process(capfd, "inspect", str(model), "--json")
    assert inspected.returncode == 0, inspected.stderr
    summary = json.loads(inspected.stdout)
    assert {"signals", "n_states", "bic", "log_likelihood"} <= set(summary)
    assert all({"name", "group", "variability", "weight", "kept"} <= set(s) for s in summary["signals"])
    assert 1 <= summary["n_states"] <= 8 and all(1 <= int(k) <= 8 for k in summary["bic"])
    kept = sum(s["kept"] for s in summary["signals"])
    assert 1 <= summary["n_components"] <= kept
    by_name = {s["name"]: s for s in summary["signals"]}
    assert by_name["inv_a"]["kept"] and not by_name["rnd_a"]["kept"]
    scored = in_process(capfd, "score", str(model), str(demo_dir / "demo_000.csv"), "--json")
    assert scored.returncode == 0, scored.stderr
    result = json.loads(scored.stdout)
    assert set(result) == {"log_likelihood", "belongs"} and result["belongs"] is True
    # Same data and seed: the same bytes and the same inspect output.
    again = tmp_path / "again.model"
    assert main(["learn", str(demo_dir), "--out", str(again), "--max-states", "8", "--seed", "1"]) == 0
    assert again.read_bytes() == model.read_bytes()
    table = in_process(capfd, "inspect", str(model))
    assert table.returncode == 0 and "inv_a" in table.stdout and "states:" in table.stdout


@pytest.mark.parametrize("args, needle", [
    (["learn", "{empty}", "--out", "{out}"], "0 demonstration CSV"),
    (["score", "{trunc}", "{csv}"], "truncated or corrupted"),
    (["learn", "{good}"], "required: --out"),
])
def test_bad_input_is_one_line_and_exit_code_2(tmp_path, capfd, args, needle):
    paths = _paths(tmp_path)
    proc = in_process(capfd, *[a.format(**paths) for a in args])
    assert proc.returncode == 2
    assert needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert not (tmp_path / "out.model").exists()


def _paths(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    good = tmp_path / "good"
    good.mkdir()
    for n in ("a", "b"):
        (good / f"{n}.csv").write_text(GOOD)
    (tmp_path / "trunc.model").write_bytes(b"PK\x03\x04trunc")
    (tmp_path / "one.csv").write_text(GOOD)
    return {"empty": empty, "good": good, "out": tmp_path / "out.model",
            "trunc": tmp_path / "trunc.model", "csv": tmp_path / "one.csv"}


@pytest.mark.parametrize("case, needle", [
    ("one demo", "at least 2"),
    ("nan", "not finite"),
    ("bad toml", "malformed TOML"),
    ("bad group", "not one of"),
    ("max-states", "--max-states: must be >= 1"),
    ("seed", "--seed: expected an integer, got 'x'"),
    ("missing model", "no such model file"),
    ("score csv columns", "missing column"),
    ("unknown command", "invalid choice"),
])
def test_bad_input_in_process(tmp_path, capsys, case, needle):
    p = _paths(tmp_path)
    d = tmp_path / "d"
    d.mkdir()
    (d / "a.csv").write_text(GOOD)
    out = str(p["out"])
    if case == "one demo":
        argv = ["learn", str(d), "--out", out]
    elif case in ("nan", "bad toml", "bad group"):
        (d / "b.csv").write_text(GOOD.replace("3,4,4", "3,nan,4") if case == "nan" else GOOD)
        if case != "nan":
            (d / "signals.toml").write_text("[signals.a\n" if case == "bad toml"
                                            else '[signals.a]\ngroup = "arm"\n')
        argv = ["learn", str(d), "--out", out]
    elif case == "max-states":
        argv = ["learn", str(p["good"]), "--out", out, "--max-states", "0"]
    elif case == "seed":
        argv = ["learn", str(p["good"]), "--out", out, "--seed", "x"]
    elif case == "missing model":
        argv = ["inspect", str(tmp_path / "nope.model")]
    elif case == "score csv columns":
        model = tmp_path / "m.model"
        save_demo_folder(synthetic_set(seed=2, n_demos=3), tmp_path / "syn")
        assert main(["learn", str(tmp_path / "syn"), "--out", str(model), "--max-states", "3"]) == 0
        capsys.readouterr()
        argv = ["score", str(model), str(p["csv"])]
    else:
        argv = ["fly"]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert needle in captured.err and len(captured.err.strip().splitlines()) == 1
    assert captured.out == "" and not p["out"].exists()
