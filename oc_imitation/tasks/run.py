"""One experiment of the paper end to end (Secs. 3-4): ``oc-imitation run TASK``.

:func:`run_config` is a sequence of named steps, each returning a typed result (:mod:`.steps`):
check the run (:func:`check_run`: engines, time budget, output folder) -> simulate the
kinesthetic demonstrations, write them as a demo folder, read it back and learn
(:func:`.imitation.learn_task`; ``model.npz``) -> cost map over the workspace grid and the 4
object positions of the figures (:func:`.steps.sweep`, picked from the map by
:mod:`.positions` unless the config lists them) -> reproductions there, kept above the table
(:func:`.steps.reproduce_shown`, which passes over a position infeasible with it) ->
``weights.png``, ``weights_over_time.png`` (W(t)), ``cost_map.png``,
``trajectories.png`` and ``scene.html`` -> the gesture's own step, if it has one
(:data:`GESTURE_STEPS`: ``sfigure.png`` of Figs. 1-2, :mod:`.sfigure`; ``pick_place.png``,
:mod:`.pick_place`) -> ``summary.json`` (:class:`.steps.Summary`).
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..exceptions import BackendError, ConfigError, InputError
from ..fileio import atomic_write_text, check_output_dir, check_own_folder, remove_stale_temps, staged_output
from ..metric.schedule import WeightMode
from ..provenance import run_id
from ..sweeps.cost_map import ENGINES
from . import steps
from .budget import MAX_SECONDS, duration_text, estimate_seconds
from .config import TaskConfig, load_task
from .imitation import Learnt, learn_task
from .steps import SummaryPart


def stderr_progress(message: str) -> None:
    """Default progress report: one line on stderr."""
    print(message, file=sys.stderr, flush=True)


#: The files ``run`` writes in its output folder (besides ``demos/``).
OUTPUTS = ("model.npz", "weights.png", "weights_over_time.png", "cost_map.png",
           "trajectories.png", "scene.html", "sfigure.png", "pick_place.png", "summary.json")


def check_budget(config: TaskConfig, sweep: str | None = None, scheduler: str | None = None,
                 force: bool = False) -> None:
    """Refuse a run estimated longer than :data:`.budget.MAX_SECONDS` on this machine.

    Unless ``force`` or a Dask cluster (``scheduler``) is given.

    Raises
    ------
    ConfigError
        Naming the estimate and the config's sizes.
    """
    seconds = estimate_seconds(config, sweep)
    if force or scheduler or config.grid.scheduler or seconds <= MAX_SECONDS:
        return
    sim, n = config.simulator, config.grid.n
    raise ConfigError(config.source, f"this run would take about {duration_text(seconds)} here "
                      f"(more than {duration_text(MAX_SECONDS)}: [grid] n = {list(n)}, "
                      f"[reproduction] n_samples = {config.reproduction.n_samples}, "
                      f"[simulator] n_demos = {sim.n_demos}, duration up to {sim.duration[1]:g} s "
                      f"at {sim.sim_rate_hz:g} Hz); make it smaller, pass --force, or give a Dask "
                      "cluster with --scheduler")


def check_run(config: TaskConfig, out_dir: str | os.PathLike, sweep: str | None = None,
              scheduler: str | None = None, force: bool = False) -> Path:
    """Everything that can refuse the run, before its minutes of work.

    The sweep engine, the time budget (:func:`check_budget`) and the output folder (writable,
    holding nothing but the outputs of a run, none taken by a folder, a device or a FIFO); then
    what a killed run left there is removed. The folder itself is written whole at the end
    (:func:`~oc_imitation.fileio.staged_output`).

    Returns
    -------
    Path
        The output folder.
    """
    if sweep is not None and sweep not in ENGINES:
        raise BackendError("--sweep", f"unknown sweep engine {sweep!r}; choose one of "
                           f"{', '.join(ENGINES)}")
    check_budget(config, sweep, scheduler, force)
    check_own_folder(out_dir, (*OUTPUTS, "demos"))
    out = check_output_dir(out_dir, OUTPUTS)  # created only once the run is complete
    if (out / "demos").exists() and not (out / "demos").is_dir():
        raise InputError(out / "demos", "exists and is not a folder; remove it or give "
                         "another --out")
    for folder in (out, out / "demos"):
        remove_stale_temps(folder)
    return out


def _sfigure_step(learnt: Learnt, out: Path, say: Callable[[str], None]) -> SummaryPart:
    from .sfigure import write_sfigure
    return write_sfigure(learnt, out / "sfigure.png")


def _pick_place_step(learnt: Learnt, out: Path, say: Callable[[str], None]) -> SummaryPart:
    from .pick_place import write_comparison
    say(f"[{learnt.config.name}] reproducing with constant and time-varying weights")
    return write_comparison(learnt.config, learnt.demos, learnt.model, out / "pick_place.png")


#: A gesture's own run step after the generic ones: gesture -> step(learnt, out, say).
GESTURE_STEPS: dict[str, Callable[[Learnt, Path, Callable[[str], None]], SummaryPart]] = {
    "sfigure": _sfigure_step,       # Figs. 1-2: another body demonstrated
    "pick_place": _pick_place_step,  # W(t) against constant weights
}


def run_config(config: TaskConfig, out_dir: str | os.PathLike,
               progress: Callable[[str], None] | None = stderr_progress,
               sweep: str | None = None, scheduler: str | None = None,
               force: bool = False) -> dict:
    """Run a loaded task config end to end (see the module docstring).

    The arguments and the result are those of :func:`run_task`.
    """
    say = progress or (lambda _m: None)
    start = time.perf_counter()
    out = check_run(config, out_dir, sweep, scheduler, force)
    rid = run_id("run", repr(config), sweep, scheduler)
    with staged_output(out, (*OUTPUTS, "demos")) as staging:  # swapped in whole at the end
        say(f"[{config.name}] simulating {config.simulator.n_demos} kinesthetic demonstrations")
        learnt = learn_task(config, staging / "demos", progress=say, run_id=rid)
        learnt.model.save(staging / "model.npz")  # for `oc-imitation reproduce` on any robot
        nu, nv = config.grid.n
        say(f"[{config.name}] cost map: {nu * nv} reproductions on a {nu} x {nv} grid")
        swept = steps.sweep(learnt, sweep, scheduler, progress=lambda i, n: say(
            f"  row {i}/{n}") if i % 5 == 0 or i == n else None)
        swept, reproductions = steps.reproduce_shown(learnt, swept)
        say(f"[{config.name}] writing figures to {out}")
        steps.write_figures(staging, learnt, swept, reproductions, steps.demonstrated_paths(
            learnt.demos, learnt.imitation.robot.end_effectors))
        gesture_step = GESTURE_STEPS.get(config.simulator.gesture)
        parts = () if gesture_step is None else (gesture_step(learnt, staging, say),)
        summary = {"run_id": rid, **steps.Summary(learnt, swept, reproductions, parts,
                                                  seconds=time.perf_counter() - start).json()}
        atomic_write_text(staging / "summary.json", json.dumps(summary, indent=1) + "\n")
    say(f"[{config.name}] done in {summary['seconds']} s")
    return summary


@dataclass(frozen=True)
class RunOptions:
    """What the ``run`` command's flags override in a task's config.

    Attributes
    ----------
    backend : str, optional
        Solver backend overriding the config's (``--solver``).
    sweep : {"serial", "batched", "dask"}, optional
        Cost-map sweep engine overriding ``[grid] sweep`` (``--sweep``).
    scheduler : str, optional
        Dask scheduler address overriding ``[grid] scheduler`` (``--scheduler``).
    weights : WeightMode, optional
        What the controller weighs by, overriding ``[reproduction] weights`` (``--weights``).
    force : bool
        Run even when the estimated time exceeds :data:`.budget.MAX_SECONDS` (``--force``).
    """

    backend: str | None = None
    sweep: str | None = None
    scheduler: str | None = None
    weights: WeightMode | None = None
    force: bool = False


def run_task(name_or_path: str | os.PathLike, out_dir: str | os.PathLike,
             options: RunOptions = RunOptions(),
             progress: Callable[[str], None] | None = stderr_progress,
             overrides: dict | None = None) -> dict:
    """Run one task end to end and write its model, figures and ``summary.json``.

    Parameters
    ----------
    name_or_path : str or path-like
        Shipped task name (``"fondue"``) or a config path.
    out_dir : path-like
        Output folder (created); the simulated demonstrations go to ``out_dir/demos``.
    options : RunOptions
        What overrides the config (the ``run`` command's flags).
    progress : callable(str), optional
        Receives progress lines (default: stderr); None for silence.
    overrides : dict, optional
        Config tables merged over the file's (see :func:`.config.load_task`).

    Returns
    -------
    dict
        The summary written to ``summary.json`` (:meth:`.steps.Summary.json`).
    """
    config = load_task(name_or_path, backend=options.backend, overrides=overrides,
                       weights=options.weights)
    return run_config(config, out_dir, progress, options.sweep, options.scheduler,
                      options.force)
