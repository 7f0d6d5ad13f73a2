"""The documentation site covers the code by itself.

Every public name has an API page, the command line page is the program's own parser, and the
generated tables read the recorded JSON files.
"""

from __future__ import annotations

import importlib

from tests.support.docs import DOCS, doctables


def test_every_public_name_has_an_api_page():
    """One page per name of ``oc_imitation.__all__`` and of each subpackage's ``__all__``."""
    import oc_imitation

    pages = doctables().api_pages()
    packages = dict(doctables().public_packages())
    assert packages["oc_imitation"] == list(oc_imitation.__all__)
    assert "oc_imitation.control" in packages and "oc_imitation.imitate" in packages
    for module, names in packages.items():
        assert names == list(importlib.import_module(module).__all__)
        for name in names:
            page = pages[f"api/{module}.{name}.rst"]
            assert f":: {name}\n" in page and f"   api/{module}.{name}" in pages["api.rst"]


def test_an_object_exported_twice_is_indexed_once():
    """``oc_imitation.Robot`` is ``oc_imitation.kinematics.Robot``: one page indexes it."""
    pages = doctables().api_pages()
    assert ":no-index:" not in pages["api/oc_imitation.Robot.rst"]
    assert ":no-index:" in pages["api/oc_imitation.kinematics.Robot.rst"]
    assert ":no-index:" not in pages["api/oc_imitation.control.Desired.rst"]


def test_the_command_line_page_is_the_parser():
    """The CLI page is sphinx-argparse over ``build_parser``, which has every subcommand."""
    from oc_imitation.cli import _commands, build_parser

    text = (DOCS / "cli.md").read_text(encoding="utf-8")
    assert ":module: oc_imitation.cli" in text and ":func: build_parser" in text
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert list(sub.choices) == list(_commands) and {"learn", "reproduce"} <= set(_commands)


def test_bench_tables_read_the_recorded_run():
    """Every figure of docs/bench.json's HOAP-2 steps appears in the generated tables."""
    import json

    bench = json.loads((DOCS / "bench.json").read_text(encoding="utf-8"))
    text = doctables().bench_tables()
    for name, us in bench["step_us"].items():
        assert f"| `{name}` | {us:.1f} |" in text
    for figures in bench["robots"].values():
        for name, us in figures["step_us"].items():
            assert f"| `{name}` | {us:.1f} |" in text
    assert f"{bench['cost_map_s']:.2f} s" in text


def _bench_table():
    """``scripts/bench_table.py`` as a module (the scripts are not a package)."""
    import sys

    sys.path.insert(0, str(DOCS.parent / "scripts"))
    try:
        import bench_table
    finally:
        sys.path.pop(0)
    return bench_table


def test_readme_speed_table_is_generated_from_bench_json():
    """README.md's speed table is exactly what scripts/bench_table.py makes of docs/bench.json,
    the same table docs/benchmarks.md shows, and every ratio is the figures' quotient."""
    import json

    bench_table = _bench_table()
    bench = json.loads((DOCS / "bench.json").read_text(encoding="utf-8"))
    readme = (DOCS.parent / "README.md").read_text(encoding="utf-8")
    table = bench_table.speed_table(bench)
    assert f"{bench_table.START}\n{table}{bench_table.END}" in readme
    assert bench_table.with_table(readme, bench) == readme
    assert table in doctables().bench_tables()
    ratios = bench_table.ratios(bench)
    assert ratios["step_daqp"] == bench["step_us"]["daqp"] / bench["kinematics_us"]
    assert f"| {ratios['step_daqp']:.2f} x kin |" in table
    if "ratios" in bench:  # as scripts/bench.py stored them
        assert bench["ratios"] == ratios


def test_readme_recognition_table_is_generated_from_its_json():
    """README.md's recognition table is what scripts/bench_table.py makes of the recognition
    bench's JSON, each rate that JSON's own (a hand-edited figure fails)."""
    import json

    bench_table = _bench_table()
    recognition = json.loads((DOCS / "recognition_bench.json").read_text(encoding="utf-8"))
    readme = (DOCS.parent / "README.md").read_text(encoding="utf-8")
    table = bench_table.recognition_table(recognition)
    assert f"{bench_table.RECOGNITION_START}\n{table}{bench_table.RECOGNITION_END}" in readme
    for s in recognition["sets"]:
        assert s["set"] in table.splitlines()[0]
        assert f"{100 * s['false_accept']:.2f} %" in table
