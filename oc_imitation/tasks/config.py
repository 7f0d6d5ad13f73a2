"""Task configs: one TOML file per experiment of the paper (``problems/<task>.toml``).

A config names the robot and its end effectors, the recorded signals and their sensors, the
task's objects, the demonstration simulator's settings, the solver backend, the four
reproduction positions and the workspace grid of the cost map. :func:`load_task` reads and
validates one; every problem is a :class:`~oc_imitation.exceptions.ConfigError` naming the file
and the key (``problems/fondue.toml: [grid] x: ...``).

Layout (all lengths in m, angles in rad, times in s; frame = the robot's root)::

    task = "fondue"
    seed = 1
    [robot]       urdf = "hoap2", end_effectors = ["r_hand", "l_hand"]
    [signals]     joint = [...], hand = [...], relative = [...]   # names per group
    [sensors.<group>]  range = 0.6, resolution = 0.01   # joint range defaults to the limit span
    [objects.<name>]   position = [x, y, z], spread = [dx, dy, dz]
    [simulator]   gesture = "stir", n_demos = 5, duration = [a, b], ... and [simulator.params]
    [reproduction] backend = "closed-form", n_samples = 100, positions = "auto" | [[x, y, z] x 4],
                   weights = "constant" | "time-varying"
    [grid]        axes = ["x", "y"], x = [lo, hi], y = [lo, hi], n = [21, 21],
                  sweep = "batched" | "serial" | "dask", scheduler = "tcp://host:8786"

The first object listed is *the task's object*: the ``*_rel_*`` signals are the hands relative
to it, and the cost map moves it across the grid.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import os
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

from ..control.backends import available_backends, backend_installed, backend_names
from ..demonstrations.dataset import AXES, GROUPS, HANDS, TASK_OBJECT, Signal
from ..demonstrations.kinds import Unnamed
from ..exceptions import ConfigError, RobotError
from ..fileio import read_toml
from ..kinematics.robot import Robot
from ..metric.schedule import WEIGHT_MODES, WeightMode, weight_mode
from ..resources import problems_dir, robot_names, robot_path, task_names
from ..sweeps.cost_map import ENGINES, GridSpec
from .gestures import GESTURES, Gesture, JointBox, Joints, Rule, Xyz

#: The keys of each table of a config; anything else is a ConfigError ("did you mean ...").
KEYS: dict[str, tuple[str, ...]] = {
    "": ("task", "seed", "robot", "signals", "sensors", "objects", "simulator", "reproduction",
         "grid"),
    "robot": ("urdf", "end_effectors"),
    "sensors.*": ("range", "resolution"),
    "objects.*": ("position", "spread"),
    "simulator": ("gesture", "n_demos", "duration", "time_warp", "gesture_noise",
                  "tracking_noise", "rate_hz", "sim_rate_hz", "stiffness", "params"),
    "reproduction": ("backend", "n_samples", "positions", "weights"),
    "grid": ("axes", *AXES, "n", "sweep", "scheduler"),
}
#: Where a setting a user may look for elsewhere really lives.
_MOVED = {"solver": "the solver backend is [reproduction] backend",
          "backend": "the solver backend is [reproduction] backend, the cost-map engine "
                     "[grid] sweep"}
#: Bounds of the numbers of a config: beyond them a run cannot finish (or fit in memory) on a
#: workstation, whatever the estimate of :func:`.budget.estimate_seconds` says.
MAX_SEED = 2**32 - 1           # numpy's and hmmlearn's seeds
MAX_DEMOS = 1000
MAX_DURATION_S = 3600.0
MAX_RATE_HZ = 10_000.0
MAX_SAMPLES = 100_000
MAX_GRID_N = 1000


class ObjectSpec(NamedTuple):
    """An object on the table.

    Nominal ``position`` (3,) [m] and the half-width ``spread`` (3,) [m] of its uniform
    displacement between demonstrations.
    """

    name: str
    position: tuple[float, float, float]
    spread: tuple[float, float, float]


class SimulatorSpec(NamedTuple):
    """Settings of the kinesthetic-demonstration simulator (see :mod:`.simulator`)."""

    gesture: str
    n_demos: int
    duration: tuple[float, float]
    time_warp: float
    gesture_noise: float
    tracking_noise: float
    rate_hz: float
    sim_rate_hz: float
    #: The gesture's parameters, ``[simulator.params]`` with the defaults filled in.
    params: Gesture
    #: [low, high] of the demonstrator's posture stiffness, drawn per joint and per
    #: demonstration (log-uniform, the same range for every joint; :mod:`.simulator`).
    stiffness: tuple[float, float] = (0.1, 1.0)


class ReproductionSpec(NamedTuple):
    """How the learnt task is reproduced.

    Solver ``backend``, samples per reproduction and the four object ``positions`` (4 x 3) [m] of
    the trajectory figure, or None (``"auto"``, the default): picked from the cost map by
    :func:`.positions.pick_positions`; what the controller ``weights`` by: the constant weights of
    Eq. 5 (the paper, the default) or W(t) (:mod:`oc_imitation.metric.schedule`).
    """

    backend: str
    n_samples: int
    positions: tuple[tuple[float, float, float], ...] | None
    weights: WeightMode = WeightMode.CONSTANT


class TaskConfig(NamedTuple):
    """A validated task config.

    ``loaded_robot`` is the robot :func:`load_task` validated it against (:meth:`robot`).
    """

    name: str
    source: str
    seed: int
    urdf: Path
    end_effectors: tuple[str, ...]
    signals: tuple[Signal, ...]
    objects: tuple[ObjectSpec, ...]
    simulator: SimulatorSpec
    reproduction: ReproductionSpec
    grid: GridSpec
    loaded_robot: Robot | None = None

    @property
    def task_object(self) -> ObjectSpec:
        """The task's object: the first of ``objects``."""
        return self.objects[0]

    def robot(self) -> Robot:
        """Return the robot of the task.

        The one loaded by :func:`load_task` (the URDF is parsed once per config), else loaded from
        the URDF now.
        """
        if self.loaded_robot is not None:
            return self.loaded_robot
        return Robot.from_urdf(self.urdf, self.end_effectors)


def task_path(name_or_path: str | os.PathLike) -> Path:
    """Resolve a config given as a path, or as the name of a shipped task (``"fondue"``)."""
    p = Path(name_or_path)
    if p.suffix == ".toml":
        if not p.is_file():
            raise ConfigError(p, "task config not found")
        return p
    shipped = problems_dir() / f"{p.name}.toml"
    if not shipped.is_file():
        names = ", ".join(task_names())
        raise ConfigError(name_or_path, f"no such task; shipped tasks are: {names}")
    return shipped


def _check_keys(r: _Reader, raw: dict) -> None:
    """Check that every section and key of ``raw`` is one of :data:`KEYS`.

    The gesture's ``[simulator.params]`` and the ``[signals]`` groups are checked where they
    are read.
    """
    def check(where: str, table: Any, known: tuple[str, ...]) -> None:
        if not isinstance(table, dict):
            return
        for key in table:
            if key in known:
                continue
            section = not where and isinstance(table[key], dict)
            close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
            hint = (f"; {_MOVED[key]}" if key in _MOVED else
                    f"; did you mean {f'[{close[0]}]' if section else repr(close[0])}?" if close
                    else f"; known: {', '.join(known)}")
            if where:
                raise r.fail(f"[{where}] {key}", f"unknown key{hint}")
            raise r.fail(f"[{key}]" if section else key,
                         f"unknown {'section' if section else 'key'}{hint}")

    check("", raw, KEYS[""])
    for section in ("robot", "simulator", "reproduction", "grid"):
        check(section, raw.get(section), KEYS[section])
    for section in ("sensors", "objects"):
        if isinstance(raw.get(section), dict):
            for name, table in raw[section].items():
                check(f"{section}.{name}", table, KEYS[f"{section}.*"])


def _merge(base: dict, extra: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _is_number(v: Any) -> bool:
    """Tell whether ``v`` is a finite int or float (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class _Reader:
    """Typed access to the TOML tables, raising ConfigError with the file and key."""

    def __init__(self, source: str, raw: dict):
        self.source, self.raw = source, raw

    def fail(self, key: str, message: str) -> ConfigError:
        return ConfigError(self.source, f"{key}: {message}")

    def table(self, key: str) -> dict:
        v = self.raw.get(key)
        if not isinstance(v, dict):
            raise self.fail(f"[{key}]", "missing table")
        return v

    def get(self, table: dict, key: str, kind: type, default: Any = ..., where: str = "") -> Any:
        name = f"{where} {key}".strip()
        if key not in table:
            if default is ...:
                raise self.fail(name, "missing key")
            return default
        v: Any = table[key]
        if kind is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if not isinstance(v, kind) or isinstance(v, bool) and kind is not bool:
            raise self.fail(name, f"expected {kind.__name__}, got {v!r}")
        if isinstance(v, float) and not math.isfinite(v):
            raise self.fail(name, f"expected a finite number, got {v!r}")
        return v

    def integer(self, table: dict, key: str, default: int, low: int, high: int,
                where: str = "") -> int:
        """Read an integer key within [low, high]."""
        v = self.get(table, key, int, default, where=where)
        if not low <= v <= high:
            raise self.fail(f"{where} {key}".strip(), f"expected an integer in [{low}, {high}], "
                            f"got {v}")
        return v

    def numbers(self, value: Any, count: int, name: str, positive: bool = False) -> tuple:
        ok = isinstance(value, list) and len(value) == count and all(map(_is_number, value))
        if not ok:
            raise self.fail(name, f"expected {count} numbers, got {value!r}")
        if positive and any(a <= 0 for a in value):
            raise self.fail(name, f"expected positive numbers, got {value!r}")
        return tuple(float(a) for a in value)


def _signals(r: _Reader, robot: Robot) -> tuple[Signal, ...]:
    groups = r.table("signals")
    sensors = r.raw.get("sensors", {})
    out: list[Signal] = []
    for group, names in groups.items():
        if group not in GROUPS:
            raise r.fail(f"[signals] {group}", f"unknown group; groups are {', '.join(GROUPS)}")
        if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
            raise r.fail(f"[signals] {group}", "expected a non-empty list of signal names")
        sensor = sensors.get(group, {})
        where = f"[sensors.{group}]"
        resolution = r.get(sensor, "resolution", float, where=where)
        rng = r.get(sensor, "range", float, None, where=where)
        for name in names:
            kind = Signal(name, group).kind
            joint = kind.joint_name(name)
            if joint is not None and joint not in robot.joint_names:
                raise r.fail(f"[signals] {group}", f"{name!r} is not a joint of the robot "
                             f"({', '.join(robot.joint_names)})")
            span = kind.default_range(name, robot) if rng is None else rng
            if span is None:
                raise r.fail(where, "missing key range")
            # the same rule as signals.toml (sensors.sensor_signal): a sensor as coarse as its
            # range is legal, f is then a step at the resolution
            if span <= 0 or resolution <= 0 or resolution > span:
                raise r.fail(where, f"need 0 < resolution <= range (got {resolution}, {span})")
            out.append(Signal(name, group, span, resolution))
    names = [s.name for s in out]
    if len(set(names)) != len(names):
        raise r.fail("[signals]", "a signal is listed twice")
    return tuple(out)


def _objects(r: _Reader) -> tuple[ObjectSpec, ...]:
    table = r.table("objects")
    if not table:
        raise r.fail("[objects]", "at least one object is needed")
    out = []
    for name, spec in table.items():
        where = f"[objects.{name}]"
        if not isinstance(spec, dict):
            raise r.fail(where, "expected a table with position and spread")
        pos = r.numbers(spec.get("position"), 3, f"{where} position")
        spread = r.numbers(spec.get("spread", [0, 0, 0]), 3, f"{where} spread")
        out.append(ObjectSpec(name, pos, spread))
    return tuple(out)


def _urdf(r: _Reader, key: str, name: str) -> Path:
    """Resolve the URDF ``name`` of the config's ``key``.

    A shipped robot's name or the path of a ``.urdf`` file (a relative path is looked up next to
    the config first).
    """
    beside = Path(r.source).parent / name
    urdf = beside if name.endswith(".urdf") and beside.is_file() else robot_path(name)
    if not urdf.is_file():
        raise r.fail(key, f"no URDF at {urdf}; give a shipped robot ({', '.join(robot_names())}) "
                     "or the path of a .urdf file")
    return urdf


_DEGREES = Rule("a number (deg)", _is_number)
_DEGREE_RANGE = Rule("[low, high] in deg", lambda v: isinstance(v, list) and len(v) == 2
                     and all(map(_is_number, v)) and v[0] <= v[1])


def _joint_table(r: _Reader, key: str, v: Any, each: Rule, joints: list[str]) -> dict:
    """Read a table of joint names of the robot, each value obeying ``each``."""
    if not isinstance(v, dict):
        raise r.fail(key, f"expected a table of joint names, got {v!r}")
    for name, value in v.items():
        if name not in joints:
            raise r.fail(key, f"{name!r} is not a joint of the robot ({', '.join(joints)})")
        if not each.holds(value):
            raise r.fail(f"{key}.{name}", f"expected {each.text}, got {value!r}")
    return v


def _parse_number(r: _Reader, key: str, v: Any, joints: list[str]) -> float:
    if not _is_number(v):
        raise r.fail(key, f"expected a number, got {v!r}")
    return float(v)


def _parse_bool(r: _Reader, key: str, v: Any, joints: list[str]) -> bool:
    if not isinstance(v, bool):
        raise r.fail(key, f"expected true or false, got {v!r}")
    return v


def _parse_str(r: _Reader, key: str, v: Any, joints: list[str]) -> str:
    if not isinstance(v, str):
        raise r.fail(key, f"expected a string, got {v!r}")
    return v


def _parse_joints(r: _Reader, key: str, v: Any, joints: list[str]) -> dict[str, float]:
    return {name: float(a) for name, a in _joint_table(r, key, v, _DEGREES, joints).items()}


def _parse_joint_box(r: _Reader, key: str, v: Any,
                     joints: list[str]) -> dict[str, tuple[float, float]]:
    return {name: (float(a[0]), float(a[1]))
            for name, a in _joint_table(r, key, v, _DEGREE_RANGE, joints).items()}


def _parse_joints_list(r: _Reader, key: str, v: Any,
                       joints: list[str]) -> tuple[dict[str, float], ...]:
    if not isinstance(v, list) or not v:
        raise r.fail(key, f"expected a list of joint tables, got {v!r}")
    return tuple(_parse_joints(r, f"{key}[{k}]", item, joints) for k, item in enumerate(v))


#: How a gesture parameter of each type is read from TOML (:func:`_gesture`).
_PARSERS: dict[Any, Callable[[_Reader, str, Any, list[str]], Any]] = {
    float: _parse_number,
    bool: _parse_bool,
    str: _parse_str,
    Path | None: lambda r, key, v, joints: _urdf(r, key, _parse_str(r, key, v, joints)),
    Xyz: lambda r, key, v, joints: r.numbers(v, 3, key),
    Joints: _parse_joints,
    JointBox: _parse_joint_box,
    tuple[Joints, ...]: _parse_joints_list,
}


def _gesture(r: _Reader, name: str, params: dict, joints: list[str]) -> Gesture:
    """Build the gesture ``name`` from ``[simulator.params]``.

    Each key a field of its dataclass, read by the field's type (:data:`_PARSERS`) and checked by
    its ``metadata["rule"]``; missing fields take their defaults; unknown keys are refused.
    """
    cls, w = GESTURES[name], "[simulator.params]"
    # the gesture's own parameters first, then those every gesture has (keyword-only)
    fields = {f.name: f for f in sorted(dataclasses.fields(cls), key=lambda f: bool(f.kw_only))
              if f.init}
    types = typing.get_type_hints(cls)
    missing = [key for key, f in fields.items() if key not in params
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise r.fail(w, f"missing {', '.join(missing)}")
    values = {}
    for key, value in params.items():
        where = f"{w} {key}"
        if key not in fields:
            close = difflib.get_close_matches(key, fields, n=1, cutoff=0.6)
            hint = f"did you mean {close[0]!r}?" if close else f"this gesture takes {', '.join(fields)}"
            raise r.fail(where, f"unknown parameter; {hint}")
        values[key] = _PARSERS[types[key]](r, where, value, joints)
        rule = fields[key].metadata.get("rule")
        if rule is not None and not rule.holds(values[key]):
            raise r.fail(where, f"expected {rule.text}, got {value!r}")
    gesture = cls(**values)
    broken = gesture.broken_rules()
    if broken:
        key, rule_text = broken[0]
        raise r.fail(f"{w} {key}", rule_text)
    return gesture


def _simulator(r: _Reader, joints: list[str]) -> SimulatorSpec:
    t, w = r.table("simulator"), "[simulator]"
    gesture = r.get(t, "gesture", str, where=w)
    if gesture not in GESTURES:
        raise r.fail(f"{w} gesture", f"unknown gesture {gesture!r}; "
                     f"known: {', '.join(sorted(GESTURES))}")
    sim = SimulatorSpec(
        gesture=gesture,
        n_demos=r.integer(t, "n_demos", 5, 2, MAX_DEMOS, where=w),
        duration=r.numbers(t.get("duration", [5.0, 7.0]), 2, f"{w} duration", positive=True),
        time_warp=r.get(t, "time_warp", float, 0.2, where=w),
        gesture_noise=r.get(t, "gesture_noise", float, 0.002, where=w),
        tracking_noise=r.get(t, "tracking_noise", float, 0.01, where=w),
        rate_hz=r.get(t, "rate_hz", float, 15.0, where=w),
        sim_rate_hz=r.get(t, "sim_rate_hz", float, 60.0, where=w),
        params=_gesture(r, gesture, r.get(t, "params", dict, {}, where=w), joints),
        stiffness=r.numbers(t.get("stiffness", [0.1, 1.0]), 2, f"{w} stiffness", positive=True))
    if not 0 <= sim.time_warp < 1:
        raise r.fail(f"{w} time_warp", "expected a number in [0, 1)")
    if sim.gesture_noise < 0 or sim.tracking_noise < 0:
        raise r.fail(w, "noise levels must be >= 0")
    if sim.rate_hz <= 0 or sim.sim_rate_hz < sim.rate_hz:
        raise r.fail(f"{w} sim_rate_hz", "need sim_rate_hz >= rate_hz > 0")
    if sim.sim_rate_hz > MAX_RATE_HZ:
        raise r.fail(f"{w} sim_rate_hz", f"expected at most {MAX_RATE_HZ:g} Hz, got {sim.sim_rate_hz:g}")
    if sim.duration[0] > sim.duration[1]:
        raise r.fail(f"{w} duration", "expected [shortest, longest]")
    if sim.duration[1] > MAX_DURATION_S:
        raise r.fail(f"{w} duration", f"expected at most {MAX_DURATION_S:g} s, got "
                     f"{sim.duration[1]:g}")
    if sim.duration[0] * sim.rate_hz < 3:  # MIN_SAMPLES of a demonstration
        raise r.fail(f"{w} duration", f"{sim.duration[0]:g} s at {sim.rate_hz:g} Hz is fewer "
                     "than 3 samples; give longer demonstrations")
    if sim.stiffness[0] > sim.stiffness[1]:
        raise r.fail(f"{w} stiffness", "expected [low, high]")
    return sim


def _reproduction(r: _Reader, backend: str | None,
                  weights: str | WeightMode | None = None) -> ReproductionSpec:
    t, w = r.table("reproduction"), "[reproduction]"
    name = weights if weights is not None else r.get(t, "weights", str, WeightMode.CONSTANT,
                                                     where=w)
    try:
        mode = weight_mode(name)
    except ValueError:
        raise r.fail(f"{w} weights" if weights is None else "--weights",
                     f"unknown weights {name!r}; choose one of {', '.join(WEIGHT_MODES)}") from None
    name = backend if backend is not None else r.get(t, "backend", str, "closed-form", where=w)
    if not backend_installed(name):  # imports that backend only; the message lists them all
        what = "unknown backend" if name not in backend_names() else "not installed here: backend"
        raise r.fail(f"{w} backend" if backend is None else "--solver",
                     f"{what} {name!r}; choose one of {', '.join(available_backends())}")
    n_samples = r.integer(t, "n_samples", 100, 10, MAX_SAMPLES, where=w)
    positions = t.get("positions", "auto")
    if positions == "auto":  # picked from the cost map (tasks.positions)
        return ReproductionSpec(name, n_samples, None, mode)
    if not isinstance(positions, list) or len(positions) != 4:
        raise r.fail(f"{w} positions", 'expected "auto" or a list of 4 positions [x, y, z]')
    pos = tuple(r.numbers(p, 3, f"{w} positions[{i}]") for i, p in enumerate(positions))
    return ReproductionSpec(name, n_samples, pos, mode)


def _grid(r: _Reader) -> GridSpec:
    t, w = r.table("grid"), "[grid]"
    axes = t.get("axes", ["x", "y"])
    if not (isinstance(axes, list) and len(axes) == 2 and set(axes) <= set(AXES)
            and axes[0] != axes[1]):
        raise r.fail(f"{w} axes", f"expected two of {AXES}, got {axes!r}")
    spans: list[tuple[float, float]] = []
    for a in axes:
        lo, hi = r.numbers(t.get(a), 2, f"{w} {a}")
        if lo >= hi:
            raise r.fail(f"{w} {a}", f"expected [low, high] with low < high, got {[lo, hi]}")
        spans.append((lo, hi))
    n = t.get("n", [21, 21])
    if not (isinstance(n, list) and len(n) == 2
            and all(isinstance(k, int) and not isinstance(k, bool) and 2 <= k <= MAX_GRID_N
                    for k in n)):
        raise r.fail(f"{w} n", f"expected two integers in [2, {MAX_GRID_N}], got {n!r}")
    engine = r.get(t, "sweep", str, "batched", where=w)
    if engine not in ENGINES:
        raise r.fail(f"{w} sweep", f"unknown sweep engine {engine!r}; choose one of "
                     f"{', '.join(ENGINES)}")
    scheduler = r.get(t, "scheduler", str, None, where=w)
    return GridSpec((axes[0], axes[1]), (spans[0], spans[1]), (int(n[0]), int(n[1])), engine, scheduler)


def load_task(name_or_path: str | os.PathLike, backend: str | None = None,
              overrides: dict | None = None, weights: str | WeightMode | None = None
              ) -> TaskConfig:
    """Read and validate a task config.

    Parameters
    ----------
    name_or_path : str or path-like
        A shipped task name (``"fondue"``) or a path to a ``.toml`` file.
    backend : str, optional
        Solver backend overriding ``[reproduction] backend`` (the ``--solver`` flag).
    overrides : dict, optional
        Nested tables merged over the file's before validation (e.g. a smaller grid for tests:
        ``{"grid": {"n": [7, 7]}}``).
    weights : WeightMode or {"constant", "time-varying"}, optional
        Overrides ``[reproduction] weights`` (the ``--weights`` flag), parsed by
        :func:`~oc_imitation.metric.schedule.weight_mode`.

    Raises
    ------
    ConfigError
        The file is missing, is not TOML, or a key is missing or invalid.
    """
    path = task_path(name_or_path)
    raw = read_toml(path, ConfigError)
    if overrides:
        raw = _merge(raw, overrides)
    r = _Reader(str(path), raw)
    _check_keys(r, raw)
    robot_table = r.table("robot")
    urdf_name = r.get(robot_table, "urdf", str, where="[robot]")
    ee = robot_table.get("end_effectors")
    if not (isinstance(ee, list) and ee and all(isinstance(e, str) for e in ee)):
        raise r.fail("[robot] end_effectors", "expected a non-empty list of frame names")
    urdf = _urdf(r, "[robot] urdf", urdf_name)
    try:
        robot = Robot.from_urdf(urdf, ee)
    except RobotError as exc:  # it names the URDF; re-anchor it on the config key
        raise r.fail("[robot]", str(exc)) from None
    seed = r.integer(raw, "seed", 0, 0, MAX_SEED)
    config = TaskConfig(
        name=r.get(raw, "task", str, path.stem), source=str(path), seed=seed, urdf=urdf,
        end_effectors=tuple(ee), signals=_signals(r, robot), objects=_objects(r),
        simulator=_simulator(r, robot.joint_names), reproduction=_reproduction(r, backend, weights),
        grid=_grid(r), loaded_robot=robot)
    _check_names(r, config)
    return config


def _check_names(r: _Reader, config: TaskConfig) -> None:
    """Check the signals' end effectors and objects against the config's.

    Those parsed from their names against ``[robot] end_effectors`` and ``[objects]``, and the
    gesture's hands against the former.
    """
    ee, objects = config.end_effectors, [o.name for o in config.objects]
    for s in config.signals:
        where = f"[signals] {s.group}"
        if isinstance(s.kind, Unnamed):
            raise r.fail(where, f"{s.name!r}: name it <end effector>_<axis>, "
                         "<end effector>_rel_<axis>, <end effector>_rel_<object>_<axis>, "
                         "hands_rel_<axis> or <object>_<axis> (axis x, y or z)")
        if s.end_effector is not None and s.end_effector not in ee:
            raise r.fail(where, f"{s.name!r} is a signal of {s.end_effector!r}, which is not in "
                         f"[robot] end_effectors ({', '.join(ee)})")
        named = s.object_name or (s.relative_to if s.relative_to not in (None, TASK_OBJECT, HANDS)
                                  else None)
        if named is not None and named not in objects:
            raise r.fail(where, f"{s.name!r} names object {named!r}, which is not in [objects] "
                         f"({', '.join(objects)})")
        if s.relative_to == HANDS and len(ee) < 2:
            raise r.fail(where, f"{s.name!r} needs two [robot] end_effectors")
    wanted = config.simulator.params.objects_needed
    if len(objects) < wanted:
        raise r.fail("[objects]", f"gesture {config.simulator.gesture!r} needs {wanted} objects; "
                     f"{len(objects)} given")
    needed = config.simulator.params.hands_needed
    if len(ee) < needed:
        raise r.fail("[robot] end_effectors", f"gesture {config.simulator.gesture!r} guides "
                     f"{needed} end effectors; {len(ee)} given")
