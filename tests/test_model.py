"""TaskModel: weights, representations, degenerate data, save/load integrity and determinism."""

from __future__ import annotations

import json
import zipfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from oc_imitation import TaskModel, learn
from oc_imitation.demonstrations import Demonstration, DemonstrationSet, Signal
from oc_imitation.encoding.retrieval import reference_demonstration
from oc_imitation.exceptions import DemonstrationError, ModelFileError
from oc_imitation.modelfields import DIMENSIONS, FIELDS
from oc_imitation.modelfile import VERSION, read_model_file, write_model_file
from oc_imitation.preprocessing.timenorm import resampled_stack
from tests.support.synthetic_demos import NAMES, shapes, synthetic_set, warp, with_columns


@pytest.fixture(scope="module")
def fitted():
    ds = synthetic_set(seed=0)
    return ds, learn(ds, random_state=0)


def test_weights_reported_for_dropped_signals_but_zero_in_controller(fitted):
    ds, m = fitted
    rnd = [NAMES.index("rnd_a"), NAMES.index("rnd_b")]
    assert not m.kept_[rnd].any()
    np.testing.assert_array_equal(m.controller_weights_[rnd], 0.0)
    np.testing.assert_array_equal(m.controller_weights_[m.kept_], m.weights_[m.kept_])
    # the HMM encodes the kept signals' principal components; retrieval reads them back
    assert m.space_.projection.shape[0] == int(m.kept_.sum()) == m.state_means_.shape[1]
    assert m.hmm_.n_features == m.space_.projection.shape[1] <= int(m.kept_.sum())


def test_retrieve_covers_every_signal(fitted):
    ds, m = fitted
    n = int(round(np.mean(ds.lengths)))
    traj = m.retrieve(n)
    assert traj.shape == (n, len(NAMES)) and np.all(np.isfinite(traj))
    mean = resampled_stack([d.values for d in ds.demos], n).mean(axis=0)
    # Dropped signals follow the time-normalised mean; kept ones are regenerated from one
    # Viterbi path, the reference demonstration's, so they follow that demonstration's timing.
    rnd = [NAMES.index("rnd_a"), NAMES.index("rnd_b")]
    np.testing.assert_allclose(traj[:, rnd], mean[:, rnd], atol=1e-12)
    demos = resampled_stack([d.values for d in ds.demos], n)
    ref = reference_demonstration(m.hmm_, m.space_, [d.values[:, m.kept_] for d in ds.demos])
    rmse = np.sqrt(np.mean((traj[:, :2] - demos[ref][:, :2]) ** 2))
    assert rmse < 0.4 * np.std(demos[ref][:, :2])
    # ... and the invariant curves' shape: every point near the unwarped curve
    target = shapes(np.linspace(0, 1, 400))
    gap = np.linalg.norm(traj[:, None, :2] - target[None], axis=2).min(axis=1)
    assert gap.max() < 0.3


def test_cyclic_gesture_keeps_its_amplitude():
    """Three circles per demonstration, warped differently: averaging the demonstrations at equal
    normalised time would shrink the circles; one Viterbi path keeps them (Sec. 2.2)."""
    rng = np.random.default_rng(4)
    demos = []
    for _ in range(5):
        n = int(rng.integers(130, 170))
        s = warp(np.linspace(0.0, 1.0, n), rng.uniform(-0.3, 0.3))
        phi = 2 * np.pi * 3 * s
        values = np.column_stack([np.cos(phi), np.sin(phi)]) + rng.normal(0.0, 0.01, (n, 2))
        demos.append(Demonstration(np.arange(n) / 15.0, values))
    ds = DemonstrationSet(tuple(Signal(f"c{k}", "other", 2.5, 0.02) for k in range(2)), demos, 15.0)
    m = learn(ds, random_state=0)
    traj = m.retrieve(150)
    radius = np.linalg.norm(traj - traj.mean(axis=0), axis=1)
    averaged = resampled_stack([d.values for d in demos], 150).mean(axis=0)
    assert np.median(radius) > 0.7  # circles of radius 1, cut by PCHIP through the state means
    assert np.median(radius) > 1.5 * np.median(np.linalg.norm(averaged, axis=1))
    # still three turns: the angle winds about 3 x 2 pi
    turns = np.abs(np.unwrap(np.arctan2(traj[:, 1], traj[:, 0]))[[0, -1]] @ [-1, 1]) / (2 * np.pi)
    assert 2.5 < turns < 3.5


def test_save_load_identical(fitted, tmp_path):
    ds, m = fitted
    m.save(tmp_path / "m.npz")
    back = TaskModel.load(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.weights_, m.weights_)
    np.testing.assert_array_equal(back.kept_, m.kept_)
    np.testing.assert_array_equal(back.variability_, m.variability_)
    assert [back.score(d) for d in ds.demos] == [m.score(d) for d in ds.demos]
    assert back.threshold_ == m.threshold_ and back.bic_ == m.bic_
    np.testing.assert_array_equal(back.retrieve(77), m.retrieve(77))
    np.testing.assert_array_equal(back.retrieve_object_motion(77), m.retrieve_object_motion(77))
    assert json.dumps(back.summary()) == json.dumps(m.summary())


def test_same_data_and_seed_give_the_same_bytes(tmp_path):
    ds = synthetic_set(seed=7, n_demos=3)
    learn(ds, random_state=3).save(tmp_path / "a.npz")
    learn(ds, random_state=3).save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()


def _rewrite(src, dst, edit):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info, edit(info.filename, zin.read(info.filename)))


def test_bad_model_files(fitted, tmp_path):
    _, m = fitted
    good = tmp_path / "m.npz"
    m.save(good)
    raw = good.read_bytes()
    cases = {
        "truncated": raw[: len(raw) // 2],
        "empty": b"",
        "csv": b"t,x\n0,1\n",
    }
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
    np.savez(tmp_path / "foreign.npz", a=np.zeros(3))
    _rewrite(good, tmp_path / "v99", lambda n, b: b.replace(f'"version": {VERSION}'.encode(),
                                                            b'"version": 99')
             if n == "meta.json" else b)
    _rewrite(good, tmp_path / "tampered", lambda n, b: b[:-8] + np.float64(0.5).tobytes()
             if n == "weight.npy" else b)
    expect = {"truncated": "truncated or corrupted", "empty": "not an oc-imitation model",
              "csv": "not an oc-imitation model", "foreign.npz": "not an oc-imitation model",
              "v99": "version 99", "tampered": "checksum mismatch"}
    for name, message in expect.items():
        with pytest.raises(ModelFileError, match=message) as err:
            TaskModel.load(tmp_path / name)
        assert err.value.path.endswith(name)
    with pytest.raises(ModelFileError, match="no such model file"):
        TaskModel.load(tmp_path / "absent.npz")


def test_failed_save_leaves_previous_file(fitted, tmp_path, monkeypatch):
    _, m = fitted
    path = tmp_path / "m.npz"
    path.write_bytes(b"old")
    import oc_imitation.modelfile as mf

    monkeypatch.setattr(mf.np.lib.format, "write_array",
                        lambda *a, **k: (_ for _ in ()).throw(OSError("disk full")))
    with pytest.raises(OSError):
        m.save(path)
    assert path.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]


# -- the field table (oc_imitation/modelfields.py) ----------------------------------------

ROOT = Path(__file__).resolve().parents[1]
ARRAYS = [f for f in FIELDS if not f.in_meta]
METAS = [f for f in FIELDS if f.in_meta]


@pytest.fixture(scope="module")
def saved(fitted, tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "m.npz"
    fitted[1].save(path)
    return read_model_file(path)


def _load_edited(tmp_path, arrays, meta):
    path = tmp_path / "edited.npz"
    write_model_file(path, arrays, {k: v for k, v in meta.items()
                                    if k not in ("format", "version", "checksum")})
    return TaskModel.load(path)


def test_the_file_holds_the_table_and_nothing_else(saved):
    arrays, meta = saved
    assert sorted(arrays) == sorted(f.name for f in ARRAYS)
    assert sorted(set(meta) - {"format", "version", "checksum"}) == sorted(f.name for f in METAS)
    dtypes = {"float": "f", "scalar": "f", "int": "i", "bool": "b"}
    for f in ARRAYS:
        assert arrays[f.name].dtype.kind == dtypes[f.kind] and arrays[f.name].ndim == len(f.shape)
    assert max(f.since for f in FIELDS) <= VERSION
    assert {d for f in FIELDS for d in f.shape if isinstance(d, str)} == set(DIMENSIONS)


def test_a_v5_file_is_refused_with_the_version_and_what_to_do():
    """tests/data/model_v5.npz was written by TaskModel.save before FIELDS existed; version 6
    (issue 15) retrieves W(t) on the task's phases, which a v5 file does not carry."""
    old = ROOT / "tests" / "data" / "model_v5.npz"
    with pytest.raises(ModelFileError, match="version 5") as err:
        TaskModel.load(old)
    assert f"reads version {VERSION}" in err.value.message and "re-run" in err.value.message


def _checked_elsewhere(dim):
    """Whether growing one axis of ``dim`` must make the file disagree with itself: another
    entry has it, or it is fixed, or a value in the file sets it."""
    uses = Counter(d for f in FIELDS for d in f.shape)
    return isinstance(dim, int) or uses[dim] > 1 or dim in ("n_states", "n_kept", "n_motion", "n_dropped")


@pytest.mark.parametrize("name, axis", [(f.name, axis) for f in ARRAYS
                                        for axis, dim in enumerate(f.shape)
                                        if _checked_elsewhere(dim)])
def test_an_array_grown_along_any_checked_axis_is_refused(saved, tmp_path, name, axis):
    arrays, meta = saved
    a = arrays[name]
    grown = np.concatenate([a, np.take(a, [-1], axis=axis)], axis=axis)
    with pytest.raises(ModelFileError, match="malformed content") as err:
        _load_edited(tmp_path, {**arrays, name: grown}, meta)
    assert repr(name) in err.value.message and "re-run" in err.value.message


@pytest.mark.parametrize("field", FIELDS, ids=lambda f: f.name)
def test_a_missing_entry_is_refused_by_name_or_read_as_its_default(saved, tmp_path, field):
    arrays, meta = saved
    arrays = {k: v for k, v in arrays.items() if k != field.name}
    meta = {k: v for k, v in meta.items() if k != field.name}
    if field.default is None:
        with pytest.raises(ModelFileError, match=f"no .*'{field.name}', stored since format "
                           f"version {field.since}"):
            _load_edited(tmp_path, arrays, meta)
    else:
        value = getattr(_load_edited(tmp_path, arrays, meta), field.attribute)
        assert value.shape == saved[0][field.name].shape and np.all(value == field.default) \
            or np.all(np.isnan(value)) and np.isnan(field.default)


WRONG = {"float": np.complex128, "scalar": np.complex128, "int": np.float64, "bool": np.int8,
         "number": "1.5", "integer": 2.5, "texts": [1], "signals": [{"no": "spec"}],
         "representations": [{"hand": "r"}], "params": ["max_states"]}


@pytest.mark.parametrize("field", FIELDS, ids=lambda f: f.name)
def test_an_entry_of_another_kind_is_refused_by_name(saved, tmp_path, field):
    arrays, meta = saved
    if field.in_meta:
        meta = {**meta, field.name: WRONG[field.kind]}
    else:
        arrays = {**arrays, field.name: arrays[field.name].astype(WRONG[field.kind])}
    with pytest.raises(ModelFileError, match=f"'{field.name}'"):
        _load_edited(tmp_path, arrays, meta)


@pytest.mark.parametrize("name, value, message", [
    ("key_state", lambda a: a + 100, "must be state indices"),
    ("key_lengths", lambda a: a - 1, "lengths summing to"),
    ("space_residual_var", lambda a: 0 * a, "must be > 0"),
    ("offset_dof", lambda a: -a, "must be > 0"),
    ("transmat", lambda a: 0.5 * a, "rows must sum to 1"),
])
def test_values_breaking_a_rule_are_refused(saved, tmp_path, name, value, message):
    arrays, meta = saved
    with pytest.raises(ModelFileError, match=message):
        _load_edited(tmp_path, {**arrays, name: value(arrays[name])}, meta)


def test_formats_page_lists_the_table():
    from tests.support.docs import doctables, includes
    rows = [line for line in doctables().model_fields_table().splitlines()
            if line.startswith("| `") and line.count("|") == 7]
    expected = []
    for f in FIELDS:
        shape = "(" + ", ".join(map(str, f.shape)) + ")" if f.shape else ""
        where = "`meta.json`" if f.in_meta else "`.npy`"
        expected.append(f"| `{f.name}` | {where} | {f.kind} | {shape} | {f.since} | `{f.attribute}` |")
    assert rows == expected
    assert includes("formats.md", "model_fields.inc")


def test_relative_representation_chosen_when_more_invariant():
    """Sec. 3: the hand moves with a displaced object, so its relative path is the invariant."""
    base = synthetic_set(seed=2, n_demos=4)
    rng = np.random.default_rng(2)
    offsets = rng.normal(0, 0.3, size=(4, 2))
    sig = [Signal("r_hand_x", "hand", 2.5, 0.02), Signal("r_hand_y", "hand", 2.5, 0.02),
           Signal("r_hand_rel_x", "relative", 2.5, 0.02), Signal("r_hand_rel_y", "relative", 2.5, 0.02)]

    def columns(k, d):
        rel = shapes(warp(np.linspace(0, 1, d.n_samples), 0.1 * k)) * 0.5
        return np.column_stack([rel + offsets[k], rel])

    m = learn(with_columns(base, sig, columns))
    (rep,) = m.representations_
    assert rep.hand == "r_hand" and rep.chosen == "relative"
    names = [s.name for s in m.signals_]
    assert m.controller_weights_[names.index("r_hand_x")] == 0.0
    assert m.controller_weights_[names.index("r_hand_rel_x")] > 0.5


def test_degenerate_data_learns_without_nan():
    rng = np.random.default_rng(1)
    demos = []
    for k in range(4):
        n = 10 + k  # very short
        s = np.linspace(0, 1, n)
        cols = [np.full(n, 7.0)]  # never changes
        cols += [np.sin(2 * np.pi * s + j) * 10.0 ** (j % 7 - 3) for j in range(33)]  # 1e-3 .. 1e3
        demos.append(Demonstration(s, np.column_stack(cols) + rng.normal(0, 1e-6, (n, 34))))
    signals = (Signal("c", range=1.0, resolution=0.01),) + tuple(
        Signal(f"s{j}", range=2.5 * 10.0 ** (j % 7 - 3), resolution=0.01 * 10.0 ** (j % 7 - 3))
        for j in range(33))
    m = learn(DemonstrationSet(signals, demos))
    assert m.weights_[0] == 1.0
    assert 1 <= m.n_states_ <= 5
    summary = json.dumps(m.summary())
    assert "NaN" not in summary and "Infinity" not in summary
    assert np.all(np.isfinite(m.retrieve(20))) and np.isfinite(m.score(demos[0]))


def test_nothing_to_imitate_is_a_clear_error():
    rng = np.random.default_rng(0)
    demos = [Demonstration(np.arange(50.0), rng.uniform(-1, 1, (50, 2))) for _ in range(3)]
    with pytest.raises(DemonstrationError, match="all weights < 0.1"):
        learn(DemonstrationSet((Signal("a", range=2.0, resolution=0.01),
                                Signal("b", range=2.0, resolution=0.01)), demos))
    with pytest.raises(DemonstrationError, match="at least 2"):
        learn(DemonstrationSet((Signal("a"), Signal("b")), demos[:1]))
