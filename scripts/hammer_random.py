"""Run the ``hammer-random`` experiment of the paper end to end and write its figures.

Usage: ``python scripts/hammer_random.py [OUT_DIR]`` (default ``oc-imitation-out/hammer-random``); the same as
``oc-imitation run hammer-random``.
"""

import sys

from oc_imitation.tasks.run import run_task

if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "oc-imitation-out/hammer-random"
    summary = run_task("hammer-random", out)
    print(f"{summary['task']}: {len(summary['signals'])} signals, {summary['n_states']} states, "
          f"figures in {out}")
