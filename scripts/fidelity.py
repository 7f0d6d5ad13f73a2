"""How often the method makes each of the paper's findings, over many seeds.

Usage: ``python scripts/fidelity.py [--seeds N] [--json] [--grid N]``, or
``python scripts/fidelity.py --markdown RESULT.json`` to print the README's findings table
from a saved ``--json`` result.

For seeds 0 .. N-1 (default 20), every experiment (S figure, fondue, hammer in both
conditions, ball) is simulated at that seed, learnt and reproduced on a small cost map
(``--grid``, default 9 x 9 cells), and each finding of the paper is checked
(:mod:`oc_imitation.tasks.findings`). The hammer's two conditions share the seed, so they
differ only in the left arm. The weights' sensitivity to the transfer function's cut-off
(Fig. 6) and to the declared range of the hand signals is re-evaluated from the same d_i.

``--json`` prints one object: ``{"seeds": N, "findings": [{"task", "finding", "holds",
"of"}], "sensitivity": {...}, "counterfactuals": [...], "seconds": ...}``; the
counterfactuals impose the static hammer's relative left-hand description, which Sec. 3's
rule does not choose, to show what the rest of the method does with it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from oc_imitation.tasks.findings import (
    GRID_N,
    TASKS,
    counterfactuals,
    findings,
    seed_run,
    weight_findings,
    weights_with,
)

#: Cut-offs u / range of f tried (the default is 0.15).
CUTOFFS = (0.10, 0.15, 0.20, 0.30)
#: Declared ranges [m] of the hand and relative signals tried (the configs declare 0.2 m).
HAND_RANGES = (0.1, 0.2, 0.4, 0.6)


def sensitivity(all_runs: list[dict]) -> dict:
    """Per variant: the weight findings' counts and the mean |w - w_default| over signals."""
    out: dict = {"cutoff_fraction": {}, "hand_range_m": {}}
    for key, variants in (("cutoff_fraction", CUTOFFS), ("hand_range_m", HAND_RANGES)):
        for v in variants:
            counts: dict[str, int] = {}
            shifts = []
            for runs in all_runs:
                for task in ("sfigure", "fondue", "ball"):
                    run = runs[task]
                    if task == "sfigure" and key == "hand_range_m":
                        continue  # the S figure's planar workspace declares 1 m, not 0.2 m
                    w = (weights_with(run, cutoff_fraction=v) if key == "cutoff_fraction"
                         else weights_with(run, hand_range=v))
                    shifts.append(np.mean([abs(w[k] - run.weights[k]) for k in w]))
                    for name, ok in weight_findings(task, w).items():
                        counts[f"{task}: {name}"] = counts.get(f"{task}: {name}", 0) + int(ok)
                for cond in ("hammer-static", "hammer-random"):
                    run = runs[cond]
                    w = (weights_with(run, cutoff_fraction=v) if key == "cutoff_fraction"
                         else weights_with(run, hand_range=v))
                    tied = min(w["l_hand_rel_y"], w["l_hand_rel_z"]) >= 0.5
                    name = f"{cond}: left hand tied to the nail in y and z (paper: static yes, random no)"
                    counts[name] = counts.get(name, 0) + int(tied)
            out[key][str(v)] = {"mean_abs_weight_change": round(float(np.mean(shifts)), 4),
                                "holds": counts}
    return out


def markdown(result: dict) -> str:
    """Return the README's findings table from a ``--json`` result."""
    lines = ["| task | finding of the paper | holds | |", "|---|---|---:|---|"]
    for f in result["findings"]:
        share = f["holds"] / f["of"]
        lines.append(f"| {f['task']} | {f['finding']} | {f['holds']} of {f['of']} | "
                     f"{'' if share >= 0.8 else '**below 80 %**'} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the script with the command line ``argv``; return its exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--grid", type=int, default=GRID_N)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--markdown", metavar="RESULT.json",
                        help="print the findings table of a saved --json result and stop")
    args = parser.parse_args(argv)
    if args.markdown:
        with open(args.markdown, encoding="utf-8") as f:
            print(markdown(json.load(f)))
        return 0
    if args.seeds < 1 or args.grid < 3:
        print("fidelity.py: --seeds must be >= 1 and --grid >= 3", file=sys.stderr)
        return 2
    start = time.perf_counter()
    counts: dict[tuple[str, str], int] = {}
    imposed: dict[tuple[str, str], int] = {}
    all_runs = []
    for seed in range(args.seeds):
        runs = {task: seed_run(task, seed, args.grid) for task in TASKS}
        all_runs.append(runs)
        for key, ok in findings(runs).items():
            counts[key] = counts.get(key, 0) + int(ok)
        for key, ok in counterfactuals(runs).items():
            imposed[key] = imposed.get(key, 0) + int(ok)
        print(f"seed {seed}: {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
    result = {
        "seeds": args.seeds, "grid": [args.grid, args.grid],
        "findings": [{"task": t, "finding": f, "holds": k, "of": args.seeds}
                     for (t, f), k in counts.items()],
        "sensitivity": sensitivity(all_runs),
        "counterfactuals": [{"task": t, "finding": f, "holds": k, "of": args.seeds}
                            for (t, f), k in imposed.items()],
        "seconds": round(time.perf_counter() - start, 1),
    }
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"{args.seeds} seeds, {args.grid} x {args.grid} cost maps, "
              f"{result['seconds']} s")
        for f in result["findings"]:
            share = f["holds"] / f["of"]
            flag = "" if share >= 0.8 else "   (< 80 %)"
            print(f"{f['holds']:3d}/{f['of']:<3d} {f['task']}: {f['finding']}{flag}")
        print("counterfactuals (not the paper's rule):")
        for f in result["counterfactuals"]:
            print(f"{f['holds']:3d}/{f['of']:<3d} {f['task']}: {f['finding']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
