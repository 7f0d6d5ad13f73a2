"""Every bad input through the command line: one line on stderr naming the file and the
problem, exit code 2, no traceback, no partial output (issue 6).

Each case builds its inputs in a fresh folder and gives the argv (``{d}`` is that folder)
and the fragments the one-line message must hold. Every case runs in this process through
``cli.main`` (with the case's folder as the working directory, file descriptors captured);
a few run again as the installed ``oc-imitation`` console script, in a process of their own,
for the entry point and the exit status a shell sees.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from oc_imitation import learn
from oc_imitation.demonstrations import load_demo_folder, save_demo_folder
from oc_imitation.demonstrations.plausible import MAX_CSV_BYTES
from oc_imitation.modelfile import VERSION, read_model_file, write_model_file
from oc_imitation.resources import problems_dir, robots_dir
from tests.support.cli import console, in_process
from tests.support.synthetic_demos import synthetic_set

GOOD = "t,x,y\n0,1,2\n0.1,1.5,2\n0.2,2,2.5\n0.3,2.5,3\n"
FONDUE = (problems_dir() / "fondue.toml").read_text()
HOAP2 = (robots_dir() / "hoap2.urdf").read_text()


class Case(NamedTuple):
    argv: list[str]            # ``{d}`` is the case's folder
    needles: list[str]         # every one must be in the message (``{d}`` substituted)
    build: Callable[[Path], None]


def demos(**files: str | bytes) -> Callable[[Path], None]:
    """A demo folder ``{d}/demos`` holding ``files`` (``signals_toml`` -> signals.toml)."""
    def build(d: Path) -> None:
        (d / "demos").mkdir()
        for name, content in files.items():
            name = "signals.toml" if name == "signals_toml" else f"{name}.csv"
            data = content.encode() if isinstance(content, str) else content
            (d / "demos" / name).write_bytes(data)
    return build


def with_demos(csv: str | bytes, toml: str | bytes | None = None) -> Callable[[Path], None]:
    """A good ``a.csv`` plus ``b.csv`` = ``csv`` (and optionally a signals.toml)."""
    return demos(a=GOOD, b=csv, **({} if toml is None else {"signals_toml": toml}))


def learning(*needles: str, out: str = "{d}/out.model") -> list:
    return [["learn", "{d}/demos", "--out", out], list(needles)]


def config(text: str, urdf: str | None = None) -> Callable[[Path], None]:
    """``{d}/task.toml`` = ``text``; ``urdf`` written to ``{d}/arm.urdf``."""
    def build(d: Path) -> None:
        data = text.encode("latin-1") if "\xe9" in text else text.encode()
        (d / "task.toml").write_bytes(data)
        if urdf is not None:
            (d / "arm.urdf").write_text(urdf)
    return build


def fondue(old: str, new: str) -> str:
    assert old in FONDUE
    return FONDUE.replace(old, new, 1)


RUN = ["run", "{d}/task.toml", "--out", "{d}/out"]


def model_file(edit: Callable[[bytes], bytes] | None = None,
               member: Callable[[str, bytes], bytes] | None = None) -> Callable[[Path], None]:
    """``{d}/m.model`` from the shared good model, its bytes or one ZIP member edited."""
    def build(d: Path) -> None:
        raw = GOOD_MODEL.read_bytes()
        target = d / "m.model"
        if member is not None:
            with zipfile.ZipFile(GOOD_MODEL) as zin, zipfile.ZipFile(target, "w") as zout:
                for info in zin.infolist():
                    zout.writestr(info, member(info.filename, zin.read(info.filename)))
        else:
            target.write_bytes(edit(raw) if edit else raw)
        (d / "one.csv").write_text(GOOD_MODEL_CSV.read_text())
    return build


def _tamper(name: str, data: bytes) -> bytes:
    return data[:-8] + np.float64(0.123).tobytes() if name == "weight.npy" else data


def _version(name: str, data: bytes) -> bytes:
    current = f'"version": {VERSION}'.encode()
    return data.replace(current, b'"version": 99') if name == "meta.json" else data


def _inconsistent(d: Path) -> None:
    """A well-formed, correctly checksummed file whose arrays disagree (not from ``save``)."""
    arrays, meta = read_model_file(GOOD_MODEL)
    arrays["means"] = arrays["means"][:, :-1]
    write_model_file(d / "m.model", arrays,
                     {k: v for k, v in meta.items() if k not in ("format", "version", "checksum")})


def _without_weights_over_time(d: Path) -> None:
    """A model file written before W(t) (issue 15): no per-state weights."""
    arrays, meta = read_model_file(GOOD_MODEL)
    del arrays["phase_means"]
    write_model_file(d / "m.model", arrays,
                     {k: v for k, v in meta.items() if k not in ("format", "version", "checksum")})


def _model_meta(**changes: object) -> Callable[[Path], None]:
    """``{d}/m.model``: the good model rewritten (checksum and all) with ``meta.json`` entries
    changed."""
    def build(d: Path) -> None:
        arrays, meta = read_model_file(GOOD_MODEL)
        meta = {k: v for k, v in meta.items() if k not in ("format", "version", "checksum")}
        write_model_file(d / "m.model", arrays, {**meta, **changes})
    return build


def _fifo(d: Path) -> None:
    model_file()(d)
    os.mkfifo(d / "f.csv")


def _huge(d: Path) -> None:
    """A demo folder whose ``b.csv`` is a sparse file larger than a demonstration may be."""
    demos(a=GOOD, b=GOOD, signals_toml="rate_hz = 10\n")(d)
    with (d / "demos" / "b.csv").open("r+b") as f:
        f.truncate(MAX_CSV_BYTES + 1)


#: A URDF whose entities expand a billion-fold, and one that names a local file as an entity.
LAUGHS = ('<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY a "aaaaaaaaaa">'
          + "".join(f'<!ENTITY {n} "{("&" + p + ";") * 10}">' for p, n in zip("abcdefg", "bcdefgh"))
          + ']>\n<robot name="&h;"><link name="base"/></robot>\n')
XXE = ('<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY x SYSTEM "file:///etc/hostname">]>\n'
       '<robot name="&x;"><link name="base"/></robot>\n')
#: Two demonstrations with a ``t`` column (10 Hz), the header ``HEADER`` over columns x, y.
TIMED = "{header}\n0,1,2\n0.1,1.5,2\n0.2,2,2.5\n0.3,2.5,3\n"
IN_MS = "t,x,y\n0,1,2\n100,1.5,2\n200,2,2.5\n300,2.5,3\n"
REPRODUCE = ["reproduce", "{d}/m.model", "--robot", "hoap2", "--out", "{d}/out"]


def _one_pad(text: str) -> str:
    """The pick-place config without its second pad (and the signals relative to it)."""
    head, _, rest = text.partition("[objects.place]")
    rest = rest[rest.index("[simulator]"):]
    head = head.replace(''',
            "r_hand_rel_place_x", "r_hand_rel_place_y", "r_hand_rel_place_z"''', "")
    return head + rest


CASES: dict[str, Case] = {k: Case(*v) for k, v in {
    # --- learn: the demo folder -------------------------------------------------------------
    "empty folder": (*learning("{d}/demos", "0 demonstration CSV"), demos()),
    "no such folder": (*learning("{d}/demos", "not a folder"), lambda d: None),
    "one demonstration": (*learning("{d}/demos", "1 demonstration CSV", "at least 2"), demos(a=GOOD)),
    "binary file": (*learning("b.csv", "binary"), with_demos(b"\x00\x01PK\x03\x04\xff")),
    "wrong encoding": (*learning("b.csv:3", "not UTF-8"),
                       with_demos("t,x,y\n0,1,2\n1,\xe9,3\n".encode("latin-1"))),
    "header only": (*learning("b.csv", "header only"), with_demos("t,x,y\n")),
    "one sample": (*learning("b.csv", "only 1 sample"), with_demos("t,x,y\n0,1,2\n")),
    "two samples": (*learning("b.csv", "only 2 sample"), with_demos("t,x,y\n0,1,2\n1,2,3\n")),
    "nan": (*learning("b.csv:3", "'x'", "not finite"), with_demos("t,x,y\n0,1,2\n1,nan,3\n2,2,2\n")),
    "infinite": (*learning("b.csv:4", "'y'", "not finite"),
                 with_demos("t,x,y\n0,1,2\n1,2,3\n2,2,-inf\n")),
    "no-data sentinel": (*learning("b.csv:3", "'y'", "exceeds 1e+100"),
                         with_demos("t,x,y\n0,1,2\n1,2,1.7976931348623157e308\n2,2,2\n")),
    "non-numeric cell": (*learning("b.csv:4", "column 2", "'abc' is not a number"),
                         with_demos("t,x,y\n0,1,2\n1,2,3\n2,abc,4\n")),
    "ragged row": (*learning("b.csv:3", "2 cells"), with_demos("t,x,y\n0,1,2\n1,2\n2,3,4\n")),
    "columns differ": (*learning("b.csv", "z not in a.csv"),
                       with_demos("t,x,z\n0,1,2\n1,2,3\n2,3,4\n")),
    "column missing": (*learning("b.csv", "missing column(s) y"), with_demos("t,x\n0,1\n1,2\n2,3\n")),
    "time not increasing": (*learning("b.csv:4", "does not increase"),
                            with_demos("t,x,y\n0,1,2\n1,2,3\n1,3,4\n")),
    "no header": (*learning("b.csv:1", "is a number"), with_demos("0,1,2\n1,2,3\n2,3,4\n")),
    "ANSI escape in a name": (*learning("a.csv:1", "'x\\x1b[31m'", "control character U+001B",
                                        "<ee>_rel_<axis>"),
                              demos(a=TIMED.format(header="t,x\x1b[31m,y"),
                                    b=TIMED.format(header="t,x\x1b[31m,y"))),
    "newline in a name": (*learning("a.csv:1", "control character U+000A"),
                          demos(a=TIMED.format(header='t,"x\ny",z'),
                                b=TIMED.format(header='t,"x\ny",z'))),
    "timestamps in ms": (*learning("b.csv", "0.1 s of rate_hz = 10", "t is in seconds"),
                         demos(a=GOOD, b=IN_MS, signals_toml="rate_hz = 10\n")),
    "one stray time": (*learning("b.csv", "t spans 1e+09 s", "t is in seconds"),
                       demos(a=GOOD, b="t,x,y\n0,1,2\n0.1,1.5,2\n0.2,2,2.5\n1e9,2.5,3\n",
                             signals_toml="rate_hz = 10\n")),
    "huge CSV": (*learning("b.csv", "64 MiB", "refused unread"), _huge),
    "no signals.toml": (*learning("signals.toml", "missing", "--no-signals-toml"),
                        demos(a=GOOD, b=GOOD)),
    "name outside its group's grammar": (
        *learning("signals.toml", "signals.r_hand_relx", "group 'relative'",
                  "<ee>_rel_<axis> or <ee>_rel_<object>_<axis>"),
        demos(a=TIMED.format(header="t,r_hand_relx,y"), b=TIMED.format(header="t,r_hand_relx,y"),
              signals_toml='rate_hz = 10\n[signals.r_hand_relx]\ngroup = "relative"\n')),
    # --- learn: signals.toml ----------------------------------------------------------------
    "malformed signals.toml": (*learning("signals.toml", "malformed TOML"),
                               with_demos(GOOD, "[signals.x\n")),
    "signals.toml not UTF-8": (*learning("signals.toml", "not UTF-8"),
                               with_demos(GOOD, '[signals.x]\ngroup = "\xe9"\n'.encode("latin-1"))),
    "zero range": (*learning("signals.toml", "signals.x.range must be > 0"),
                   with_demos(GOOD, "[signals.x]\nrange = 0\n")),
    "negative resolution": (*learning("signals.toml", "signals.y.resolution must be > 0"),
                            with_demos(GOOD, "[signals.y]\nresolution = -0.1\n")),
    "range not a number": (*learning("signals.toml", "finite number"),
                           with_demos(GOOD, '[signals.x]\nrange = "big"\n')),
    "unknown group": (*learning("signals.toml", "'leg' is not one of"),
                      with_demos(GOOD, '[signals.x]\ngroup = "leg"\n')),
    "unknown signal": (*learning("signals.toml", "no CSV has"),
                       with_demos(GOOD, "[signals.q]\nrange = 1\n")),
    # --- learn: flags and the output ----------------------------------------------------------
    "max-states 0": (["learn", "{d}/demos", "--out", "{d}/m.model", "--max-states", "0"],
                     ["--max-states", "must be >= 1"], with_demos(GOOD)),
    "out folder missing": (*learning("{d}/nowhere", "does not exist", out="{d}/nowhere/m.model"),
                           with_demos(GOOD)),
    "out is a folder": (*learning("{d}/demos", "is a folder", out="{d}/demos"), with_demos(GOOD)),
    # --- inspect / score: model files and the scored CSV ---------------------------------------
    "no such model": (["inspect", "{d}/m.model"], ["m.model", "no such model file"],
                      lambda d: None),
    "truncated model": (["inspect", "{d}/m.model"], ["m.model", "truncated or corrupted"],
                        model_file(lambda b: b[: len(b) // 2])),
    "model of another format": (["inspect", "{d}/m.model"], ["m.model", "not an oc-imitation"],
                                model_file(lambda b: b"t,x\n0,1\n")),
    "model of another version": (["inspect", "{d}/m.model"], ["m.model", "version 99", "re-run"],
                                 model_file(member=_version)),
    "model with inconsistent arrays": (["inspect", "{d}/m.model"], ["m.model", "do not agree"],
                                       _inconsistent),
    "model without W(t)": (["inspect", "{d}/m.model"], ["m.model", "phase_means", "re-run"],
                           _without_weights_over_time),
    "corrupted model": (["score", "{d}/m.model", "{d}/one.csv"], ["m.model", "checksum mismatch"],
                        model_file(member=_tamper)),
    "score a CSV with other columns": (
        ["score", "{d}/m.model", "{d}/x.csv"], ["x.csv", "missing column", "the model reads"],
        lambda d: (model_file()(d), (d / "x.csv").write_text(GOOD))),
    "score a CSV with NaN": (["score", "{d}/m.model", "{d}/x.csv"], ["x.csv:3", "not finite"],
                             lambda d: (model_file()(d), (d / "x.csv").write_text(_with_nan()))),
    "score a missing CSV": (["score", "{d}/m.model", "{d}/none.csv"], ["none.csv", "no such file"],
                            model_file()),
    "score a FIFO": (["score", "{d}/m.model", "{d}/f.csv"], ["f.csv", "not a regular file"], _fifo),
    "model whose rate_hz is NaN": (["inspect", "{d}/m.model"],
                                   ["m.model", "rate_hz", "must be a finite number > 0"],
                                   _model_meta(rate_hz=float("nan"))),
    "model with a control character in a name": (
        ["inspect", "{d}/m.model"], ["m.model", "control character U+001B"],
        lambda d: _model_meta(signals=[{**s, "name": s["name"] + "\x1b]0;x\x07"} if k == 0 else s
                                        for k, s in enumerate(read_model_file(GOOD_MODEL)[1]
                                                              ["signals"])])(d)),
    # --- reproduce: flags ------------------------------------------------------------------------
    "object given twice": ([*REPRODUCE, "--object", "cup=0,0,0", "--object", "cup=0.1,0,0"],
                           ["--object", "cup given twice"], model_file()),
    "object position in mm": ([*REPRODUCE, "--object", "pan=600,-120,-30"],
                              ["--object", "pan is 613 m from the robot's base",
                               "positions are in metres"], model_file()),
    "reproduce into the working folder": ([*REPRODUCE[:-1], "."], [".", "is the working folder"],
                                          model_file()),
    "reproduce into a folder of other files": (
        REPRODUCE, ["out", "'notes.txt'", "not an output", "replaced whole"],
        lambda d: (model_file()(d), (d / "out").mkdir(), (d / "out" / "notes.txt").write_text("mine"))),
    # --- recognize: several CSVs against several models ----------------------------------------
    "recognize without models": (["recognize", "{d}/one.csv"], ["--models"], model_file()),
    "recognize with an empty --models": (["recognize", "{d}/one.csv", "--models"],
                                         ["--models", "expected at least one"], model_file()),
    "recognize a CSV with other columns": (
        ["recognize", "{d}/one.csv", "{d}/x.csv", "--models", "{d}/m.model"],
        ["x.csv", "missing column", "the model reads"],
        lambda d: (model_file()(d), (d / "x.csv").write_text(GOOD))),
    "recognize a folder": (["recognize", "{d}", "--models", "{d}/m.model"],
                           ["{d}", "is a folder"], model_file()),
    "recognize with a corrupt model": (["recognize", "{d}/one.csv", "--models", "{d}/m.model"],
                                       ["m.model", "checksum mismatch"], model_file(member=_tamper)),
    "recognize with a model given twice": (
        ["recognize", "{d}/one.csv", "--models", "{d}/m.model", "{d}/m.model"],
        ["m.model", "given twice"], model_file()),
    # --- run: task names and configs ----------------------------------------------------------
    "unknown task": (["run", "no-such-task", "--out", "{d}/out"], ["no-such-task", "no such task",
                                                                   "fondue"], lambda d: None),
    "config not found": (RUN, ["task.toml", "task config not found"], lambda d: None),
    "config not TOML": (RUN, ["task.toml", "malformed TOML"], config("task = \n")),
    "config not UTF-8": (RUN, ["task.toml", "not UTF-8"], config('task = "fondu\xe9"\n')),
    "config without [robot]": (RUN, ["task.toml", "[robut]", "unknown section",
                                      "did you mean [robot]?"],
                               config(fondue("[robot]", "[robut]"))),
    "config names a missing URDF": (RUN, ["task.toml", "[robot] urdf", "missing.urdf", "no URDF"],
                                    config(fondue('urdf = "hoap2"', 'urdf = "missing.urdf"'))),
    "URDF does not parse": (RUN, ["task.toml", "arm.urdf:1", "does not parse"],
                            config(fondue('urdf = "hoap2"', 'urdf = "arm.urdf"'), "<robot name=")),
    "URDF of a billion laughs": (RUN, ["task.toml", "arm.urdf", "not well-formed XML",
                                       "amplification"],
                                 config(fondue('urdf = "hoap2"', 'urdf = "arm.urdf"'), LAUGHS)),
    "URDF with an external entity": (RUN, ["task.toml", "arm.urdf:3", "not well-formed XML",
                                           "external entity"],
                                     config(fondue('urdf = "hoap2"', 'urdf = "arm.urdf"'), XXE)),
    "URDF lacks an end effector": (RUN, ["task.toml", "arm.urdf", "no frame named 'l_hand'"],
                                   config(fondue('urdf = "hoap2"', 'urdf = "arm.urdf"'),
                                          HOAP2.replace('"l_hand"', '"l_paw"'))),
    "unknown solver flag": ([*RUN, "--solver", "gurobi"], ["--solver", "unknown backend 'gurobi'",
                                                           "daqp"], config(FONDUE)),
    "unknown weights flag": ([*RUN, "--weights", "sometimes"],
                             ["--weights", "invalid choice: 'sometimes'"], config(FONDUE)),
    "unknown weights in config": (RUN, ["task.toml", "[reproduction] weights", "'sometimes'",
                                        "time-varying"],
                                  config(fondue('backend = "daqp"',
                                                'backend = "daqp"\nweights = "sometimes"'))),
    "pick-place with one pad": (["run", "{d}/task.toml", "--out", "{d}/out"],
                                ["task.toml", "[objects]", "needs 2 objects"],
                                lambda d: (d / "task.toml").write_text(
                                    _one_pad((problems_dir() / "pick-place.toml").read_text()))),
    "unknown solver in config": (RUN, ["task.toml", "[reproduction] backend", "'magic'"],
                                 config(fondue('backend = "daqp"', 'backend = "magic"'))),
    "object position of two numbers": (
        RUN, ["task.toml", "[objects.pan] position", "expected 3 numbers"],
        config(fondue("position = [0.06, -0.12, -0.03]", "position = [0.06, -0.12]"))),
    "simulator parameter of text": (
        RUN, ["task.toml", "[simulator.params] radius", "expected a number"],
        config(fondue("radius = 0.02", 'radius = "a"'))),
    "simulator posture of an unknown joint": (
        RUN, ["task.toml", "[simulator.params] posture", "'r_wrist' is not a joint"],
        config(fondue("posture = { r_sfe = 50", "posture = { r_wrist = 50"))),
    "unknown simulator parameter": (
        RUN, ["task.toml", "[simulator.params] spin", "unknown parameter"],
        config(fondue("radius = 0.02", "spin = 0.02"))),
    "simulator posture missing": (
        RUN, ["task.toml", "[simulator.params]", "missing posture"],
        config(fondue("posture = {", "# posture = {"))),
    "object position of text": (
        RUN, ["task.toml", "[objects.pan] position", "expected 3 numbers"],
        config(fondue("position = [0.06, -0.12, -0.03]", 'position = ["a", "b", "c"]'))),
    "run out is a file": (["run", "{d}/task.toml", "--out", "{d}/task.toml"],
                          ["task.toml", "not a folder"], config(FONDUE)),
}.items()}

GOOD_MODEL = Path()
GOOD_MODEL_CSV = Path()


def _with_nan() -> str:
    """The good model's first demonstration with a NaN in its second row (file line 3)."""
    lines = GOOD_MODEL_CSV.read_text().splitlines()
    cells = lines[2].split(",")
    lines[2] = ",".join([cells[0], "nan", *cells[2:]])
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def good_model(tmp_path_factory) -> Path:
    """The good model (learnt from 3 synthetic demonstrations) that the model cases edit."""
    global GOOD_MODEL, GOOD_MODEL_CSV
    shared = tmp_path_factory.mktemp("good")
    save_demo_folder(synthetic_set(seed=1, n_demos=3), shared / "demos")
    GOOD_MODEL, GOOD_MODEL_CSV = shared / "good.model", shared / "demos" / "demo_000.csv"
    learn(load_demo_folder(shared / "demos"), max_states=3).save(GOOD_MODEL)
    return GOOD_MODEL


def _prepare(name: str, d: Path) -> tuple[list[str], set[Path]]:
    """The case's inputs built in ``d``: its argv, and the files in ``d`` before the command."""
    CASES[name].build(d)
    return [a.replace("{d}", str(d)) for a in CASES[name].argv], set(d.rglob("*"))


def _check(name: str, d: Path, code: int, out: str, err: str, before: set[Path]) -> None:
    assert code == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith("oc-imitation") and out == ""
    for needle in CASES[name].needles:
        assert needle.replace("{d}", str(d)) in err, err
    after = set(d.rglob("*"))
    assert after == before, f"left behind: {sorted(str(p.relative_to(d)) for p in after - before)}"


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_is_one_clear_line_and_exit_code_2(good_model, tmp_path, monkeypatch, capfd, name):
    d = tmp_path / "case"
    d.mkdir()
    argv, before = _prepare(name, d)
    monkeypatch.chdir(d)  # a relative path a command might write to lands where it is checked
    _check(name, d, *in_process(capfd, *argv), before)


#: One case per command and per way of failing (a missing folder, a damaged file, argparse's
#: usage error, a config error found after the heavy imports), through the console script.
CONSOLE_CASES = ["empty folder", "truncated model", "unknown weights flag",
                 "URDF lacks an end effector"]


@pytest.fixture(scope="module")
def console_results(good_model, tmp_path_factory) -> dict:
    """The :data:`CONSOLE_CASES` run concurrently, each in its own ``oc-imitation`` process."""
    prepared = {}
    for name in CONSOLE_CASES:
        d = tmp_path_factory.mktemp("console")
        prepared[name] = d, *_prepare(name, d)
    with ThreadPoolExecutor(max_workers=2) as pool:
        procs = dict(zip(prepared, pool.map(lambda v: console(*v[1], cwd=v[0]), prepared.values())))
    return {name: (d, procs[name], before) for name, (d, _, before) in prepared.items()}


@pytest.mark.parametrize("name", CONSOLE_CASES)
def test_the_console_script_exits_2_with_one_line(console_results, name):
    d, proc, before = console_results[name]
    _check(name, d, proc.returncode, proc.stdout, proc.stderr, before)


def test_the_table_covers_every_command():
    commands = {c.argv[0] for c in CASES.values()}
    assert commands == {"learn", "inspect", "score", "recognize", "run", "reproduce"}


def test_without_signals_toml_every_guess_is_printed(tmp_path, capfd):
    """``--no-signals-toml`` learns the folder and prints the rate and each signal's guess."""
    demo_set = synthetic_set(seed=1, n_demos=3)
    save_demo_folder(demo_set, tmp_path / "demos")
    (tmp_path / "demos" / "signals.toml").unlink()
    ran = in_process(capfd, "learn", str(tmp_path / "demos"), "--out", str(tmp_path / "m.model"),
                     "--max-states", "2", "--no-signals-toml")
    assert ran.returncode == 0, ran.stderr
    lines = ran.stderr.strip().splitlines()
    assert "guessed rate_hz = " in lines[0]
    assert [line.split("guessed ")[1].split(":")[0] for line in lines[1:]] == demo_set.names
    assert all("group other, range" in line for line in lines[1:])
