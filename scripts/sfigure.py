"""Run the ``sfigure`` experiment of the paper end to end and write its figures.

Usage: ``python scripts/sfigure.py [--out DIR] [--solver NAME]``, the same as
``oc-imitation run sfigure`` (default DIR ``oc-imitation-out/sfigure``).
"""

import sys

from oc_imitation.cli import main

if __name__ == "__main__":
    sys.exit(main(["run", "sfigure", *sys.argv[1:]]))
