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

from .exceptions import DependencyError, InputError, InputWarning, SolverError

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
    """The parser with every registered subcommand."""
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
    p.add_argument("--weights", choices=("constant", "time-varying"), default="constant",
                   help="constant (Eq. 5, default): encode the signals whose weight is >= 0.1; "
                   "time-varying: also those that matter in one phase only, and reproduce by W(t)")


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
    from .model import TaskModel  # hmmlearn loads only once the data is known to be good

    model = TaskModel(max_states=args.max_states, random_state=args.seed,
                      weights=args.weights).fit(demo_set)
    model.save(args.out)
    print(f"{args.out}: {int(model.kept_.sum())}/{len(model.signals_)} signals kept, "
          f"{model.n_states_} states")
    return 0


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
    over_time = summary["weights_mode"] == "time-varying"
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
    label = dict(zip(models, labels))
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
    columns = {m: [names.index(s.name) for s in model.signals_] for m, model in models.items()}
    out = []
    for path in args.demos:
        values = load_demo_csv(path, signals).values
        parts = {m: model.score_parts(values[:, columns[m]]) for m, model in models.items()}
        scores = {m: p.total for m, p in parts.items()}
        belongs = {m: models[m].accepts(parts[m]) for m in models}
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
    p.add_argument("--solver", metavar="NAME", help="solver backend, overriding the config's")
    p.add_argument("--backend", metavar="ENGINE", help="cost-map sweep: batched (default), "
                   "serial, or dask (a dask.distributed cluster)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="with --backend dask: scheduler "
                   "address (tcp://host:8786); without it a local cluster is started")
    p.add_argument("--force", action="store_true", help="run even if the estimated time "
                   "exceeds 10 minutes")
    _weights_flag(p)


def _weights_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--weights", choices=("constant", "time-varying"), help="what the controller "
                   "weighs by: the constant weights of Eq. 5 (the paper) or the time-varying "
                   "W(t); overrides the config's [reproduction] weights")


@command("run", "run one of the paper's experiments end to end and write its figures", _run_args)
def _cmd_run(args: argparse.Namespace) -> int:
    from .tasks.config import load_task

    config = load_task(args.task, backend=args.solver, weights=args.weights)  # a bad config
    from .tasks.run import run_config  # fails before the heavy imports

    out = args.out or str(Path("oc-imitation-out") / Path(args.task).stem)
    run_config(config, out, sweep=args.backend, scheduler=args.scheduler, force=args.force)
    extra = {"pick_place": ", pick_place.png", "sfigure": ", sfigure.png"}.get(
        config.simulator.gesture, "")
    print(f"wrote model.npz, weights.png, weights_over_time.png, cost_map.png, trajectories.png"
          f"{extra}, scene.html, summary.json to {out}")
    return 0


def _pairs(values: list[str] | None, flag: str, parse: Callable[[str], object]) -> dict:
    """``NAME=VALUE`` flags as a dict; a malformed one is an InputError naming the flag."""
    out: dict = {}
    for item in values or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise InputError(flag, f"expected NAME=VALUE, got {item!r}")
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
                   "of every joint, rad/s^2 (default: velocity limit x the control rate)")
    p.add_argument("--max-jerk", type=float, metavar="J", help="jerk limit of every joint, "
                   "rad/s^3 (default: acceleration limit x the control rate)")
    p.add_argument("--out", default=str(Path("oc-imitation-out") / "reproduce"), metavar="DIR",
                   help="output folder (default ./oc-imitation-out/reproduce)")
    p.add_argument("--json", action="store_true", help="print reproduction.json on stdout")
    p.add_argument("--weights", choices=("constant", "time-varying"), help="what the "
                   "controller weighs by: the constant weights of Eq. 5 or the time-varying "
                   "W(t) (default: the model's own, as learnt with learn --weights)")
    p.add_argument("--orientation", choices=("hold", "free"), help="what an end effector "
                   "without orientation signals does with its orientation: hold its start "
                   "orientation, or leave it free (default: free, with a note where at least 6 "
                   "joints move it; see docs/orientation.md)")


def _robot_urdf(text: str) -> Path:
    """``--robot``: a file path (a folder or a suffix in it, or an existing file), else a
    shipped robot's URDF, else a one-line error naming the shipped ones."""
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
    objects = _pairs(args.object, "--object", _xyz)
    start = _pairs(args.start, "--start", _angle)
    if not backend_installed(args.solver):  # imports that backend only
        raise BackendError("--solver", f"unknown backend {args.solver!r}; choose one of "
                           f"{', '.join(available_backends())}")
    from .fileio import check_output_dir, remove_stale_temps
    from .imitate.dispatch import (DEVIATION_WARNING, OUTPUTS, dispatch_summary,
                                   reproduce_on_robot, write_dispatch)
    from .imitate.orientation import could_hold
    from .model import TaskModel

    check_output_dir(args.out, OUTPUTS)  # writable, before any work
    remove_stale_temps(args.out)  # what a killed reproduce left behind

    model = TaskModel.load(args.model)
    dispatch = reproduce_on_robot(model, _robot_urdf(args.robot), frames, objects, start,
                                  args.solver, args.rate_hz, args.max_acceleration,
                                  args.max_jerk, source=args.model, weights=args.weights,
                                  orientation=args.orientation)
    summary = dispatch_summary(dispatch, args.model, args.robot)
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
    return 0


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """An :class:`InputWarning` is one line on stderr; other warnings as Python shows them."""
    if issubclass(category, InputWarning):
        print(f"oc-imitation: warning: {message}".replace("\n", " "), file=sys.stderr)
    else:
        _python_show_warning(message, category, filename, lineno, file, line)


_python_show_warning = warnings.showwarning


def _quiet_stdout() -> None:
    """After a broken pipe (``oc-imitation inspect --json M | head -1``): send what is left
    of stdout, and its flush at exit, to /dev/null instead of a second BrokenPipeError."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``oc-imitation`` console script; returns the exit code."""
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
