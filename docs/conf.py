"""Sphinx configuration of the oc-imitation documentation (MyST Markdown pages, numpydoc, furo).

Build: ``pip install ".[docs]"`` then ``sphinx-build -W -b html docs docs/_build/html``.

The generated pages (the model file's field table, the findings and benchmark tables, the API
index) are written under ``docs/_generated/`` by ``docs/_ext/doctables.py`` when this file is
read, from the code and from ``docs/fidelity.json`` and ``docs/bench.json``.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import doctables  # noqa: E402

import oc_imitation  # noqa: E402

doctables.write_all()

project = "oc-imitation"
author = "oc-imitation contributors"
copyright = "oc-imitation contributors"
release = version = oc_imitation.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinxarg.ext",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
# recognition_bench.md and retrieval_bench.md are {include}d by the
# recognition and retrieval pages, not pages of their own.
exclude_patterns = ["_build", "_ext", "**/*.inc", "recognition_bench.md", "retrieval_bench.md"]
root_doc = "index"

myst_enable_extensions = ["colon_fence", "dollarmath", "deflist"]
myst_heading_anchors = 3

# API pages: doctables writes one page per public name (docs/_generated/api/); autosummary
# only draws the index's tables.
autosummary_generate = False
autodoc_default_options = {"members": False}
autodoc_typehints = "signature"
autodoc_member_order = "bysource"

# numpydoc renders the Parameters / Returns / Attributes sections. Its member tables of classes
# are off (autosummary lists no members either: the public names are the __all__ entries, each
# with its own page), and its docstring validation is off: the style gate is ruff's pydocstyle
# check with the numpy convention, run on new code (CONTRIBUTING.md), not the docs build.
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()



def _skip_namedtuple_fields(app, what, name, obj, skip, options):  # noqa: PLR0913 (Sphinx's signature)
    """Leave out the NamedTuple fields' "Alias for field number N" entries.

    The class's numpydoc Attributes section documents each field.
    """
    doc = getattr(obj, "__doc__", None) or ""
    return True if doc.startswith("Alias for field number") else None


def setup(app):
    """Connect the hooks above."""
    app.connect("autodoc-skip-member", _skip_namedtuple_fields)


html_theme = "furo"
html_title = f"oc-imitation {release}"
html_static_path: list[str] = []
