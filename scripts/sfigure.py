"""Run the ``sfigure`` (Figs. 1-2) experiment of the paper end to end and write its figures.

Usage: ``python scripts/sfigure.py [OUT_DIR]`` (default ``oc-imitation-out/sfigure``); the same as
``oc-imitation run sfigure``.
"""

import sys

from oc_imitation.tasks.run import run_task

if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "oc-imitation-out/sfigure"
    summary = run_task("sfigure", out)
    print(f"{summary['task']}: {len(summary['signals'])} signals, {summary['n_states']} states, "
          f"figures in {out}")
