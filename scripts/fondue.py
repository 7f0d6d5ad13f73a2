"""Run the ``fondue`` experiment of the paper end to end and write its figures.

Usage: ``python scripts/fondue.py [OUT_DIR]`` (default ``oc-imitation-out/fondue``); the same as
``oc-imitation run fondue``.
"""

import sys

from oc_imitation.tasks.run import run_task

if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "oc-imitation-out/fondue"
    summary = run_task("fondue", out)
    print(f"{summary['task']}: {len(summary['signals'])} signals, {summary['n_states']} states, "
          f"figures in {out}")
