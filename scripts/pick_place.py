"""Run the ``pick-place`` experiment (time-varying weights W(t)) end to end and write its figures.

Usage: ``python scripts/pick_place.py [--out DIR] [--solver NAME]``, the same as
``oc-imitation run pick-place`` (default DIR ``oc-imitation-out/pick-place``).
"""

import sys

from oc_imitation.cli import main

if __name__ == "__main__":
    sys.exit(main(["run", "pick-place", *sys.argv[1:]]))
