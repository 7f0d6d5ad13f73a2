"""Run the ``hammer-static`` experiment of the paper end to end and write its figures.

Usage: ``python scripts/hammer_static.py [--out DIR] [--solver NAME]``, the same as
``oc-imitation run hammer-static`` (default DIR ``oc-imitation-out/hammer-static``).
"""

import sys

from oc_imitation.cli import main

if __name__ == "__main__":
    sys.exit(main(["run", "hammer-static", *sys.argv[1:]]))
