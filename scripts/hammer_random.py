"""Run the ``hammer-random`` experiment of the paper end to end and write its figures.

Usage: ``python scripts/hammer_random.py [--out DIR] [--solver NAME]``, the same as
``oc-imitation run hammer-random`` (default DIR ``oc-imitation-out/hammer-random``).
"""

import sys

from oc_imitation.cli import main

if __name__ == "__main__":
    sys.exit(main(["run", "hammer-random", *sys.argv[1:]]))
