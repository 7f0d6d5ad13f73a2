"""Pages of the documentation generated from the code and from JSON files that scripts write.

Each function returns Markdown (or reStructuredText for the API index); :func:`write_all`
writes them under ``docs/_generated/`` when Sphinx reads ``conf.py``, so the pages that
``{include}`` them always show the code's tables and the last measured numbers:

- the model file's entries from :data:`oc_imitation.modelfields.FIELDS`;
- the paper's findings over seeds from ``docs/fidelity.json`` (``scripts/fidelity.py --json``);
- the benchmark tables from ``docs/bench.json`` (``scripts/bench.py --json``), the first
  of them README.md's speed table (``scripts/bench_table.py``);
- the API index from the ``__all__`` lists of :mod:`oc_imitation` and of its subpackages.
"""

from __future__ import annotations

import importlib
import json
import pkgutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1]
REPO = DOCS.parent
GENERATED = DOCS / "_generated"


def model_fields_table() -> str:
    """Tabulate the model file's entries, one row per :data:`~oc_imitation.modelfields.FIELDS` entry."""
    from oc_imitation.modelfields import FIELDS

    rows = ["| entry | in | kind | shape | since | holds (`TaskModel`) |",
            "|---|---|---|---|---|---|"]
    for f in FIELDS:
        shape = "(" + ", ".join(map(str, f.shape)) + ")" if f.shape else ""
        where = "`meta.json`" if f.in_meta else "`.npy`"
        rows.append(f"| `{f.name}` | {where} | {f.kind} | {shape} | {f.since} | `{f.attribute}` |")
    return "\n".join(rows) + "\n"


def fidelity_table() -> str:
    """Render the findings table of ``scripts/fidelity.py --markdown docs/fidelity.json``."""
    sys.path.insert(0, str(REPO / "scripts"))
    try:
        from fidelity import markdown
    finally:
        sys.path.pop(0)
    result = json.loads((DOCS / "fidelity.json").read_text(encoding="utf-8"))
    return (markdown(result) + "\n\n"
            f"({result['seeds']} seeds, {result.get('seconds', 0):.0f} s for the whole run.)\n")


def fidelity_counterfactuals() -> str:
    """Tabulate the findings with the static hammer's relative description imposed."""
    result = json.loads((DOCS / "fidelity.json").read_text(encoding="utf-8"))
    rows = ["| task | finding, description imposed | holds |", "|---|---|---:|"]
    rows += [f"| {c['task']} | {c['finding']} | {c['holds']} of {c['of']} |"
             for c in result["counterfactuals"]]
    return "\n".join(rows) + "\n"


def fidelity_sensitivity() -> str:
    """Per knob value: the mean weight change and how often each weight finding holds."""
    result = json.loads((DOCS / "fidelity.json").read_text(encoding="utf-8"))
    seeds = result["seeds"]
    out = []
    for key, title in (("cutoff_fraction", "cut-off of f (x range)"),
                       ("hand_range_m", "declared hand range [m]")):
        variants = result["sensitivity"][key]
        values = list(variants)
        findings = list(variants[values[0]]["holds"])
        out += [f"| {title} | " + " | ".join(values) + " |",
                "|---|" + "---:|" * len(values),
                "| mean \\|w - w_default\\| | "
                + " | ".join(f"{variants[v]['mean_abs_weight_change']:.2f}" for v in values) + " |"]
        out += [f"| {name} | " + " | ".join(f"{variants[v]['holds'].get(name, '-')} of {seeds}"
                                             for v in values) + " |" for name in findings]
        out.append("")
    return "\n".join(out)


def _us_table(title: str, values: dict[str, float], unit: str) -> list[str]:
    rows = [f"| {title} | {unit} |", "|---|---:|"]
    rows += [f"| `{name}` | {v:.1f} |" for name, v in values.items()]
    pink, daqp = values.get("pink (solve_ik, daqp)"), values.get("daqp")
    if pink is not None and daqp:
        rows.append(f"| pink / `daqp`, the same run | {pink / daqp:.1f} x |")
    return rows + [""]


def bench_tables() -> str:
    """Tabulate the benchmark's figures of ``docs/bench.json``."""
    bench = json.loads((DOCS / "bench.json").read_text(encoding="utf-8"))
    sys.path.insert(0, str(REPO / "scripts"))
    try:
        from bench_table import speed_table  # README.md's speed table, the same generator
    finally:
        sys.path.pop(0)
    out = [speed_table(bench),
           f"Machine: {bench['machine']}; Eq. 13 computed by `{bench['eq13']}`.", ""]
    steps = dict(bench["step_us"])
    if "pink_step_us" in bench:
        steps["pink (solve_ik, daqp)"] = bench["pink_step_us"]
    out += _us_table("one control step (HOAP-2, n = 8, m = 6), joint-limit bounds", steps, "us")
    out += _us_table("one control step, a bound active", bench["step_active_us"], "us")
    for robot, figures in bench.get("robots", {}).items():
        robot_steps = dict(figures["step_us"])
        if "pink_step_us" in figures:
            robot_steps["pink (solve_ik, daqp)"] = figures["pink_step_us"]
        out += _us_table(f"one control step on {robot} (n = {figures['n']}, m = {figures['m']})",
                         robot_steps, "us")
    grid = " x ".join(map(str, bench.get("cost_map_grid", [])))
    out += ["| figure | value |", "|---|---:|",
            f"| kinematics (forward + Jacobian, both hands), Pinocchio | {bench['kinematics_us']:.1f} us |",
            *([f"| the same, compiled kernel | {bench['kinematics_compiled_us']:.1f} us |",
               f"| the same, kernel's batch of 1,681, a posture | {bench['kinematics_batch_us']:.2f} us |"]
              if "kinematics_compiled_us" in bench else []),
            f"| one fondue reproduction, 100 steps | {bench['reproduce_ms']:.2f} ms |",
            f"| fondue cost map {grid} | {bench['cost_map_s']:.2f} s |",
            f"| learn fondue | {bench['learn_s']:.2f} s |",
            f"| peak memory | {bench['peak_mb']:.0f} MB |", ""]
    return "\n".join(out)


def public_packages() -> list[tuple[str, list[str]]]:
    """List ``(module, __all__)`` of :mod:`oc_imitation` and of each subpackage declaring one."""
    import oc_imitation

    found = [("oc_imitation", list(oc_imitation.__all__))]
    for info in sorted(pkgutil.iter_modules(oc_imitation.__path__), key=lambda i: i.name):
        if not info.ispkg or info.name.startswith("_"):
            continue
        module = importlib.import_module(f"oc_imitation.{info.name}")
        names = getattr(module, "__all__", None)
        if names:
            found.append((module.__name__, list(names)))
    return found


def _api_page(module: str, name: str, primary: str | None) -> str:
    """Render one public name's page (reStructuredText).

    ``primary`` is the name under which the same object is indexed already: this page is then
    not indexed again, so that references to it stay unique.
    """
    obj = getattr(importlib.import_module(module), name)
    title = f"{module}.{name}"
    if isinstance(obj, type):
        directive, options = "autoclass", ["   :members:"]
    elif callable(obj):
        directive, options = "autofunction", []
    else:
        directive, options = "autodata", ["   :annotation:"]
    if primary is not None:
        options.append("   :no-index:")
    lines = [title, "=" * len(title), "", f".. currentmodule:: {module}", "",
             f".. {directive}:: {name}", *options, ""]
    if primary is not None:
        lines += [f"The same object as :py:obj:`{primary}`.", ""]
    return "\n".join(lines)


def api_pages() -> dict[str, str]:
    """Render the API index and a page per public name, as ``{path under _generated: text}``.

    One autosummary table per public package (its ``__all__``), and one page per name; an
    object exported under several names is indexed on its first page only.
    """
    index = ["Python API", "==========", "",
             "Every name of ``oc_imitation.__all__`` and of each subpackage's ``__all__``, "
             "with its numpydoc docstring. These pages are generated from those lists.", "",
             ".. toctree::", "   :hidden:", ""]
    tables: list[str] = []
    pages: dict[str, str] = {}
    first: dict[int, str] = {}
    for module, names in public_packages():
        summary = (importlib.import_module(module).__doc__ or "").strip().split("\n\n")[0]
        tables += [module, "-" * len(module), "", summary, "", f".. currentmodule:: {module}", "",
                   ".. autosummary::", "", *[f"   {name}" for name in names], ""]
        for name in names:
            full = f"{module}.{name}"
            key = id(getattr(importlib.import_module(module), name))
            primary = first.setdefault(key, full)
            pages[f"api/{full}.rst"] = _api_page(module, name, None if primary == full else primary)
            index.append(f"   api/{full}")
    pages["api.rst"] = "\n".join(index + [""] + tables)
    return pages


def write_all() -> None:
    """Write every generated page under ``docs/_generated/`` (rewritten only when changed)."""
    (GENERATED / "api").mkdir(parents=True, exist_ok=True)
    pages = {"model_fields.inc": model_fields_table(), "fidelity.inc": fidelity_table(),
             "fidelity_counterfactuals.inc": fidelity_counterfactuals(),
             "fidelity_sensitivity.inc": fidelity_sensitivity(), "bench.inc": bench_tables(),
             **api_pages()}
    for name, text in pages.items():
        path = GENERATED / name
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
