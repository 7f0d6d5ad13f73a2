"""The documentation's page generators (``docs/_ext/doctables.py``) for the tests.

The tests keep the generated pages equal to the code and to the recorded JSON results.
"""

from __future__ import annotations

import importlib.util
from types import ModuleType

from tests.support import REPO

DOCS = REPO / "docs"


def doctables() -> ModuleType:
    """``docs/_ext/doctables.py``, imported from its file (it is not part of the package)."""
    spec = importlib.util.spec_from_file_location("doctables", DOCS / "_ext" / "doctables.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def includes(page: str, generated: str) -> bool:
    """Whether ``docs/PAGE`` includes the generated file ``docs/_generated/GENERATED``."""
    text = (DOCS / page).read_text(encoding="utf-8")
    return f"```{{include}} _generated/{generated}\n```" in text
