"""The guides' figures that the code computes or a committed run measured: docs/model.md,
docs/tendons.md, docs/reproduce.md, docs/paper_corrections.md, docs/cli.md and the study pages
docs/studies/tendons.md and docs/studies/paper_results.md.

Sources: docs/benchmarks/page_facts.json (`benchmarks/page_facts.py`: modes, inertias, gravity,
substeps, tendon presets), docs/benchmarks/tendon_study.json (`benchmarks/tendon_study.py`),
the CSVs of `jaxfinger reproduce` in docs/results/ and docs/results_tendon/. Each function
returns `{key: text}` for docs/render_pages.py. Standard library only.
"""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path


def _sibling(name: str):
    """The module `docs/<name>.py` (docs/ is no package)."""
    spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_readme = _sibling("render_readme")
_sig = _readme._sig


def _json(root: Path, rel: str) -> dict:
    return json.loads((root / rel).read_text(encoding="utf-8"))


def _csv(root: Path, rel: str) -> list[dict]:
    with open(root / rel, encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def _by(rows: list[dict], key: str) -> dict[str, dict]:
    return {r[key]: r for r in rows}


def _g(x: float, digits: int = 3) -> str:
    """`x` to `digits` significant figures, e-notation only below 1e-3 (`5.38e-4`, `0.107`)."""
    x = float(x)
    if x != 0 and abs(x) < 1e-3:
        m, e = f"{x:.{digits - 1}e}".split("e")
        return f"{m}e{int(e)}"
    return f"{x:.{digits}g}"


def _and(items: list[str]) -> str:
    return ", ".join(items[:-1]) + f" and {items[-1]}" if len(items) > 1 else items[0]


def _span(xs: list[float], fmt) -> str:
    """`lo-hi` of `xs` formatted by `fmt` (one value when they agree)."""
    lo, hi = fmt(min(xs)), fmt(max(xs))
    return lo if lo == hi else f"{lo}-{hi}"
