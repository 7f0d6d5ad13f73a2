"""How faithfully each retrieval keeps the demonstrated shape; writes docs/retrieval.json.

Usage: ``python scripts/retrieval_bench.py [--seeds N] [--task-seeds M] [--out PATH]``, or
``python scripts/retrieval_bench.py --markdown docs/retrieval.json > docs/retrieval_bench.md`` to
write the tables docs/retrieval.md includes from a saved result. Needs the ``test`` extra (tslearn).

1. **Known path** (:mod:`oc_imitation.tasks.known_path`), at 1, 3 and 10 mm of noise and
   seeds 0 .. N-1 (default 8): the RMS distance to the true path after DTW alignment, and the
   circle's radius and the lift's height kept, of ``TaskModel``'s two retrievals
   (``aligned``, ``keypoints``), of DTW barycentre averaging (tslearn, initialised on the
   clock-time mean, as long as the demonstrations' mean length) and of the clock-time mean
   of the time-normalised demonstrations; and in how many seeds the aligned retrieval's RMS
   is at most each other's.
2. **Tasks**, seeds 0 .. M-1 (default 5): the fondue circle's extent (the retrieved
   ``r_hand_rel_x`` and ``_y``'s mean peak-to-peak over the diameter the simulated
   demonstrator stirs) and the hammer strike's (``r_hand_rel_z``'s over the lift it
   strikes with), for each retrieval. The demonstrations' own peak-to-peaks are not
   compared: the tracker's 10 mm noise inflates them.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from oc_imitation.model import TaskModel
from oc_imitation.preprocessing.timenorm import resampled_stack
from oc_imitation.tasks.config import load_task
from oc_imitation.tasks.imitation import MAX_STATES
from oc_imitation.tasks.known_path import KnownPath, known_path_set, path_error
from oc_imitation.tasks.simulator import simulate

NOISES_MM = (1.0, 3.0, 10.0)
RETRIEVALS = ("aligned", "keypoints")
METHODS = (*RETRIEVALS, "dba", "clock mean")
#: Each task's measured signals and the simulator parameter their extent is compared with.
TASK_EXTENTS = {"fondue": (("r_hand_rel_x", "r_hand_rel_y"), "radius", 2.0),
                "hammer-static": (("r_hand_rel_z",), "lift", 1.0)}


def known_path_paths(noise: float, seed: int) -> dict[str, np.ndarray]:
    """Every method's path from the known-path demonstrations at ``noise`` [m], ``seed``."""
    from tslearn.barycenters import dtw_barycenter_averaging

    demos = known_path_set(KnownPath(), noise, seed).demos
    values = [d.values for d in demos.demos]
    n = int(round(np.mean(demos.lengths)))
    clock = resampled_stack(values, n).mean(axis=0)
    out = {r: TaskModel(random_state=seed, retrieval=r).fit(demos).retrieve(n)
           for r in RETRIEVALS}
    out["dba"] = dtw_barycenter_averaging(values, barycenter_size=n, init_barycenter=clock,
                                          max_iter=30, tol=1e-5)
    out["clock mean"] = clock
    return out


def known_path_table(seeds: int) -> list[dict]:
    """Rows (noise, method): mean RMS [mm], radius and lift kept, and the aligned wins."""
    rows = []
    for noise_mm in NOISES_MM:
        errors: dict[str, list] = {m: [] for m in METHODS}
        for seed in range(seeds):
            for method, path in known_path_paths(noise_mm / 1000.0, seed).items():
                errors[method].append(path_error(path, KnownPath()))
        rms = {m: np.array([e.rms for e in errors[m]]) * 1000.0 for m in METHODS}
        for m in METHODS:
            rows.append({"noise_mm": noise_mm, "method": m,
                         "rms_mm": round(float(rms[m].mean()), 2),
                         "rms_max_mm": round(float(rms[m].max()), 2),
                         "radius": round(float(np.mean([e.radius for e in errors[m]])), 3),
                         "radius_min": round(float(np.min([e.radius for e in errors[m]])), 3),
                         "lift": round(float(np.mean([e.lift for e in errors[m]])), 3),
                         "lift_min": round(float(np.min([e.lift for e in errors[m]])), 3),
                         "aligned_at_most": int(np.sum(rms["aligned"] <= rms[m])),
                         "of": seeds})
    return rows


def task_table(seeds: int) -> list[dict]:
    """Rows (task, seed): each retrieval's extent over the demonstrated one."""
    rows = []
    for task, (names, param, factor) in TASK_EXTENTS.items():
        config = load_task(task)
        true = factor * float(getattr(config.simulator.params, param))
        for seed in range(seeds):
            demos = simulate(config, random_state=seed)
            cols = [demos.index(n) for n in names]
            row: dict = {"task": task, "seed": seed, "demonstrated_m": true}
            n = config.reproduction.n_samples
            for r in RETRIEVALS:
                model = TaskModel(max_states=MAX_STATES, random_state=seed, retrieval=r,
                                  weights=config.reproduction.weights).fit(demos)
                row[r] = round(float(np.ptp(model.retrieve(n)[:, cols], axis=0).mean()) / true, 3)
            rows.append(row)
    return rows


def markdown(result: dict) -> str:
    """docs/retrieval.md's two tables from a saved result."""
    lines = ["| noise | retrieval | RMS to the true path [mm] | radius kept | lift kept "
             "| aligned's RMS at most this one's |", "|---|---|---:|---:|---:|---:|"]
    for r in result["known_path"]:
        lines.append(f"| {r['noise_mm']:g} mm | {r['method']} | {r['rms_mm']:.2f} "
                     f"(max {r['rms_max_mm']:.2f}) | {100 * r['radius']:.1f} % (min "
                     f"{100 * r['radius_min']:.1f} %) | {100 * r['lift']:.1f} % (min "
                     f"{100 * r['lift_min']:.1f} %) | {r['aligned_at_most']} of {r['of']} |")
    lines += ["", "| task | extent over the demonstrated one | aligned | keypoints |",
              "|---|---|---:|---:|"]
    for task, (names, param, factor) in TASK_EXTENTS.items():
        rows = [r for r in result["tasks"] if r["task"] == task]
        what = f"{', '.join(names)}: peak-to-peak / {'diameter' if factor == 2 else param}"
        cells = [f"median {100 * np.median([r[k] for r in rows]):.0f} % "
                 f"({100 * min(r[k] for r in rows):.0f}-{100 * max(r[k] for r in rows):.0f})"
                 for k in RETRIEVALS]
        lines.append(f"| {task} | {what} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark (or print a saved result's tables); the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--task-seeds", type=int, default=5)
    parser.add_argument("--out", default="docs/retrieval.json")
    parser.add_argument("--markdown", metavar="RESULT.json",
                        help="print docs/retrieval.md's tables of a saved result and stop")
    args = parser.parse_args(argv)
    if args.markdown:
        with open(args.markdown, encoding="utf-8") as f:
            print(markdown(json.load(f)))
        return 0
    if args.seeds < 1 or args.task_seeds < 1:
        print("retrieval_bench.py: --seeds and --task-seeds must be >= 1", file=sys.stderr)
        return 2
    start = time.perf_counter()
    result = {"seeds": args.seeds, "task_seeds": args.task_seeds,
              "known_path": known_path_table(args.seeds), "tasks": task_table(args.task_seeds)}
    result["seconds"] = round(time.perf_counter() - start, 1)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(result, f, indent=1)
        f.write("\n")
    print(markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
