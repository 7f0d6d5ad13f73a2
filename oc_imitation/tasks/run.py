"""One experiment of the paper end to end (Secs. 3-4): ``oc-imitation run TASK``.

simulate the kinesthetic demonstrations -> write them as a demo folder and read it back ->
learn (:class:`~oc_imitation.model.TaskModel`, written as ``model.npz``) -> cost map over the
workspace grid ->
reproduce at 4 object positions (picked from the map, :mod:`.positions`, unless the config
lists them) -> ``weights.png``, ``weights_over_time.png`` (W(t), issue 15), ``cost_map.png``,
``trajectories.png`` and ``summary.json`` in the output folder (and, for the pick-and-place
task, ``pick_place.png``: :mod:`.pick_place`).
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable

import numpy as np

from ..demonstrations.dataset import AXES, HANDS
from ..demonstrations.io import load_demo_folder
from ..exceptions import BackendError, ConfigError, InputError
from ..fileio import (atomic_write_text, check_destination, json_number, output_dir,
                      remove_stale_temps)
from ..imitate import APPROACH, reproduce_at
from ..plots.figures import cost_map_figure, weights_figure
from ..plots.trajectories import trajectories_figure
from ..plots.weights_time import weights_over_time_figure
from ..sweeps.cost_map import ENGINES, cost_map
from .budget import MAX_SECONDS, duration_text, estimate_seconds
from .config import TaskConfig, load_task
from .imitation import task_imitation
from .positions import pick_positions
from .scene import write_run_scene
from .simulator import simulate_to_folder


def stderr_progress(message: str) -> None:
    """Default progress report: one line on stderr."""
    print(message, file=sys.stderr, flush=True)


#: The files ``run`` writes in its output folder (besides ``demos/``).
OUTPUTS = ("model.npz", "weights.png", "cost_map.png", "trajectories.png", "scene.html",
           "sfigure.png", "summary.json")


def check_budget(config: TaskConfig, sweep: str | None = None, scheduler: str | None = None,
                 force: bool = False) -> None:
    """Refuse a run estimated longer than :data:`.budget.MAX_SECONDS` on this machine, unless
    ``force`` or a Dask cluster (``scheduler``) is given.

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


def run_task(name_or_path: str | os.PathLike, out_dir: str | os.PathLike,
             backend: str | None = None, progress: Callable[[str], None] | None = stderr_progress,
             overrides: dict | None = None, sweep: str | None = None,
             scheduler: str | None = None, weights: str | None = None,
             force: bool = False) -> dict:
    """Run one task end to end and write its model, figures and ``summary.json``.

    Parameters
    ----------
    name_or_path : str or path-like
        Shipped task name (``"fondue"``) or a config path.
    out_dir : path-like
        Output folder (created); the simulated demonstrations go to ``out_dir/demos``.
    backend : str, optional
        Solver backend overriding the config's (``--solver``).
    progress : callable(str), optional
        Receives progress lines (default: stderr); None for silence.
    overrides : dict, optional
        Config tables merged over the file's (see :func:`.config.load_task`).
    sweep : {"serial", "batched", "dask"}, optional
        Cost-map engine overriding ``[grid] backend`` (``--backend``).
    scheduler : str, optional
        Dask scheduler address overriding ``[grid] scheduler`` (``--scheduler``).
    weights : {"constant", "time-varying"}, optional
        What the controller weighs by, overriding ``[reproduction] weights`` (``--weights``).
    force : bool
        Run even when the estimated time exceeds :data:`.budget.MAX_SECONDS` (``--force``).

    Returns
    -------
    dict
        The summary written to ``summary.json``: ``task``, ``signals`` (name, group,
        variability, weight, kept), ``n_states``, ``reproductions`` (object, H over the task,
        H_approach and approach_s [s] of reaching it from the start posture, feasible,
        hand_error_mm per end effector, joint_limit_violation [rad]) and ``cost_map`` (x/y/z
        grid values [m], H with null where the task is not reachable).
    """
    from ..model import TaskModel  # the *what to imitate* stage

    say = progress or (lambda _m: None)
    start = time.perf_counter()
    config = load_task(name_or_path, backend=backend, overrides=overrides, weights=weights)
    if sweep is not None and sweep not in ENGINES:  # before the minutes of learning
        raise BackendError("--backend", f"unknown sweep backend {sweep!r}; choose one of "
                           f"{', '.join(ENGINES)}")
    check_budget(config, sweep, scheduler, force)
    out = output_dir(out_dir)  # writable, before the minutes of work
    for name in OUTPUTS:  # and no output is a folder, a device or a FIFO
        check_destination(out / name)
    if (out / "demos").exists() and not (out / "demos").is_dir():
        raise InputError(out / "demos", "exists and is not a folder; remove it or give "
                         "another --out")
    for folder in (out, out / "demos"):  # what a killed run left behind
        remove_stale_temps(folder)
    say(f"[{config.name}] simulating {config.simulator.n_demos} kinesthetic demonstrations")
    simulate_to_folder(config, out / "demos")
    demo_set = load_demo_folder(out / "demos")
    say(f"[{config.name}] learning (HMMs, BIC over up to 20 states)")
    mode = config.reproduction.weights
    model = TaskModel(max_states=20, random_state=config.seed, weights=mode).fit(demo_set)
    model.save(out / "model.npz")  # for `oc-imitation reproduce` on any robot
    robot = config.robot()
    imitation = task_imitation(config, model, backend, robot)

    n_cells = config.grid.n[0] * config.grid.n[1]
    say(f"[{config.name}] cost map: {n_cells} reproductions on a "
        f"{config.grid.n[0]} x {config.grid.n[1]} grid")
    cmap = cost_map(imitation, config.grid, backend, engine=sweep, scheduler=scheduler,
                    progress=lambda i, n: say(f"  row {i}/{n}") if i % 5 == 0 or i == n else None)
    positions = (pick_positions(cmap, config.task_object.position)
                 if config.reproduction.positions is None else config.reproduction.positions)
    runs, reproductions = [], []
    for p in positions:
        result = reproduce_at(imitation, p)
        rep = result.reproduction
        runs.append({"x": rep.x, "x_d": result.desired.x_d, "theta": rep.theta})
        reproductions.append({
            "object": [round(float(a), 6) for a in p], "H": json_number(result.H),
            "H_approach": json_number(result.H_approach),
            "approach_s": round(result.arrival * imitation.dt, 6),
            "feasible": result.feasible,
            "hand_error_mm": {ee: json_number(e) for ee, e in zip(robot.end_effectors,
                                                              result.hand_error_mm)},
            "joint_limit_violation": float(rep.joint_limit_violation)})
    summary = {
        "task": config.name,
        "signals": [{"name": s.name, "group": s.group, "variability": float(d),
                     "weight": float(w), "kept": bool(k)}
                    for s, d, w, k in zip(demo_set.signals, model.variability_, model.weights_,
                                          model.kept_)],
        "n_states": int(model.n_states_),
        "n_demos": len(demo_set.demos),
        "representation": {r.hand: r.chosen for r in imitation.reps},
        "weights": mode,
        "backend": backend or config.reproduction.backend,
        "reproductions": reproductions,
        "cost_map": {"axes": list(cmap.axes), cmap.axes[0]: cmap.u.tolist(),
                     cmap.axes[1]: cmap.v.tolist(),
                     "H": [[json_number(h) for h in row] for row in cmap.H],
                     "joint_limit_violation": float(np.max(cmap.joint_limit_violation))},
    }
    say(f"[{config.name}] writing figures to {out}")
    weights_figure(summary, out / "weights.png")
    described = model.summary()
    weights_over_time_figure({**described, "task": config.name}, out / "weights_over_time.png")
    over_time: dict = described["weights_over_time"]  # type: ignore[assignment]
    summary["phases_with_constant_weight"] = over_time["phases_with_constant_weight"]
    cost_map_figure(summary, out / "cost_map.png")
    demonstrated, relative = {}, {}
    first = demo_set.demos[0]

    def path(ee: str, relative: bool) -> np.ndarray | None:
        """The first demonstration's (N, 3) path of ``ee`` (0 on axes not recorded, e.g. a
        planar hand's z), None when no signal of it was recorded."""
        cols = {s.axis: k for k, s in enumerate(demo_set.signals) if s.end_effector == ee
                and s.group in ("hand", "relative")
                and s.relative_to != HANDS and (s.relative_to is not None) == relative}
        if not cols:
            return None
        return np.column_stack([first.values[:, cols[a]] if a in cols
                                else np.zeros(first.n_samples) for a in AXES])

    for ee in robot.end_effectors:
        absolute, rel = path(ee, False), path(ee, True)
        relative[ee] = rel is not None
        if absolute is not None and rel is not None:
            # hand minus the object's mean tracked position: the path in the object's frame
            # without the tracker's 10 mm per-sample noise
            demonstrated[ee] = absolute - (absolute - rel).mean(axis=0)
        elif absolute is not None:
            demonstrated[ee] = absolute
    trajectories_figure(summary, runs, demonstrated, out / "trajectories.png",
                        config.simulator.rate_hz, approach=APPROACH, relative=relative)
    write_run_scene(out / "scene.html", imitation, positions, runs, demonstrated, relative, config.name)
    if config.simulator.params.demonstrator is not None:  # Figs. 1-2: another body demonstrated
        from .sfigure import write_sfigure
        errors = write_sfigure(config, demo_set, imitation, out / "sfigure.png", backend)
        summary["sfigure_hand_rmse"] = {k: round(v, 6) for k, v in errors.items()}
    if config.simulator.gesture == "pick_place":  # issue 15: W(t) against constant weights
        from .pick_place import write_comparison
        say(f"[{config.name}] reproducing with constant and time-varying weights")
        summary.update(write_comparison(config, demo_set, model, out / "pick_place.png", backend))
    summary["seconds"] = round(time.perf_counter() - start, 2)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    say(f"[{config.name}] done in {summary['seconds']} s")
    return summary
