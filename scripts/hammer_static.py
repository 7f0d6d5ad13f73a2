"""Run the ``hammer-static`` experiment of the paper end to end and write its figures.

Usage: ``python scripts/hammer_static.py [OUT_DIR]`` (default ``oc-imitation-out/hammer-static``); the same as
``oc-imitation run hammer-static``.
"""

import sys

from oc_imitation.tasks.run import run_task

if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "oc-imitation-out/hammer-static"
    summary = run_task("hammer-static", out)
    print(f"{summary['task']}: {len(summary['signals'])} signals, {summary['n_states']} states, "
          f"figures in {out}")
