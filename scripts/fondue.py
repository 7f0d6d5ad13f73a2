"""Run the ``fondue`` experiment of the paper end to end and write its figures.

Usage: ``python scripts/fondue.py [--out DIR] [--solver NAME]``, the same as
``oc-imitation run fondue`` (default DIR ``oc-imitation-out/fondue``).
"""

import sys

from oc_imitation.cli import main

if __name__ == "__main__":
    sys.exit(main(["run", "fondue", *sys.argv[1:]]))
