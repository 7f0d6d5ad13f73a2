"""Gestures as typed dataclasses (issue 14): built from ``[simulator.params]`` by one generic
parser, refused with one-line ConfigErrors naming file, table, key and rule; the simulator is
generic over them; validating a config imports only the QP backend it names."""

from __future__ import annotations

import dataclasses
import importlib
import tomllib
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest

from oc_imitation.control import backends
from oc_imitation.exceptions import ConfigError
from oc_imitation.kinematics.robot import Robot
from oc_imitation.resources import problems_dir, robot_path
from oc_imitation.tasks import gestures, simulator
from oc_imitation.tasks.config import load_task
from oc_imitation.tasks.gestures import GESTURES, FollowPath, Gesture, Targets

PROBLEMS = problems_dir()
SHIPPED = sorted(p.stem for p in PROBLEMS.glob("*.toml"))


def _fails(says: list[str], task: str = "fondue", **params) -> None:
    """Loading ``task`` with these ``[simulator.params]`` raises one line saying ``says``."""
    with pytest.raises(ConfigError) as info:
        load_task(task, overrides={"simulator": {"params": params}})
    message = str(info.value)
    assert "\n" not in message and f"{task}.toml: " in message
    for part in says:
        assert part in message, message


def _plain(v):
    """A parsed value back in TOML's shapes (tuples as lists), for comparison with the file."""
    if isinstance(v, Mapping):
        return {k: _plain(a) for k, a in v.items()}
    if isinstance(v, (tuple, list)):
        return [_plain(a) for a in v]
    return v


@pytest.mark.parametrize("task", SHIPPED)
def test_shipped_params_become_their_gesture_with_defaults(task):
    raw = tomllib.loads((PROBLEMS / f"{task}.toml").read_text())["simulator"]
    g = load_task(task).simulator.params
    assert type(g) is GESTURES[raw["gesture"]]
    fields = {f.name: f for f in dataclasses.fields(g)}
    for key, value in raw["params"].items():  # every key of the file, unchanged in value
        parsed = getattr(g, key)
        if isinstance(parsed, Path):  # a robot's name: its URDF
            assert parsed == robot_path(value) and parsed.is_file()
        else:
            assert _plain(parsed) == value, key
    for key, f in fields.items():  # the rest: the field's default
        if key not in raw["params"]:
            default = f.default_factory() if f.default is dataclasses.MISSING else f.default
            assert getattr(g, key) == default, key
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.demonstrator = None  # type: ignore[misc]


def test_every_config_gesture_field_has_a_unit_and_a_parser():
    """A field the generic parser cannot read would be refused in every config; a field
    without a unit is undocumented. Both are caught here, for gestures added later too."""
    import typing

    from oc_imitation.tasks.config import _PARSERS
    for name, cls in GESTURES.items():
        assert cls.name == name
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            assert hints[f.name] in _PARSERS, (name, f.name, hints[f.name])
            assert "unit" in f.metadata, (name, f.name)


def test_a_default_is_the_value_written_out():
    """turns/radius left out of fondue.toml take the dataclass defaults, whose targets are
    those of a config that writes the same values."""
    text = (PROBLEMS / "fondue.toml").read_text()
    assert "turns = 3\nradius = 0.02\n" in text
    implicit = load_task("fondue", overrides={"simulator": {"params": {"turns": 3, "radius": 0.02}}})
    g = implicit.simulator.params
    assert (g.turns, g.radius) == (gestures.Stir.turns, gestures.Stir.radius) == (3.0, 0.02)


@pytest.mark.parametrize("params, says", [
    ({"radius": "wide"}, ["[simulator.params] radius", "expected a number, got 'wide'"]),
    ({"radis": 0.02}, ["[simulator.params] radis", "unknown parameter", "did you mean 'radius'?"]),
    ({"spin": 1}, ["[simulator.params] spin", "unknown parameter", "this gesture takes posture, "
                   "turns, radius, height, handle, demonstrator"]),
    ({"handle": [0.0, 0.1]}, ["[simulator.params] handle", "expected 3 numbers"]),
    ({"posture": {"r_wrist": 10}}, ["[simulator.params] posture", "'r_wrist' is not a joint"]),
    ({"posture": {"r_sfe": "up"}}, ["[simulator.params] posture.r_sfe", "expected a number (deg)"]),
    ({"posture": [10, 20]}, ["[simulator.params] posture", "expected a table of joint names"]),
    ({"demonstrator": "no-such-robot"},
     ["[simulator.params] demonstrator", "no URDF at ", "no-such-robot.urdf; give a shipped "
      "robot (", "hoap2", ") or the path of a .urdf file"]),
])
def test_fondue_params_refused_with_file_key_and_rule(params, says):
    _fails(says, **params)


def test_rules_of_other_gestures():
    _fails(["[simulator.params] grasp_until", "expected a number in (0, 1), got 1"], "ball",
           grasp_until=1)
    _fails(["[simulator.params] size", "expected a positive number, got 0"], "sfigure", size=0)
    _fails(["[simulator.params] starts", "expected a list of joint tables"], "sfigure", starts=[])
    _fails(["[simulator.params] starts[1]", "'wrist' is not a joint"], "sfigure",
           starts=[{"shoulder": 0}, {"wrist": 0}])
    _fails(["[simulator.params] left_random", "expected true or false, got 1"], "hammer-random",
           left_random=1)
    _fails(["[simulator.params] left_random_box.l_sfe", "expected [low, high] in deg, got [120, 40]"],
           "hammer-random", left_random_box={"l_sfe": [120, 40]})
    _fails(["[simulator.params] lasa", "expected a string, got 3"], "sfigure", lasa=3)


def test_missing_and_cross_field_rules(tmp_path):
    text = (PROBLEMS / "hammer-random.toml").read_text()
    no_box = "\n".join(line for line in text.splitlines() if not line.startswith("left_random_box"))
    path = tmp_path / "hammer.toml"
    path.write_text(no_box)
    with pytest.raises(ConfigError, match=r"hammer.toml: \[simulator.params\] left_random_box: "
                                          r"needed .* when left_random = true"):
        load_task(path)
    text = (PROBLEMS / "pick-place.toml").read_text()
    path = tmp_path / "pp.toml"
    path.write_text("\n".join(line for line in text.splitlines()
                              if not line.startswith(("rest", "posture"))))
    with pytest.raises(ConfigError, match=r"pp.toml: \[simulator.params\]: missing rest, posture$"):
        load_task(path)


def test_a_demonstrator_urdf_is_found_next_to_the_config(tmp_path):
    """As ``[robot] urdf``: a relative path is looked up beside the config, not the cwd."""
    text = (PROBLEMS / "sfigure.toml").read_text()
    assert 'demonstrator = "planar2_demonstrator"' in text
    shipped = load_task("sfigure").simulator.params.demonstrator
    (tmp_path / "arm.urdf").write_bytes(shipped.read_bytes())
    path = tmp_path / "s.toml"
    path.write_text(text.replace('demonstrator = "planar2_demonstrator"', 'demonstrator = "arm.urdf"'))
    assert load_task(path).simulator.params.demonstrator == tmp_path / "arm.urdf"


def test_the_s_figure_is_one_follow_path_per_demonstration(lasa_dir):
    """Demonstration k draws LASA's demonstration k from ``starts[k]`` (in turn)."""
    g = load_task("sfigure").simulator.params
    each = g.demonstrations(5)
    paths = gestures.lasa_paths(g.lasa, 5, g.size)
    assert all(isinstance(d, FollowPath) for d in each)
    assert [d.start for d in each] == [g.starts[k % len(g.starts)] for k in range(5)]
    for d, p in zip(each, paths):
        np.testing.assert_array_equal(d.path, p)
    assert np.ptp(np.vstack(paths)[:, :2], axis=0).max() == pytest.approx(g.size)
    with pytest.raises(TypeError, match="demonstrations"):
        g.targets(None, np.zeros(3), {}, np.random.default_rng(0))  # type: ignore[arg-type]


@dataclasses.dataclass(frozen=True)
class _Hold(Gesture):
    """A gesture defined outside the package: the hand held at ``offset`` [m] from the object."""

    name = "hold"
    posture: gestures.Joints = dataclasses.field(metadata=gestures.meta("deg"))
    offset: gestures.Xyz = dataclasses.field(default=(0.0, 0.0, 0.1), metadata=gestures.meta("m"))

    def targets(self, robot: Robot, s, objects, rng) -> Targets:
        name, at = gestures.task_object(objects)
        n = len(s)
        hand = np.broadcast_to(at + np.asarray(self.offset), (n, 3)).copy()
        q = gestures.joint_vector(robot, self.posture)
        return Targets({robot.end_effectors[0]: hand}, np.tile(q, (n, 1)), np.ones(robot.n),
                       {name: np.tile(at, (n, 1))})


def test_a_new_gesture_needs_no_change_to_parser_or_simulator(monkeypatch, tmp_path):
    """Registered by name, a new dataclass is read from TOML and simulated like the shipped
    ones: the hand is recorded where its targets put it."""
    monkeypatch.setitem(GESTURES, "hold", _Hold)
    text = (PROBLEMS / "fondue.toml").read_text().replace('gesture = "stir"', 'gesture = "hold"')
    stir = ("turns", "radius", "height", "handle")
    path = tmp_path / "hold.toml"
    path.write_text("\n".join(line for line in text.splitlines() if not line.startswith(stir))
                    + "\n")
    config = load_task(path, overrides={"simulator": {
        "n_demos": 2, "duration": [1.0, 1.0], "tracking_noise": 0.0, "gesture_noise": 0.0,
        "params": {"offset": [0.0, 0.0, 0.03]}}})
    assert config.simulator.params == _Hold(posture=config.simulator.params.posture,
                                            offset=(0.0, 0.0, 0.03))
    demo_set = simulator.simulate(config)
    names = [s.name for s in config.signals]
    z = demo_set.demos[0].values[:, names.index("r_hand_rel_z")]
    np.testing.assert_allclose(z[-5:], 0.03, atol=3e-3)


@pytest.mark.parametrize("backend, imported", [("closed-form", set()), ("osqp", {"osqp"})])
def test_validating_a_config_imports_only_its_backend(monkeypatch, backend, imported):
    requested: list[str] = []
    real = importlib.import_module

    def spy(name: str, *args, **kwargs):
        requested.append(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(backends.importlib, "import_module", spy)
    load_task("fondue", backend=backend)
    modules = {module for module, _ in backends._REGISTRY.values()} - {backends.__name__}
    asked = {name.rsplit(".", 1)[-1].removesuffix("_qp") for name in requested if name in modules}
    assert asked == imported
    with pytest.raises(ConfigError, match=r"--solver: unknown backend 'magic'; choose one of "
                                          r"closed-form, .*daqp"):
        load_task("fondue", backend="magic")


def test_a_registered_backend_that_cannot_import_is_not_installed(monkeypatch):
    monkeypatch.setitem(backends._REGISTRY, "gurobi", ("oc_imitation.control.no_such_qp", "X"))
    assert "gurobi" in backends.backend_names() and not backends.backend_installed("gurobi")
    assert "gurobi" not in backends.available_backends()
    with pytest.raises(ConfigError, match=r"fondue.toml: \[reproduction\] backend: not installed "
                                          r"here: backend 'gurobi'; choose one of closed-form"):
        load_task("fondue", overrides={"reproduction": {"backend": "gurobi"}})
