"""Fuzzed inputs (issue 6): a few hundred seeded mutations of a good demonstration CSV (byte
flips, truncations, duplicated and dropped rows, inserted junk) and of a model file. Each must
either load with finite values and increasing times or fail with a clean one-line
:class:`~oc_imitation.exceptions.InputError` naming the file; nothing else may escape.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from oc_imitation import TaskModel, learn
from oc_imitation.demonstrations import Signal, load_demo_csv, load_demo_folder
from oc_imitation.exceptions import DemonstrationError, ModelFileError
from tests.support.synthetic_demos import synthetic_set

GOOD = "t,a,b\n" + "".join(f"{i / 15:.4f},{np.sin(i / 5):.5f},{i % 7}\n" for i in range(40))
JUNK = [b"nan", b"inf", b"-", b"1e999", b"\x00", b"\xff\xfe", b'"', b",,", b"\r", b"  ", b"1,2,3,4"]


def mutate(raw: bytes, rng: np.random.Generator, kind: int) -> bytes:
    """One seeded mutation of ``raw`` of the given kind (0 .. 4)."""
    data = bytearray(raw)
    if kind == 0:  # random byte flips
        for _ in range(rng.integers(1, 6)):
            data[rng.integers(len(data))] = int(rng.integers(256))
        return bytes(data)
    if kind == 1:  # truncation anywhere, also inside a row or the header
        return bytes(data[: rng.integers(len(data))])
    lines = raw.split(b"\n")
    i = int(rng.integers(1, len(lines) - 1))
    if kind == 2:  # a duplicated row (repeated time stamp)
        return b"\n".join(lines[: i + 1] + [lines[i]] + lines[i + 1:])
    if kind == 3:  # rows dropped, down to none
        keep = rng.random(len(lines)) < rng.uniform(0, 1)
        keep[0] = True
        return b"\n".join(line for line, k in zip(lines, keep) if k)
    at = int(rng.integers(len(data)))  # junk inserted somewhere
    return bytes(data[:at] + JUNK[int(rng.integers(len(JUNK)))] + data[at:])


def _check_loaded(demos) -> None:
    for d in demos:
        assert np.all(np.isfinite(d.values)) and np.all(np.isfinite(d.t))
        assert np.all(np.diff(d.t) > 0) and d.n_samples >= 3


def _check_error(exc: Exception, path: Path) -> None:
    assert str(path) in str(exc), exc
    assert "\n" not in str(exc) and "\r" not in str(exc), repr(str(exc))


def test_mutated_csvs_in_a_folder_load_or_fail_cleanly(tmp_path):
    rng = np.random.default_rng(0)
    d = tmp_path / "demos"
    d.mkdir()
    (d / "a.csv").write_text(GOOD)
    outcomes = {"loaded": 0, "error": 0}
    for trial in range(300):
        (d / "b.csv").write_bytes(mutate(GOOD.encode(), rng, trial % 5))
        try:
            ds = load_demo_folder(d)
        except DemonstrationError as exc:
            _check_error(exc, d)
            outcomes["error"] += 1
            continue
        _check_loaded(ds.demos)
        assert ds.names == ["a", "b"]
        outcomes["loaded"] += 1
    # both branches really ran: the mutations are neither all harmless nor all fatal
    assert outcomes["loaded"] > 30 and outcomes["error"] > 30, outcomes


def test_mutated_single_csvs_load_or_fail_cleanly(tmp_path):
    """The ``score`` path: one CSV against known signals (extra columns allowed)."""
    rng = np.random.default_rng(1)
    signals = (Signal("a"), Signal("b"))
    path = tmp_path / "one.csv"
    errors = 0
    for trial in range(150):
        path.write_bytes(mutate(GOOD.encode(), rng, trial % 5))
        try:
            demo = load_demo_csv(path, signals)
        except DemonstrationError as exc:
            _check_error(exc, path)
            errors += 1
            continue
        _check_loaded([demo])
    assert 0 < errors < 150


@pytest.fixture(scope="module")
def good_model(tmp_path_factory) -> tuple[TaskModel, bytes]:
    path = tmp_path_factory.mktemp("model") / "m.model"
    learn(synthetic_set(seed=4, n_demos=3), max_states=3).save(path)
    return TaskModel.load(path), path.read_bytes()


def test_mutated_model_files_load_or_fail_cleanly(tmp_path, good_model):
    original, model_bytes = good_model
    rng = np.random.default_rng(2)
    path = tmp_path / "m.model"
    errors = 0
    for trial in range(60):
        data = bytearray(model_bytes)
        if trial % 2:
            data = data[: rng.integers(len(data))]
        else:
            for _ in range(rng.integers(1, 4)):
                data[rng.integers(len(data))] ^= 1 << int(rng.integers(8))
        path.write_bytes(bytes(data))
        try:
            model = TaskModel.load(path)
        except ModelFileError as exc:
            _check_error(exc, path)
            errors += 1
            continue
        # a flip that the checksum and ZIP's CRC-32 do not see (in a ZIP header) may still
        # load: it must then be the same model
        assert model.summary() == original.summary() and model.signals_ == original.signals_
        np.testing.assert_array_equal(model.retrieve(10), original.retrieve(10))
    assert errors > 40
