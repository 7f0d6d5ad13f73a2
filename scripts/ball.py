"""Run the ``ball`` experiment of the paper end to end and write its figures.

Usage: ``python scripts/ball.py [--out DIR] [--solver NAME]``, the same as
``oc-imitation run ball`` (default DIR ``oc-imitation-out/ball``).
"""

import sys

from oc_imitation.cli import main

if __name__ == "__main__":
    sys.exit(main(["run", "ball", *sys.argv[1:]]))
