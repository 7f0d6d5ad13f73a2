"""Run the ``ball`` experiment of the paper end to end and write its figures.

Usage: ``python scripts/ball.py [OUT_DIR]`` (default ``oc-imitation-out/ball``); the same as
``oc-imitation run ball``.
"""

import sys

from oc_imitation.tasks.run import run_task

if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "oc-imitation-out/ball"
    summary = run_task("ball", out)
    print(f"{summary['task']}: {len(summary['signals'])} signals, {summary['n_states']} states, "
          f"figures in {out}")
