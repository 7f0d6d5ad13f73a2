"""Command line: ``oc-imitation learn | inspect | score | recognize | run | reproduce``.

Every :class:`~oc_imitation.exceptions.InputError` and every usage error becomes one line on
stderr and exit code 2, never a traceback (a :class:`~oc_imitation.exceptions.SolverError`,
not the user's fault, is one line and exit code 1); outputs are written atomically, so a
failed command leaves nothing behind.

Adding a subcommand is one function: decorate ``def _cmd_NAME(args) -> int`` with
``@command("NAME", help, configure)``, where ``configure(parser)`` adds its arguments.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from .exceptions import DependencyError, InputError, InputWarning, SolverError
from .metric.schedule import WEIGHT_MODES, WeightMode, weight_mode

if TYPE_CHECKING:
    from .demonstrations.dataset import DemonstrationSet
    from .imitate.dispatch import Dispatch
    from .imitate.gentle import Gentle
    from .simulate.carry import Carry

Configure = Callable[[argparse.ArgumentParser], None]
Handler = Callable[[argparse.Namespace], int]

#: name -> (help, configure, handler), in the order shown by ``--help``.
_commands: dict[str, tuple[str, Configure, Handler]] = {}


def command(name: str, help: str, configure: Configure) -> Callable[[Handler], Handler]:
    """Register a subcommand (see the module docstring)."""
    def register(handler: Handler) -> Handler:
        _commands[name] = (help, configure, handler)
        return handler
    return register


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises instead of printing usage and exiting."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise _UsageError(f"{self.prog}: {message} (see --help)")


def build_parser() -> argparse.ArgumentParser:
    """Return the parser with every registered subcommand."""
    parser = _Parser(prog="oc-imitation", description="Discriminative and adaptive imitation "
                     "(Calinon & Billard): learn what to imitate, then how.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)
    for name, (help_, configure, handler) in _commands.items():
        p = sub.add_parser(name, help=help_, description=help_)
        configure(p)
        p.set_defaults(handler=handler)
    return parser


def _json_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def _learn_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("demo_dir", metavar="DEMO_DIR", help="folder of demonstration CSVs "
                   "(+ optional signals.toml)")
    p.add_argument("--out", required=True, metavar="MODEL", help="model file to write")
    p.add_argument("--max-states", type=int, default=20, metavar="N",
                   help="most HMM states tried by BIC (default 20)")
    p.add_argument("--seed", type=_seed, default=0, metavar="S",
                   help="random seed, 0 to 2**32 - 1 (default 0)")
    p.add_argument("--weights", choices=WEIGHT_MODES, default=WeightMode.CONSTANT.value,
                   help="constant (Eq. 5, default): encode the signals whose weight is >= 0.1; "
                   "time-varying: also those that matter in one phase only, and reproduce by W(t)")
    p.add_argument("--no-signals-toml", action="store_true", help="learn a folder without "
                   "signals.toml: guess the rate, the groups (other) and the ranges, and print "
                   "every guess")
    p.add_argument("--robot", metavar="URDF", help="the robot the demonstrations were recorded "
                   "on (its joints named as the joint signals): the model records it, so that "
                   "reproduce can tell a robot whose same-named joints differ")
    p.add_argument("--retrieval", choices=("aligned", "keypoints"), default="aligned",
                   help="the path reproductions follow: aligned (default), the demonstrations' "
                   "mean in aligned time; keypoints, the paper's key-points of one Viterbi path "
                   "joined by PCHIP (Fig. 9)")


def _seed(text: str) -> int:
    from .tasks.config import MAX_SEED

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, {MAX_SEED}], got {value}")
    return value


@command("learn", "learn what to imitate from a demo folder and write a model file", _learn_args)
def _cmd_learn(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .demonstrations.io import load_demo_folder, reads
    from .fileio import check_destination, remove_stale_temps

    if args.max_states < 1:
        raise InputError("--max-states", f"must be >= 1, got {args.max_states}")
    if Path(args.demo_dir).is_dir() and reads(args.demo_dir, args.out):
        raise InputError(args.out, f"is (or would become) an input of this command, read from "
                         f"{args.demo_dir}; write the model elsewhere")
    out = check_destination(args.out)  # before minutes of learning, not after
    remove_stale_temps(out.parent if str(out.parent) else ".", name=out.name)  # of a killed learn
    demo_set = load_demo_folder(args.demo_dir)
    _guessed_signals(args, demo_set)
    from .model import TaskModel  # hmmlearn loads only once the data is known to be good

    model = TaskModel(max_states=args.max_states, random_state=args.seed,
                      weights=weight_mode(args.weights), retrieval=args.retrieval,
                      robot=str(_robot_urdf(args.robot)) if args.robot else None)
    model.fit(demo_set, run_id=_learn_run_id(args))
    model.save(args.out)
    print(f"{args.out}: {int(model.kept_.sum())}/{len(model.signals_)} signals kept, "
          f"{model.n_states_} states")
    return 0


def _guessed_signals(args: argparse.Namespace, demo_set: DemonstrationSet) -> None:
    """Refuse a demo folder without ``signals.toml``, unless ``--no-signals-toml``.

    With it, every guess (the rate, each signal's group, range and resolution) is printed on stderr.
    """
    from .demonstrations.io import SIGNALS_FILE
    from .exceptions import DemonstrationError

    if (Path(args.demo_dir) / SIGNALS_FILE).is_file():
        return
    if not args.no_signals_toml:
        raise DemonstrationError(Path(args.demo_dir) / SIGNALS_FILE, "missing: without it "
                                 "every signal is of group 'other' (nothing on a robot imitates "
                                 "it) at a guessed rate; write it (the rate, each signal's group, "
                                 "range and resolution), or pass --no-signals-toml to learn "
                                 "with guesses")
    print(f"oc-imitation: {args.demo_dir}: no {SIGNALS_FILE}; guessed rate_hz = "
          f"{demo_set.rate_hz:g}", file=sys.stderr)
    for s in demo_set.signals:
        print(f"oc-imitation: guessed {s.name}: group {s.group}, range {s.range:g}, "
              f"resolution {s.resolution:g}", file=sys.stderr)


def _inspect_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", metavar="MODEL", help="model file written by learn")
    _json_flag(p)


def _table(summary: dict) -> str:
    rows = [f"{'signal':<20} {'group':<9} {'variability':>12} {'weight':>7}  kept"]
    rows += [f"{s['name']:<20} {s['group']:<9} {s['variability']:>12.4g} {s['weight']:>7.3f}  "
             f"{'yes' if s['kept'] else 'no'}" for s in summary["signals"]]
    rows.append(f"states: {summary['n_states']} (BIC over {', '.join(summary['bic'])}), on "
                f"{summary['n_components']} principal components of the kept signals")
    threshold, offset = summary["threshold"], summary["offset_threshold"]
    rows.append(f"log-likelihood per sample: {summary['log_likelihood']:.4g} (belongs: shape "
                f"per sample >= {'none' if threshold is None else format(threshold, '.4g')} and "
                f"offset log-density >= {'none' if offset is None else format(offset, '.4g')})")
    held = ", ".join("-inf" if v is None else format(v, ".4g")
                     for v in summary["held_out_log_likelihood"])
    rows.append(f"held-out log-likelihood of each demonstration (thresholds: shape, the 99.75 % "
                f"Student-t lower prediction bound of its held-out values, an outlier clipped; "
                f"offset, the 0.25 % quantile of its predictive law, wider if the held-out "
                f"offsets prove it): {held}")
    over_time = weight_mode(summary["weights_mode"]).over_time
    for r in summary["representations"]:
        to = "" if r["chosen"] == "absolute" or r["object"] == "object" else f" (to {r['object']})"
        rows.append(f"{r['hand']}: " + (f"constant weights would reproduce the {r['chosen']}"
                                        f"{to} description; W(t) chooses at each instant"
                                        if over_time else
                                        f"reproduce the {r['chosen']}{to} description"))
    for name, at in summary.get("objects", {}).items():
        if all(a is None for a in at):
            rows.append(f"object {name}: the demonstrations do not say where it was")
            continue
        where = ", ".join("?" if a is None else f"{a:.3f}" for a in at)
        rows.append(f"object {name} demonstrated at ({where}) m")
    rows += _over_time_rows(summary)
    return "\n".join(rows)


def _over_time_rows(summary: dict) -> list[str]:
    """``inspect``'s summary of W(t): each signal's range over the task and where it peaks."""
    over = summary["weights_over_time"]
    t = over["t"]
    rows = [f"weights over time W(t) ({summary['weights_mode']} weights drive the controller):",
            f"{'signal':<20} {'min':>5} {'max':>5}  strictest at t ="]
    for name, w in over["weights"].items():
        peak = max(range(len(w)), key=w.__getitem__)
        rows.append(f"{name:<20} {min(w):>5.2f} {max(w):>5.2f}  {t[peak]:.2f}")
    if over["phases_with_constant_weight"]:
        rows.append(f"phases {over['phases_with_constant_weight']} of {over['phases']} had too "
                    "few samples to measure and use the constant weight")
    return rows


@command("inspect", "show a model's signals, weights and states", _inspect_args)
def _cmd_inspect(args: argparse.Namespace) -> int:
    from .model import TaskModel

    summary = TaskModel.load(args.model).summary()
    print(json.dumps(summary, indent=2) if args.json else _table(summary))
    return 0


def _score_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", metavar="MODEL", help="model file written by learn")
    p.add_argument("demo", metavar="DEMO.csv", help="one demonstration CSV")
    _json_flag(p)


@command("score", "log-likelihood of a demonstration and whether it belongs to the task",
         _score_args)
def _cmd_score(args: argparse.Namespace) -> int:
    from .demonstrations.io import load_demo_csv
    from .model import TaskModel

    model = TaskModel.load(args.model)
    demo = load_demo_csv(args.demo, model.signals_)
    parts = model.score_parts(demo)  # one forward pass serves the score and the decision
    result = {"log_likelihood": parts.total, "belongs": model.accepts(parts)}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"log-likelihood per sample {result['log_likelihood']:.4g}: "
              f"{'belongs' if result['belongs'] else 'does not belong'} to the task")
    return 0


def _recognize_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("demos", nargs="+", metavar="DEMO.csv", help="demonstration CSVs")
    p.add_argument("--models", nargs="+", required=True, metavar="MODEL",
                   help="model files written by learn, one per task")
    _json_flag(p)


def _recognize_table(result: dict) -> str:
    from pathlib import Path

    models = result["models"]
    stems = [Path(m).stem for m in models]
    labels = stems if len(set(stems)) == len(stems) else models
    label = dict(zip(models, labels, strict=True))
    width = max(12, *(len(x) for x in labels))
    demo_w = max(len(d["demo"]) for d in result["demos"])
    rows = ["log-likelihood per sample (* = belongs)",
            f"{'demo':<{demo_w}}  " + "  ".join(f"{x:>{width}}" for x in labels)
            + f"  {'recognized':<{width}}"]
    for d in result["demos"]:
        cells = []
        for m in models:
            v = d["log_likelihood"][m]
            text = "-inf" if v is None else format(v, ".4g")
            cells.append(f"{text + ('*' if d['belongs'][m] else ' '):>{width}}")
        rec = label[d["recognized"]] if d["recognized"] else f"none (best {label[d['best']]})"
        rows.append(f"{d['demo']:<{demo_w}}  " + "  ".join(cells) + f"  {rec}")
    return "\n".join(rows)


@command("recognize", "score demonstrations against several models: which task each one is",
         _recognize_args)
def _cmd_recognize(args: argparse.Namespace) -> int:
    import math
    from pathlib import Path

    from .demonstrations.io import load_demo_csv
    from .encoding.belongs import belongs_among
    from .encoding.recognition import recordings
    from .model import TaskModel

    for path in [*args.demos, *args.models]:
        if Path(path).is_dir():
            raise InputError(path, "is a folder; give files (demonstration CSVs, model files)")
    twice = sorted({m for m in args.models if args.models.count(m) > 1})
    if twice:
        raise InputError(twice[0], "given twice in --models")
    models = {m: TaskModel.load(m) for m in args.models}
    # Every column some model reads, read once per CSV; a missing one is named.
    signals = list({s.name: s for m in models.values() for s in m.signals_}.values())
    names = [s.name for s in signals]
    columns = {m: tuple(names.index(s.name) for s in model.signals_)
               for m, model in models.items()}
    values = [load_demo_csv(path, signals).values for path in args.demos]
    # Each set of columns prepared once (its features) for every model that reads it, and
    # each model scores every recording in one pass.
    prepared = {c: recordings([v[:, list(c)] for v in values]) for c in set(columns.values())}
    scored = {m: model.score_many(prepared[columns[m]]) for m, model in models.items()}
    out = []
    for i, path in enumerate(args.demos):
        parts = {m: scored[m][i] for m in models}
        scores = {m: p.total for m, p in parts.items()}
        # Each model's own tests, then only the most likely of the models given.
        among = belongs_among(list(scores.values()),
                              [models[m].accepts(parts[m]) for m in models])
        belongs = {m: bool(b) for m, b in zip(models, among)}
        best = max(models, key=lambda m: scores[m])
        out.append({"demo": path,
                    "log_likelihood": {m: v if math.isfinite(v) else None
                                       for m, v in scores.items()},
                    "belongs": belongs, "best": best,
                    "recognized": best if belongs[best] else None})
    result = {"models": list(args.models), "demos": out}
    print(json.dumps(result, indent=1) if args.json else _recognize_table(result))
    return 0


def _run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("task", metavar="TASK", help="a shipped task (fondue, hammer-static, "
                   "hammer-random, ball, sfigure, pick-place) or a task config .toml")
    p.add_argument("--out", metavar="DIR", help="output folder (default ./oc-imitation-out/TASK)")
    p.add_argument("--solver", metavar="NAME", help="QP solver backend, overriding the config's")
    p.add_argument("--sweep", metavar="ENGINE", help="cost-map sweep engine: batched "
                   "(default), serial, or dask (a dask.distributed cluster)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="with --sweep dask: scheduler "
                   "address (tcp://host:8786); without it a local cluster is started")
    p.add_argument("--force", action="store_true", help="run even if the estimated time "
                   "exceeds 10 minutes")
    _weights_flag(p)


def _weights(args: argparse.Namespace) -> WeightMode | None:
    """Return the ``--weights`` flag's mode, None when it is not given."""
    return None if args.weights is None else weight_mode(args.weights)


def _weights_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--weights", choices=WEIGHT_MODES, help="what the controller "
                   "weighs by: the constant weights of Eq. 5 (the paper) or the time-varying "
                   "W(t); overrides the config's [reproduction] weights")


@command("run", "run one of the paper's experiments end to end and write its figures", _run_args)
def _cmd_run(args: argparse.Namespace) -> int:
    from .tasks.config import load_task

    config = load_task(args.task, backend=args.solver, weights=_weights(args))  # a bad config
    from .tasks.run import run_config  # fails before the heavy imports

    out = args.out or str(Path("oc-imitation-out") / Path(args.task).stem)
    run_config(config, out, sweep=args.sweep, scheduler=args.scheduler, force=args.force)
    extra = {"pick_place": ", pick_place.png", "sfigure": ", sfigure.png"}.get(
        config.simulator.gesture, "")
    print(f"wrote model.npz, weights.png, weights_over_time.png, cost_map.png, trajectories.png"
          f"{extra}, scene.html, summary.json to {out}")
    return 0


def _pairs(values: list[str] | None, flag: str, parse: Callable[[str], object],
           once: bool = False) -> dict:
    """``NAME=VALUE`` flags as a dict.

    A malformed one (or, with ``once``, a repeated NAME) is an InputError naming the flag;
    otherwise the last of a repeated NAME holds.
    """
    out: dict = {}
    for item in values or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise InputError(flag, f"expected NAME=VALUE, got {item!r}")
        if once and name.strip() in out:
            raise InputError(flag, f"{name.strip()} given twice ({item!r}); give each NAME once")
        try:
            out[name.strip()] = parse(value)
        except ValueError as exc:
            raise InputError(flag, f"{item!r}: {exc}") from None
    return out


def _xyz(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    values = [float(p) for p in parts] if len(parts) == 3 else []
    if len(values) != 3 or not all(map(math.isfinite, values)):
        raise ValueError("expected three finite numbers X,Y,Z in m")
    return values[0], values[1], values[2]


def _angle(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError("expected a finite angle in rad")
    return value


def _reproduce_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", metavar="MODEL", help="model file written by learn or run")
    p.add_argument("--robot", required=True, metavar="URDF",
                   help="a shipped robot (hoap2) or the path of a URDF")
    p.add_argument("--end-effector", action="append", metavar="NAME=FRAME",
                   help="the robot frame that plays the model's end effector NAME (default: "
                   "the frame of the same name; NAME= drops it); repeatable")
    p.add_argument("--object", action="append", metavar="NAME=X,Y,Z",
                   help="where object NAME is now, m in the robot's base frame (default: where "
                   "it was in the demonstrations); repeatable")
    p.add_argument("--start", action="append", metavar="JOINT=RAD",
                   help="start angle of a joint (default: theta_d(0) for joints a joint signal "
                   "names, the middle of the range elsewhere); repeatable")
    p.add_argument("--solver", default="daqp", metavar="NAME",
                   help="solver backend (default daqp)")
    p.add_argument("--rate-hz", type=float, default=500.0, metavar="HZ",
                   help="rate of trajectory.csv (default 500)")
    p.add_argument("--max-acceleration", type=float, metavar="A", help="acceleration limit "
                   "of every joint, rad/s^2 (default: the --limits file's, else 7.5 rad/s^2, "
                   "1 m/s^2 for a prismatic joint)")
    p.add_argument("--max-jerk", type=float, metavar="J", help="jerk limit of every joint, "
                   "rad/s^3 (default: the --limits file's, else 3750 rad/s^3, 500 m/s^3 for a "
                   "prismatic joint)")
    _safety_flags(p)
    p.add_argument("--out", default=str(Path("oc-imitation-out") / "reproduce"), metavar="DIR",
                   help="output folder (default ./oc-imitation-out/reproduce)")
    p.add_argument("--json", action="store_true", help="print reproduction.json on stdout")
    p.add_argument("--weights", choices=WEIGHT_MODES, help="what the "
                   "controller weighs by: the constant weights of Eq. 5 or the time-varying "
                   "W(t) (default: the model's own, as learnt with learn --weights)")
    p.add_argument("--table", type=float, metavar="Z", help="a horizontal table whose top is "
                   "at height Z m in the robot's base frame; the links keep above it")
    p.add_argument("--obstacle", action="append", metavar="SHAPE",
                   help="box:X,Y,Z,SX,SY,SZ or sphere:X,Y,Z,R (m, base frame) the links keep "
                   "out of; repeatable")
    p.add_argument("--self-collision", action="store_true",
                   help="keep the links out of each other (all pairs but adjacent links and "
                   "those within the safety margin at the start)")
    p.add_argument("--srdf", metavar="FILE", help="an SRDF whose disable_collisions pairs are "
                   "not checked (implies --self-collision)")
    p.add_argument("--orientation", choices=("hold", "free"), help="what an end effector "
                   "without orientation signals does with its orientation: hold its start "
                   "orientation, or leave it free (default: free, with a note where at least 6 "
                   "joints move it; see docs/orientation.md)")
    _robot_output_args(p)


def _safety_flags(p: argparse.ArgumentParser) -> None:
    """``reproduce``'s flags of docs/safety.md: the start, the approach, the limits, --strict."""
    p.add_argument("--start-from", metavar="FILE", help="the robot's current posture: a JSON "
                   "object {joint: rad} or a CSV (header of joint names, last row the posture); "
                   "--start overrides it joint by joint")
    p.add_argument("--approach-speed", type=float, metavar="M_PER_S", help="peak speed of "
                   "every end effector during the approach, m/s (default: the demonstrations' "
                   "peak hand speed)")
    p.add_argument("--speed-scale", type=float, default=1.0, metavar="S", help="0 < S <= 1: "
                   "play the whole trajectory S times as fast (default 1)")
    p.add_argument("--limits", metavar="FILE", help="a MoveIt joint_limits.yaml (max_velocity, "
                   "max_acceleration, max_jerk with their has_* flags)")
    p.add_argument("--joint-signals", default="keep", metavar="keep|drop|NAME,...",
                   help="which of the model's joint signals to apply by name: keep (default), "
                   "drop (reproduce through the hand and relative signals only), or those named")
    p.add_argument("--strict", action="store_true", help="exit 3 when the reproduction is not "
                   "feasible (the outputs are still written)")


def _start_posture(args: argparse.Namespace, urdf: Path) -> dict[str, float]:
    """``--start-from`` then ``--start``: the start angles by joint name."""
    start = _pairs(args.start, "--start", _angle)
    if not args.start_from:
        return start
    from .kinematics.robot import read_urdf
    from .kinematics.start_file import check_joints, read_start_posture

    posture = read_start_posture(args.start_from)
    model = read_urdf(urdf)
    check_joints(posture, [model.names[j] for j in range(1, model.njoints)], args.start_from)
    return {**posture, **start}


def _gentle(args: argparse.Namespace) -> Gentle:
    """``reproduce``'s :class:`~oc_imitation.imitate.gentle.Gentle` settings."""
    from .imitate.gentle import Gentle
    from .kinematics.limits_file import read_joint_limits

    limits = read_joint_limits(args.limits) if args.limits else None
    gentle = Gentle(args.approach_speed, args.speed_scale, limits)
    gentle.check()
    return gentle


def _robot_urdf(text: str) -> Path:
    """Resolve ``--robot`` to a URDF path.

    ``--robot``: a file path (a folder or a suffix in it, or an existing file), else a
    shipped robot's URDF, else a one-line error naming the shipped ones.
    """
    from .resources import robot_names, robot_path

    path = Path(text)
    if path.is_file() or path.suffix or len(path.parts) > 1:
        return path  # a missing one is named by read_urdf
    shipped = robot_path(text)
    if shipped.is_file():
        return shipped
    names = ", ".join(robot_names())
    raise InputError("--robot", f"{text}: no such URDF file, nor a shipped robot ({names})")


@command("reproduce", "reproduce a model on a robot (URDF) and write the jerk-limited "
         "trajectory to dispatch", _reproduce_args)
def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .control.backends import available_backends, backend_installed
    from .exceptions import BackendError

    frames = _pairs(args.end_effector, "--end-effector", str.strip)
    objects = _pairs(args.object, "--object", _xyz, once=True)  # two places: which one?
    urdf = _robot_urdf(args.robot)
    start = _start_posture(args, urdf)
    gentle = _gentle(args)
    if not backend_installed(args.solver):  # imports that backend only
        raise BackendError("--solver", f"unknown backend {args.solver!r}; choose one of "
                           f"{', '.join(available_backends())}")
    from .fileio import check_output_dir, check_own_folder, remove_stale_temps
    from .imitate.dispatch import (
        DEVIATION_WARNING,
        LATER_OUTPUTS,
        OUTPUTS,
        DispatchSettings,
        dispatch_summary,
        reproduce_on_robot,
        write_dispatch,
    )
    from .imitate.orientation import could_hold
    from .model import TaskModel

    check_own_folder(args.out, (*OUTPUTS, *LATER_OUTPUTS))  # replaced whole: nothing else in it
    check_output_dir(args.out, OUTPUTS)  # writable, before any work
    _check_robot_outputs(args)
    remove_stale_temps(args.out)  # what a killed reproduce left behind

    from .imitate.plausible import check_reach
    from .kinematics.collision import parse_obstacle, table

    check_reach(urdf, objects)  # millimetres for metres, before any work
    obstacles = [parse_obstacle(text, k) for k, text in enumerate(args.obstacle or [])]
    if args.table is not None:
        if not math.isfinite(args.table):
            raise InputError("--table", f"must be a finite height in m, got {args.table}")
        obstacles.insert(0, table(args.table))
    if args.srdf is not None and not Path(args.srdf).is_file():
        raise InputError(args.srdf, "SRDF file not found")
    model = TaskModel.load(args.model)
    settings = DispatchSettings(args.solver, args.rate_hz, args.max_acceleration, args.max_jerk,
                                _weights(args), gentle, args.joint_signals, tuple(obstacles),
                                args.self_collision, args.srdf, args.orientation)
    dispatch = reproduce_on_robot(model, urdf, frames, objects, start, settings,
                                  source=args.model)
    summary = {"run_id": _reproduce_run_id(args), **dispatch_summary(dispatch, args.model,
                                                                     args.robot)}
    loose = could_hold(dispatch.placement.robot, dispatch.placement.frames, dispatch.orientation)
    if args.orientation is None and loose:
        print(f"oc-imitation: note: the orientation of {', '.join(loose)} is free (the model has "
              "no orientation signals): the tool may swing; --orientation hold keeps its start "
              "orientation", file=sys.stderr)
    if summary["dropped_signals"]:
        print(f"oc-imitation: {args.robot} cannot imitate {len(summary['dropped_signals'])} "
              f"signal(s), dropped: {', '.join(summary['dropped_signals'])}", file=sys.stderr)
    if summary["continuous_joints"]:
        print(f"oc-imitation: {args.robot}: continuous joint(s) held within limits: " + ", ".join(
            f"{j} [{lo:.3g}, {hi:.3g}] rad" for j, (lo, hi) in summary["continuous_joints"].items()),
            file=sys.stderr)
    write_dispatch(dispatch, args.out, summary)
    _write_robot_outputs(args, dispatch)
    sm = summary["smoothing"]
    if sm["max_deviation_rad"] > DEVIATION_WARNING:
        print(f"oc-imitation: warning: the dispatched trajectory deviates from the controller's "
              f"steps by up to {sm['max_deviation_rad']:.3f} rad (it falls behind them by up to "
              f"{sm['max_lag_s']:.2f} s): they change faster than the acceleration and jerk "
              f"limits allow", file=sys.stderr)
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        errors = ", ".join(f"{ee} {e:.1f} mm" for ee, e in summary["hand_error_mm"].items())
        print(f"wrote trajectory.csv, reproduction.json, reproduction.png, scene.html to {args.out}: "
              f"H = {summary['H']:.3f}, {'feasible' if summary['feasible'] else 'NOT feasible'}"
              f", hand error {errors or 'n/a'}, {sm['duration_s']:.2f} s at {args.rate_hz:g} Hz"
              f" (approach {sm['approach_s']:.2f} s, then the controller's steps within "
              f"{sm['max_deviation_rad']:.3f} rad)")
    if not summary["feasible"]:
        print(f"oc-imitation: NOT feasible: {'; '.join(summary['infeasible_because'])}",
              file=sys.stderr)
        return 3 if args.strict else 0
    return 0


def _robot_output_args(p: argparse.ArgumentParser) -> None:
    """``reproduce``'s outputs for a robot: the ROS 2 bag and the MuJoCo check."""
    p.add_argument("--ros2-bag", metavar="DIR", help="also write the trajectory as a rosbag2 "
                   "folder (MCAP, one trajectory_msgs/msg/JointTrajectory on /joint_trajectory) "
                   "and its follow_joint_trajectory_goal.yaml for ros2 action send_goal")
    p.add_argument("--simulate", action="store_true", help="then play trajectory.csv on the "
                   "robot in MuJoCo and write simulation.json and simulation.csv (as simulate)")
    _carry_arg(p)


def _carry_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--carry", metavar="TASK", help="in the simulation, carry the box of the "
                   "task's [carry] table (a shipped task name or a config): a free body and "
                   "the hand's suction gripper, closed and opened with the task's phases")


def _carry(task: str | None) -> Carry | None:
    """Read the ``[carry]`` of the task config ``task`` (``--carry``); None without the flag."""
    if task is None:
        return None
    from .tasks.config import load_task

    carry = load_task(task).carry
    if carry is None:
        raise InputError("--carry", f"task {task!r} has no [carry] table")
    return carry


def _check_robot_outputs(args: argparse.Namespace) -> None:
    """Check, before any work, that the robot outputs asked for can be written.

    The bag's folder and the simulation's files must be writable, and the libraries they need
    installed.
    """
    import importlib.util

    from .fileio import check_output_dir

    if args.ros2_bag:
        from .export.ros2 import bag_outputs

        if Path(args.ros2_bag).resolve() == Path(args.out).resolve():
            raise InputError("--ros2-bag", "give the bag a folder of its own, not --out")
        if importlib.util.find_spec("rosbags") is None or importlib.util.find_spec("yaml") is None:
            raise DependencyError("--ros2-bag needs rosbags and pyyaml: pip install "
                                  "'oc-imitation[ros]'")
        check_output_dir(args.ros2_bag, bag_outputs(args.ros2_bag))
    if args.carry is not None and not args.simulate:
        raise InputError("--carry", "is a setting of the simulation: give --simulate too")
    if args.simulate:
        from .simulate.folder import OUTPUTS

        _carry(args.carry)  # a bad task config is refused before the reproduction
        if importlib.util.find_spec("mujoco") is None:
            raise DependencyError("--simulate needs MuJoCo: pip install 'oc-imitation[sim]'")
        check_output_dir(args.out, OUTPUTS)


def _write_robot_outputs(args: argparse.Namespace, dispatch: Dispatch) -> None:
    """After ``reproduce`` wrote its folder: the ROS 2 bag, then the simulation."""
    if args.ros2_bag:
        from .export.ros2 import JointTrajectory, write_ros2_bag

        sm = dispatch.smoothed
        write_ros2_bag(JointTrajectory(tuple(dispatch.placement.robot.joint_names), sm.t,
                                       sm.position, sm.velocity, sm.acceleration), args.ros2_bag)
        print(f"oc-imitation: wrote the ROS 2 bag {args.ros2_bag} and its "
              "follow_joint_trajectory_goal.yaml", file=sys.stderr)
    if args.simulate:
        from .simulate import SimulationSettings

        _simulate_folder(args.out, as_json=False, seconds_after=SimulationSettings().seconds_after,
                         stream=sys.stderr if args.json else sys.stdout, carry=_carry(args.carry))


def _simulate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", metavar="DIR", help="a reproduce output folder (trajectory.csv, "
                   "reproduction.json)")
    p.add_argument("--seconds-after", type=float, default=0.5, metavar="S",
                   help="simulated time after the trajectory's end, set point held (default 0.5)")
    p.add_argument("--free-object", action="append", default=[], metavar="NAME",
                   help="make object NAME a free body that collides, besides those the task "
                   "moves (reproduction.json's moving_objects); repeatable")
    p.add_argument("--robot", metavar="URDF", help="the robot's URDF (default: the one "
                   "reproduction.json names)")
    _carry_arg(p)
    _json_flag(p)


@command("simulate", "play a reproduction's trajectory.csv on the robot in MuJoCo and write "
         "simulation.json and simulation.csv", _simulate_args)
def _cmd_simulate(args: argparse.Namespace) -> int:
    _simulate_folder(args.folder, as_json=args.json, seconds_after=args.seconds_after,
                     free=tuple(args.free_object), robot=args.robot, stream=sys.stdout,
                     carry=_carry(args.carry))
    return 0


def _simulate_folder(folder: str, as_json: bool, seconds_after: float, free: tuple[str, ...] = (),
                     robot: str | None = None, stream: TextIO | None = None,
                     carry: Carry | None = None) -> None:
    """Simulate a reproduce folder, write its simulation files, print the summary.

    The summary goes to ``stream``: stdout, or stderr when ``reproduce --json`` prints its own.
    """
    from .fileio import check_output_dir
    from .simulate import SimulationSettings, read_folder, simulate, simulation_summary, write_simulation
    from .simulate.folder import OUTPUTS
    from .simulate.run import free_objects

    if not (math.isfinite(seconds_after) and seconds_after >= 0):
        raise InputError("--seconds-after", f"must be a number >= 0, got {seconds_after}")
    check_output_dir(folder, OUTPUTS)
    scene = read_folder(folder, robot)
    unknown = [o for o in free if o not in scene.objects]
    if unknown:
        raise InputError("--free-object", f"{', '.join(unknown)} is not an object of the "
                         f"reproduction ({', '.join(scene.objects) or 'it has none'})")
    settings = SimulationSettings(seconds_after=seconds_after, free_objects=free, carry=carry)
    sim = simulate(scene, settings)
    summary = simulation_summary(sim, scene, free_objects(scene, settings), carry)
    write_simulation(folder, sim, scene, summary)
    if summary["meshes_not_loaded"]:
        print(f"oc-imitation: {len(summary['meshes_not_loaded'])} collision mesh(es) of the URDF "
              "not loaded (not STL/OBJ, or outside its package): those links collide with their "
              "collision primitives only", file=sys.stderr)
    if as_json:
        print(json.dumps(summary, indent=1))
        return
    worst = max(summary["tracking_error_rad"].items(), key=lambda kv: kv[1]["max"] or 0.0)
    hands = ", ".join(f"{ee} {e['max']:.1f} mm" for ee, e in summary["hand_error_mm"].items())
    over = summary["joints_over_effort"]
    lifted = "".join(f", {o} rose {v['rise'] * 100:.1f} cm"
                     f"{' and was dropped' if summary['dropped'][o] else ''}"
                     for o, v in summary["object_lift_m"].items())
    lifted += "".join(f", {o} left {v['target_distance_mm']:.1f} mm from {v['target']}"
                      if v["held_s"] is not None else f", {o} never held"
                      for o, v in summary["carried"].items())
    print(f"wrote simulation.json, simulation.csv to {folder}: joints within "
          f"{worst[1]['max']:.4f} rad ({worst[0]}), hands within {hands}, "
          f"{'effort over the URDF limit at ' + ', '.join(over) if over else 'effort within limits'}"
          f", {len(summary['contacts'])} contact pair(s){lifted}",
          file=stream)


def _settings(args: argparse.Namespace, *aside: str) -> dict[str, object]:
    """Every setting of a command as its run id reads them.

    All its arguments but how it prints and those named ``aside``.
    """
    return {k: v for k, v in sorted(vars(args).items()) if k not in ("handler", "json", *aside)}


def _reproduce_run_id(args: argparse.Namespace) -> str:
    """``reproduce``'s run id (:mod:`.provenance`): the model's and the URDF's bytes and every setting."""
    from .provenance import file_digest, run_id

    return run_id("reproduce", file_digest(args.model), file_digest(_robot_urdf(args.robot)),
                  _settings(args))


def _learn_run_id(args: argparse.Namespace) -> str:
    """``learn``'s run id (:mod:`.provenance`).

    The names and bytes of the demo folder's files it reads, the URDF's bytes (``--robot``) and
    every other setting; not where the folder is nor where the model goes, so the same data learnt
    anywhere gives the same model bytes.
    """
    from .demonstrations.io import input_files
    from .provenance import file_digest, run_id

    inputs = [(p.name, file_digest(p)) for p in input_files(args.demo_dir)]
    robot = file_digest(_robot_urdf(args.robot)) if args.robot else None
    return run_id("learn", inputs, robot, _settings(args, "demo_dir", "out"))


def _os_error_line(exc: OSError) -> str:
    """One line for an error of the machine: a full disk or quota, no memory, an I/O error."""
    import errno

    where = f"{exc.filename}: " if exc.filename else ""
    hint = {errno.ENOSPC: "free some space or write the output elsewhere",
            errno.EDQUOT: "free some space or write the output elsewhere",
            errno.ENOMEM: "make the input or the config smaller"}.get(
                exc.errno or 0, "check the file system and try again")
    return (f"oc-imitation: {where}{exc.strerror or exc}; {hint}; no output was left "
            "half-written").replace("\n", " ")


def _show_warning(message: Any, category: type[Warning], filename: str, lineno: int, file: Any = None,
                  line: str | None = None) -> None:
    """Show an :class:`InputWarning` as one line on stderr, other warnings as Python does."""
    if issubclass(category, InputWarning):
        print(f"oc-imitation: warning: {message}".replace("\n", " "), file=sys.stderr)
    else:
        _python_show_warning(message, category, filename, lineno, file, line)


_python_show_warning = warnings.showwarning


def _quiet_stdout() -> None:
    """Silence stdout after a broken pipe.

    After a broken pipe (``oc-imitation inspect --json M | head -1``): send what is left
    of stdout, and its flush at exit, to /dev/null instead of a second BrokenPipeError.
    """
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


class _Terminated(BaseException):
    """SIGTERM, raised where the program is (as SIGINT raises KeyboardInterrupt)."""


#: The signal that ended this command, once one has. A signal that arrives while a C extension
#: initialises (matplotlib's backend, say) surfaces as that import's ImportError, not as the
#: exception its handler raised, so the exit code is decided by this record.
_stopped_by: list[str] = []


def _terminate(signum: int, frame: object) -> None:
    _stopped_by.append("SIGTERM")
    raise _Terminated()


def _interrupt(signum: int, frame: object) -> None:
    _stopped_by.append("SIGINT")
    raise KeyboardInterrupt()


#: Exit codes of a command ended by SIGINT and by SIGTERM (128 + the signal's number).
INTERRUPTED, TERMINATED = 130, 143


def _ended(signal_name: str) -> int:
    """Say that ``signal_name`` ended the command; its exit code."""
    print(f"oc-imitation: stopped by {signal_name}; each output folder holds one complete set "
          "(the earlier one, or none), never a part of this run's", file=sys.stderr)
    return INTERRUPTED if signal_name == "SIGINT" else TERMINATED


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``oc-imitation`` console script; returns the exit code."""
    import signal

    _stopped_by.clear()
    try:
        previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, _terminate),
                    signal.SIGINT: signal.signal(signal.SIGINT, _interrupt)}
    except ValueError:  # not the main thread: leave the signals alone
        previous = {}
    try:
        code = _main(argv)
    except BaseException:
        if not _stopped_by:
            raise
        return _ended(_stopped_by[0])
    finally:
        for signum, handler in previous.items():
            if handler is not None:  # None: a handler not set from Python, left as it is
                signal.signal(signum, handler)
    # a signal turned into another error on its way out (an ImportError, a DependencyError)
    return _ended(_stopped_by[0]) if _stopped_by and code != 0 else code


def _main(argv: list[str] | None) -> int:
    """:func:`main` within its signal handling."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", InputWarning)
            warnings.showwarning = _show_warning
            args = build_parser().parse_args(argv)
            code = args.handler(args)
            sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
            return code
    except BrokenPipeError:  # the reader went away: not an error of ours, and nothing to say
        _quiet_stdout()
        return 141
    except MemoryError:
        print("oc-imitation: out of memory; make the input or the config smaller",
              file=sys.stderr)
        return 1
    except _UsageError as exc:
        print(str(exc).replace("\n", " "), file=sys.stderr)
        return 2
    except OSError as exc:  # the machine's fault (a full disk, no memory): exit 1, one line
        print(_os_error_line(exc), file=sys.stderr)
        return 1
    except InputError as exc:
        print(f"oc-imitation: {exc}".replace("\n", " "), file=sys.stderr)
        return 2
    except DependencyError as exc:  # the environment's fault, not the input's: exit 1
        print(f"oc-imitation: {exc}".replace("\n", " "), file=sys.stderr)
        return 1
    except SolverError as exc:  # not the user's fault: exit 1, still one line
        hint = ("try other --max-acceleration / --max-jerk" if exc.backend == "ruckig"
                else "try another --solver")
        print(f"oc-imitation: {exc}; {hint}".replace("\n", " "), file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
