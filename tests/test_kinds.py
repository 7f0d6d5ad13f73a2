"""Signal kinds: each parses its names, measures itself and sets its controller row.

A new kind registered in one line is what every signal of its pattern becomes.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from oc_imitation.demonstrations import kinds
from oc_imitation.demonstrations.dataset import Signal
from oc_imitation.demonstrations.kinds import (
    AXES,
    FRAME_ROWS,
    HANDS,
    KINDS,
    TASK_OBJECT,
    FramePosition,
    HandToHand,
    JointAngle,
    ObjectPosition,
    Other,
    Recording,
    RelativePosition,
    SignalKind,
    SignalName,
    Unnamed,
    kind_of,
)
from oc_imitation.imitate.imitation import Imitation, desired_at
from oc_imitation.plots.figures import paper_label

# name, group -> kind, parts (the grammar each kind's docstring gives)
GRAMMAR = [
    ("r_sfe", "joint", JointAngle, SignalName()),
    ("r_hand_x", "hand", FramePosition, SignalName("r_hand", "x")),
    ("pen_z", "hand", FramePosition, SignalName("pen", "z")),
    ("hands_rel_y", "relative", HandToHand, SignalName(axis="y", relative_to=HANDS)),
    ("l_hand_rel_z", "relative", RelativePosition, SignalName("l_hand", "z", TASK_OBJECT)),
    ("r_hand_rel_cube_x", "relative", RelativePosition, SignalName("r_hand", "x", "cube")),
    ("cube_y", "object", ObjectPosition, SignalName(axis="y", object_name="cube")),
    ("grip_force", "other", Other, SignalName()),
    ("pen", "hand", Unnamed, SignalName()),
    ("r_hand_rel", "relative", Unnamed, SignalName()),
    ("_rel_x", "relative", Unnamed, SignalName()),
    ("x", "object", Unnamed, SignalName()),
]


@pytest.mark.parametrize(("name", "group", "kind", "parts"), GRAMMAR)
def test_each_name_is_parsed_by_the_first_kind_of_its_group_it_follows(name, group, kind, parts):
    """The grammar of the kinds' docstrings, name by name (first matching kind of the group)."""
    found, got = kind_of(name, group)
    assert type(found) is kind
    assert got == parts
    sig = Signal(name, group)
    assert type(sig.kind) is kind
    assert sig.parts == parts


def test_the_registry_has_one_instance_per_kind_and_groups_in_drawing_order():
    """One instance per kind; the groups and their headings come from the registry."""
    assert len({type(k) for k in KINDS}) == len(KINDS)
    assert kinds.GROUPS == ("joint", "hand", "relative", "object", "orientation", "frame",
                           "other")
    assert all(k.title == kinds.GROUP_TITLES[k.group] for k in KINDS)
    # an unnamed signal is drawn under its group's heading
    assert kind_of("pen", "hand")[0].title == kinds.GROUP_TITLES["hand"]


def test_each_kind_measures_itself_in_a_recording():
    """Each kind's column of a random recording, against the difference it names."""
    rng = np.random.default_rng(0)
    T = 7
    frames = {"r_hand": rng.normal(size=(T, 3)), "l_hand": rng.normal(size=(T, 3))}
    objects = {"pan": rng.normal(size=(T, 3)), "cube": rng.normal(size=(T, 3))}
    rec = Recording({"r_sfe": rng.normal(size=T)}, frames, objects, task_object="pan")

    def measure(name: str, group: str) -> np.ndarray:
        sig = Signal(name, group)
        return sig.kind.measure(sig.name, sig.parts, rec)

    np.testing.assert_array_equal(measure("r_sfe", "joint"), rec.joints["r_sfe"])
    np.testing.assert_array_equal(measure("l_hand_y", "hand"), frames["l_hand"][:, 1])
    np.testing.assert_array_equal(measure("hands_rel_z", "relative"),
                                  frames["l_hand"][:, 2] - frames["r_hand"][:, 2])
    np.testing.assert_array_equal(measure("r_hand_rel_x", "relative"),
                                  frames["r_hand"][:, 0] - objects["pan"][:, 0])
    np.testing.assert_array_equal(measure("r_hand_rel_cube_y", "relative"),
                                  frames["r_hand"][:, 1] - objects["cube"][:, 1])
    np.testing.assert_array_equal(measure("cube_z", "object"), objects["cube"][:, 2])
    for name, group in (("grip_force", "other"), ("pen", "hand")):
        with pytest.raises(ValueError):
            measure(name, group)


def test_rows_and_targets_of_the_kinds_the_controller_imitates(hoap2):
    """Rows of x by end effector and axis, Sec. 3's targets, and the robot's rows behind them."""
    frames = {"right": "r_hand", "left": "l_hand"}
    assert [hoap2.frame_rows("r_hand"), hoap2.frame_rows("l_hand")] == [
        slice(0, FRAME_ROWS), slice(FRAME_ROWS, 2 * FRAME_ROWS)]
    left_z = Signal("left_rel_z", "relative")
    assert left_z.kind.task_row(left_z.parts, hoap2, frames) == FRAME_ROWS + AXES.index("z")
    right_y = Signal("right_y", "hand")
    assert right_y.kind.task_row(right_y.parts, hoap2, frames) == 1
    for name, group in (("hands_rel_x", "relative"), ("cube_x", "object"), ("r_sfe", "joint"),
                        ("nobody_x", "hand"), ("left_rot_x", "orientation")):
        sig = Signal(name, group)
        assert sig.kind.task_row(sig.parts, hoap2, frames) is None
    assert Signal("r_sfe", "joint").kind.joint_name("r_sfe") == "r_sfe"
    assert Signal("r_hand_x", "hand").kind.joint_name("r_hand_x") is None
    # Sec. 3: a relative target is the object's new place plus its motion plus the path
    path, motion, place = np.array([0.1, 0.2]), np.array([0.0, 0.01]), np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(left_z.kind.target(left_z.parts, path, place, motion),
                               [3.1, 3.21])
    absolute = Signal("right_y", "hand")
    np.testing.assert_array_equal(absolute.kind.target(absolute.parts, path, None, motion), path)
    # the rows are the robot's: x[rows] is that frame's position
    q = hoap2.middle()
    x, J = hoap2.forward_and_jacobian(q)
    np.testing.assert_allclose(x[hoap2.frame_rows("l_hand")], hoap2.forward(q)[FRAME_ROWS:])
    assert J[hoap2.frame_rows("l_hand")].shape == (FRAME_ROWS, hoap2.n)


def test_joint_range_defaults_to_the_joints_span(hoap2):
    """A joint signal's default range is its limit span; a hand's has none."""
    j = hoap2.joint_index("r_eb")
    assert JointAngle().default_range("r_eb", hoap2) == pytest.approx(hoap2.upper[j] - hoap2.lower[j])
    assert FramePosition().default_range("r_hand_x", hoap2) is None


@pytest.mark.parametrize(("name", "group", "label"), [
    ("r_saa", "joint", "R SAA"), ("l_hand_rel_y", "relative", "L yr"),
    ("r_hand_rel_cube_x", "relative", "R xr cube"), ("r_hand_z", "hand", "R z"),
    ("hands_rel_x", "relative", "L-R xr"), ("cube_y", "object", "cube y"),
    ("pen_x", "hand", "pen x"), ("grip_force", "other", "grip_force"),
])
def test_each_kind_draws_its_label(name, group, label):
    """Fig. 12's labels, drawn by each kind."""
    assert paper_label(name, group) == label


class FrameHeight(SignalKind):
    """A made-up kind: an end effector's height, ``<ee>_height``, the z row of its frame."""

    group = "hand"
    title = "hand path (absolute)"
    hand_path = True

    def parse(self, name: str) -> SignalName | None:
        """``<ee>_height``."""
        ee, sep, tail = name.rpartition("_")
        return SignalName(end_effector=ee, axis="z") if sep and ee and tail == "height" else None

    def measure(self, name, parts, recording):
        """Read the frame's z."""
        return recording.frames[parts.end_effector][:, 2]

    def task_row(self, parts, robot, frames):
        """Find the frame's z row."""
        ee = parts.end_effector
        return robot.frame_rows(frames[ee]).start + 2 if ee in frames else None


def test_a_new_kind_is_one_class_and_its_registration_line(monkeypatch, hoap2):
    """A made-up kind, registered, parses, measures and reaches desired_at's rows."""
    monkeypatch.setattr(kinds, "KINDS", (FrameHeight(), *KINDS))
    sig = Signal("l_hand_height", "hand")
    assert isinstance(sig.kind, FrameHeight)
    assert sig.kind.task_row(sig.parts, hoap2, {"l_hand": "l_hand"}) == FRAME_ROWS + 2
    frames = {"l_hand": np.arange(6.0).reshape(2, 3)}
    np.testing.assert_array_equal(sig.kind.measure(sig.name, sig.parts,
                                                   Recording({}, frames, {}, "object")), [2, 5])
    # the registered kinds still parse theirs
    assert isinstance(Signal("l_hand_z", "hand").kind, FramePosition)
    # and the controller's targets take it with no other change: its path in its row
    N = 4
    path = np.linspace(0.1, 0.2, N)[:, None]
    imitation = Imitation(hoap2, (Signal("l_hand_height", "hand", 0.2, 0.01),),
                          {"l_hand": "l_hand"}, np.ones(1), np.ones(1), path, [],
                          np.zeros((N, 1)), {"object": np.zeros(3)}, 0.05, "daqp")
    desired, weights = desired_at(imitation)
    np.testing.assert_array_equal(desired.x_d[:, FRAME_ROWS + 2], path[:, 0])
    assert np.flatnonzero(weights.w_x).tolist() == [FRAME_ROWS + 2]
    assert weights.rho_x[FRAME_ROWS + 2] == 0.2


PACKAGE = Path(kinds.__file__).resolve().parents[2]
#: Where a group's string may be compared: the kinds themselves (the registry) and the readers
#: of ``[signals]`` and ``signals.toml``, which check a group against ``GROUPS``.
KIND_HOMES = ("demonstrations/kinds/", "tasks/config.py", "demonstrations/sensors.py")


def _group_tests(tree: ast.AST) -> list[int]:
    """Lines comparing a ``.group`` (or a ``Signal``'s group) with a string literal."""
    def strings(node: ast.AST) -> bool:
        elements = node.elts if isinstance(node, ast.Tuple | ast.List | ast.Set) else [node]
        return any(isinstance(e, ast.Constant) and isinstance(e.value, str) for e in elements)

    def group(node: ast.AST) -> bool:
        return isinstance(node, ast.Attribute) and node.attr == "group"

    return [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Compare)
            and any(group(side) for side in (n.left, *n.comparators))
            and any(strings(side) for side in (n.left, *n.comparators))]


def test_a_signals_group_is_tested_by_its_string_only_in_the_kinds_and_the_readers():
    """No layer asks which kind a signal is by its group's name: it asks the kind."""
    where = {str(p.relative_to(PACKAGE)): lines for p in sorted(PACKAGE.rglob("*.py"))
             for lines in [_group_tests(ast.parse(p.read_text(encoding="utf-8")))] if lines}
    assert all(path.startswith(KIND_HOMES) for path in where), where
    # the check finds such a test where there is one
    assert _group_tests(ast.parse('if sig.group == "hand": pass')) == [1]
    assert _group_tests(ast.parse('if s.group in ("joint", "hand"): pass')) == [1]
