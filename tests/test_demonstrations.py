"""Demo folders, single CSVs, the LASA loader and atomic writes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from oc_imitation.demonstrations import load_demo_csv, load_demo_folder, load_lasa, save_demo_folder
from oc_imitation.demonstrations.sensors import DEFAULT_RESOLUTION_FRACTION
from oc_imitation.exceptions import DemonstrationError
from oc_imitation.fileio import atomic_path, atomic_write_text
from tests.support.synthetic_demos import synthetic_set


def _folder(tmp_path: Path, files: dict[str, str | bytes]) -> Path:
    d = tmp_path / "demos"
    d.mkdir()
    for name, content in files.items():
        (d / name).write_bytes(content.encode() if isinstance(content, str) else content)
    return d


GOOD = "t,x,y\n0,1,2\n0.1,1.5,2\n0.2,2,2.5\n0.3,2.5,3\n"


def test_save_load_round_trip_is_exact(tmp_path):
    ds = synthetic_set(n_demos=3)
    save_demo_folder(ds, tmp_path / "out")
    back = load_demo_folder(tmp_path / "out")
    assert back.signals == ds.signals
    assert back.rate_hz == ds.rate_hz
    for a, b in zip(ds.demos, back.demos):
        np.testing.assert_array_equal(a.values, b.values)
        np.testing.assert_array_equal(a.t, b.t)


def test_defaults_for_signals_not_in_toml(tmp_path):
    other = "t,x,y\n0,3,2\n0.1,4,2\n0.2,5,2\n"
    d = _folder(tmp_path, {"a.csv": GOOD, "b.csv": other,
                           "signals.toml": '[signals.x]\ngroup = "joint"\nrange = 10\n'})
    ds = load_demo_folder(d)
    x, y = ds.signals
    assert (x.group, x.range, x.resolution) == ("joint", 10.0, 10.0 * DEFAULT_RESOLUTION_FRACTION)
    # y never changes: range falls back to 1.
    assert (y.group, y.range, y.resolution) == ("other", 1.0, DEFAULT_RESOLUTION_FRACTION)


def test_default_range_is_data_span_and_columns_reordered(tmp_path):
    d = _folder(tmp_path, {"a.csv": GOOD, "b.csv": "y,x\n0,-1\n1,9\n2,4\n"})
    ds = load_demo_folder(d)
    assert ds.signals[0].range == pytest.approx(10.0)  # x spans -1 .. 9 over both files
    np.testing.assert_array_equal(ds.demos[1].values[:, 0], [-1, 9, 4])
    np.testing.assert_allclose(ds.demos[1].t, np.arange(3) / 15.0)  # no t column: 15 Hz


def test_load_demo_csv_orders_columns_and_ignores_extras(tmp_path):
    ds = load_demo_folder(_folder(tmp_path, {"a.csv": GOOD, "b.csv": GOOD}))
    p = tmp_path / "one.csv"
    p.write_text("extra,y,t,x\n9,2,0,1\n9,3,1,4\n9,4,2,5\n")
    demo = load_demo_csv(p, ds.signals)
    np.testing.assert_array_equal(demo.values, [[1, 2], [4, 3], [5, 4]])
    p.write_text("t,y\n0,1\n1,2\n2,3\n")
    with pytest.raises(DemonstrationError, match="missing column.*x"):
        load_demo_csv(p, ds.signals)


BAD_FOLDERS = [
    ("empty folder", {}, "0 demonstration CSV", None),
    ("one demo", {"a.csv": GOOD}, "at least 2", None),
    ("binary", {"a.csv": GOOD, "b.csv": b"\x00\x01\x02PK\x03"}, "binary", None),
    ("latin-1", {"a.csv": GOOD, "b.csv": "t,x,y\n0,1,2\n1,2,3\n2,\xe9,4\n".encode("latin-1")},
     "UTF-8", 4),
    ("header only", {"a.csv": GOOD, "b.csv": "t,x,y\n"}, "header only", None),
    ("two samples", {"a.csv": GOOD, "b.csv": "t,x,y\n0,1,2\n1,2,3\n"}, "at least 3", None),
    ("nan", {"a.csv": GOOD, "b.csv": "t,x,y\n0,1,2\n1,nan,3\n2,2,2\n"}, "not finite", 3),
    ("inf", {"a.csv": GOOD, "b.csv": "t,x,y\n0,1,2\n1,2,3\n2,2,-inf\n"}, "not finite", 4),
    ("non-numeric", {"a.csv": GOOD, "b.csv": "t,x,y\n0,1,2\n1,2,3\n2,abc,4\n"},
     "column 2 \\('x'\\): 'abc' is not a number", 4),
    ("ragged row", {"a.csv": GOOD, "b.csv": "t,x,y\n0,1,2\n1,2\n2,3,4\n"}, "2 cells", 3),
    ("other columns", {"a.csv": GOOD, "b.csv": "t,x,z\n0,1,2\n1,2,3\n2,3,4\n"}, "z not in a.csv",
     None),
    ("missing column", {"a.csv": "t,x,y,z\n0,1,2,0\n1,2,3,0\n2,3,4,0\n", "b.csv": GOOD},
     "missing column.*z", None),
    ("extra column", {"a.csv": GOOD, "b.csv": "t,x,y,z\n0,1,2,0\n1,2,3,0\n2,3,4,0\n"},
     "not in a.csv", None),
    ("t not increasing", {"a.csv": GOOD, "b.csv": "t,x,y\n0,1,2\n1,2,3\n1,3,4\n"},
     "does not increase", 4),
    ("duplicate header", {"a.csv": GOOD, "b.csv": "t,x,x\n0,1,2\n1,2,3\n2,3,4\n"}, "twice", 1),
    ("no header", {"a.csv": GOOD, "b.csv": "0,1,2\n1,2,3\n2,3,4\n"}, "is a number", 1),
    ("malformed toml", {"a.csv": GOOD, "b.csv": GOOD, "signals.toml": "[signals.x\n"},
     "malformed TOML", None),
    ("zero range", {"a.csv": GOOD, "b.csv": GOOD, "signals.toml": "[signals.x]\nrange = 0\n"},
     "range must be > 0", None),
    ("negative resolution", {"a.csv": GOOD, "b.csv": GOOD,
                             "signals.toml": "[signals.x]\nresolution = -1\n"}, "> 0", None),
    ("text range", {"a.csv": GOOD, "b.csv": GOOD, "signals.toml": '[signals.x]\nrange = "big"\n'},
     "finite number", None),
    ("unknown group", {"a.csv": GOOD, "b.csv": GOOD, "signals.toml": '[signals.x]\ngroup = "leg"\n'},
     "not one of joint", None),
    ("unknown key", {"a.csv": GOOD, "b.csv": GOOD, "signals.toml": "[signals.x]\nunit = 1\n"},
     "unknown key", None),
    ("unknown signal", {"a.csv": GOOD, "b.csv": GOOD, "signals.toml": "[signals.q]\nrange = 1\n"},
     "no CSV has", None),
    ("resolution > range", {"a.csv": GOOD, "b.csv": GOOD,
                            "signals.toml": "[signals.x]\nrange = 1\nresolution = 2\n"},
     "exceeds range", None),
]


@pytest.mark.parametrize("files, message, line", [c[1:] for c in BAD_FOLDERS],
                         ids=[c[0] for c in BAD_FOLDERS])
def test_bad_folder_is_a_clear_error(tmp_path, files, message, line):
    d = _folder(tmp_path, files)
    with pytest.raises(DemonstrationError, match=message) as err:
        load_demo_folder(d)
    assert str(d) in err.value.path  # names the folder or the file in it
    assert err.value.line == line
    assert "\n" not in str(err.value)


def test_lasa_sshape(lasa_dir):
    ds = load_lasa("Sshape", n_samples=100)
    assert len(ds.demos) == 7 and ds.lengths == [100] * 7
    assert ds.names == ["x", "y"] and all(s.group == "hand" for s in ds.signals)
    span = np.ptp(ds.stacked(), axis=0)
    assert np.all((span > 20) & (span < 200))  # millimetres, not metres
    full = load_lasa("Sshape", n_demos=2)
    assert full.lengths == [1000, 1000]
    np.testing.assert_array_equal(full.demos[0].values[[0, -1]], ds.demos[0].values[[0, -1]])


def test_lasa_never_downloads(tmp_path, lasa_dir):
    missing = tmp_path / "nowhere"
    with pytest.raises(DemonstrationError, match="does not exist"):
        load_lasa("Sshape", data_dir=missing)
    assert not missing.exists()
    with pytest.raises(DemonstrationError, match="available: .*Sshape"):
        load_lasa("NoSuchShape", data_dir=lasa_dir)


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("boom")
    assert os.listdir(tmp_path) == []
    atomic_write_text(target, "done")
    assert target.read_text() == "done" and os.listdir(tmp_path) == ["out.txt"]


@pytest.mark.parametrize("name, group, parts", [
    ("r_hand_x", "hand", ("r_hand", "x", None, None)),
    ("r_hand_rel_y", "relative", ("r_hand", "y", "object", None)),
    ("r_hand_rel_cube_z", "relative", ("r_hand", "z", "cube", None)),
    ("l_gripper_rel_big_box_x", "relative", ("l_gripper", "x", "big_box", None)),
    ("hands_rel_x", "relative", (None, "x", "hands", None)),
    ("pan_z", "object", (None, "z", None, "pan")),
    ("r_sfe", "joint", (None, None, None, None)),
    ("r_hand_x", "other", (None, None, None, None)),   # the group decides, not the name
    ("x", "hand", (None, None, None, None)),           # LASA's pen: no end effector named
    ("r_hand_w", "hand", (None, None, None, None)),    # not an axis
])
def test_signal_names_are_parsed_once_into_fields(name, group, parts) -> None:
    from oc_imitation.demonstrations.dataset import Signal
    s = Signal(name, group)
    assert (s.end_effector, s.axis, s.relative_to, s.object_name) == parts
    assert Signal(**s.spec()) == s
