"""The weight schedule's mode: one parser of its name, a typed value below the readers."""

from __future__ import annotations

import ast
import copy
from pathlib import Path

import pytest

from oc_imitation.metric.schedule import WEIGHT_MODES, WeightMode, weight_mode
from oc_imitation.model import TaskModel
from oc_imitation.tasks.config import load_task
from tests.test_timevarying import phased_set

PACKAGE = Path(__file__).resolve().parents[1] / "oc_imitation"


def test_every_name_parses_to_its_mode_and_a_mode_to_itself():
    assert [weight_mode(name) for name in WEIGHT_MODES] == list(WeightMode)
    for mode in WeightMode:
        assert weight_mode(mode) is mode and weight_mode(mode.value) is mode
    assert [m.over_time for m in WeightMode] == [False, True]


@pytest.mark.parametrize("bad", ["sometimes", "Constant", "", 1, None])
def test_an_unknown_name_is_refused_with_the_choices(bad):
    with pytest.raises(ValueError, match="weights must be one of") as info:
        weight_mode(bad)
    assert all(name in str(info.value) for name in WEIGHT_MODES)


def test_the_estimator_refuses_an_unknown_mode_before_learning():
    with pytest.raises(ValueError, match="weights must be one of"):
        TaskModel(weights="sometimes").fit(phased_set(0.0))


def test_a_mode_given_as_a_value_or_by_name_writes_the_same_model_file(tmp_path):
    """The model file stores the mode by name; either spelling reads back as the same mode."""
    model = TaskModel(random_state=0, max_states=3, weights="time-varying").fit(phased_set(0.0))
    typed = copy.deepcopy(model)
    typed.weights = WeightMode.OVER_TIME
    model.save(tmp_path / "named.npz")
    typed.save(tmp_path / "typed.npz")
    named_back, typed_back = (TaskModel.load(tmp_path / f"{k}.npz") for k in ("named", "typed"))
    assert named_back.weight_mode is typed_back.weight_mode is WeightMode.OVER_TIME
    assert named_back.summary() == typed_back.summary() == model.summary()


def test_the_config_reader_gives_the_typed_mode():
    assert load_task("fondue").reproduction.weights is WeightMode.CONSTANT
    assert load_task("pick-place").reproduction.weights is WeightMode.OVER_TIME
    assert load_task("pick-place", weights="constant").reproduction.weights is WeightMode.CONSTANT


def test_a_configs_repr_spells_the_mode_as_the_file_does():
    """The run id digests a config's repr: it depends on the setting, not on its type."""
    assert "weights='time-varying'" in repr(load_task("pick-place").reproduction)
    assert [repr(m) for m in WeightMode] == [repr(name) for name in WEIGHT_MODES]


def _literals(path: Path, text: str) -> list[int]:
    """Lines of ``path`` with a string literal equal to ``text`` (docstrings are longer)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Constant) and n.value == text]


def test_a_modes_name_is_spelled_only_where_it_is_defined():
    """Below the readers the mode is a WeightMode: no module compares or passes its name."""
    where = {str(p.relative_to(PACKAGE)): lines for p in sorted(PACKAGE.rglob("*.py"))
             for lines in [_literals(p, WeightMode.OVER_TIME.value)] if lines}
    assert list(where) == ["metric/schedule.py"], where
