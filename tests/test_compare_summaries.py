"""scripts/compare_summaries.py: two run trees agree but for timings, and a change is named."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "compare_summaries.py"


def _script():
    spec = importlib.util.spec_from_file_location("compare_summaries", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _tree(root: Path, summaries: dict[str, dict]) -> Path:
    for task, summary in summaries.items():
        (root / task).mkdir(parents=True)
        (root / task / "summary.json").write_text(json.dumps(summary))
    return root


def test_summaries_equal_but_for_seconds_agree_and_a_changed_value_is_named(tmp_path, capsys):
    """Equal but for seconds (and a NaN on both sides): 0; a changed weight: 1, named; none: 2."""
    main = _script().main
    base = {"task": "fondue", "seconds": 3.2, "H": [0.1, float("nan")],
            "signals": [{"name": "r_sfe", "weight": 0.5}]}
    before = _tree(tmp_path / "a", {"fondue": base})
    same = _tree(tmp_path / "b", {"fondue": {**base, "seconds": 9.9}})
    assert main([str(before), str(same)]) == 0
    changed = _tree(tmp_path / "c", {"fondue": {**base, "signals": [{"name": "r_sfe",
                                                                      "weight": 0.25}]}})
    assert main([str(before), str(changed)]) == 1
    assert "fondue/summary.json: $.signals[0].weight: 0.5 before, 0.25 after" in capsys.readouterr().out
    assert main([str(before), str(tmp_path / "missing")]) == 2
