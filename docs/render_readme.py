"""Render README.md from README.template.md, filling every number from committed data.

    python docs/render_readme.py          # write README.md
    python docs/render_readme.py --check  # exit 1 if README.md is not what the data give

Every `{{ key }}` of the template is one entry of `numbers()`, read from a JSON or CSV file that
a script wrote (`docs/benchmarks/*.json` from `benchmarks/`, `docs/results/*` from `jaxfinger
reproduce --out docs/results`). An unknown key, or a number that no placeholder uses, is an
error, so the template and this file cannot drift apart. Standard library only: the test suite
imports it without the `docs` extra.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TEMPLATE = "README.template.md"
README = "README.md"
_PLACEHOLDER = re.compile(r"\{\{\s*([a-z0-9_]+)\s*\}\}")


def _json(root: Path, rel: str) -> dict:
    return json.loads((root / rel).read_text(encoding="utf-8"))


def _csv(root: Path, rel: str) -> list[dict]:
    with open(root / rel, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def _sig(x: float, digits: int = 2, e_below: float = 1e-2) -> str:
    """`x` to `digits` significant figures; below `e_below` in e-notation (`4.0e-4`)."""
    x = float(x)
    if x != 0.0 and abs(x) < e_below:
        mantissa, exponent = f"{x:.{digits - 1}e}".split("e")
        return f"{mantissa}e{int(exponent)}"
    return f"{x:.{digits}g}"


def _thousands(x: float) -> str:
    return f"{round(float(x)):,}"


def numbers(root: Path = ROOT) -> dict[str, str]:
    """Every number of the README, formatted, keyed by its placeholder name."""
    out: dict[str, str] = {}

    suite = _json(root, "docs/benchmarks/test_suite.json")
    out["full_passed"] = str(suite["full"]["passed"])
    out["full_skipped"] = str(suite["full"]["skipped"])
    out["full_minutes"] = f"{suite['full']['minutes']:.1f}"
    out["full_date"] = suite["full"]["date"]
    out["fast_tests"] = str(suite["fast"]["tests"])
    out["fast_seconds"] = str(round(suite["fast"]["seconds"]))
    loads = [
        x
        for e in ("full", "fast")
        for r in (suite[e].get("runs") if isinstance(suite[e].get("runs"), list) else [])
        for x in r["load_average"]
    ]
    out["suite_load"] = f"{min(loads):.0f}-{max(loads):.0f}" if loads else "unknown"

    prov = _json(root, "docs/results/provenance.json")
    out["reproduce_total_s"] = str(round(prov["wall_times_s"]["total"]))
    out["reproduce_date"] = prov["created"][:10]
    out["reproduce_seeds"] = str(prov["parameters"]["settings"]["n_seeds"])

    tp = _json(root, "docs/benchmarks/throughput.json")
    rows = {r["n"]: r for r in tp["results"]["jaxfinger"]["rows"]}
    numba = tp["speedup"]["jaxfinger / numba_parallel"]
    for n in (20, 4096):
        out[f"tp_{n}"] = _thousands(rows[n]["rollouts_per_s"])
        out[f"tp_numba_{n}"] = f"{numba[str(n)]:.1f}"

    pso = _json(root, "docs/benchmarks/pso.json")
    out["pso_run_s"] = f"{pso['summary']['jaxfinger']['median_run_s']:.2f}"

    t3 = {r["controller"]: r for r in _csv(root, "docs/results/table3_controllers.csv")}
    out["t3_nftsm_mse"] = _sig(t3["NDO-NFTSM"]["mse_mean"])
    out["t3_nftsm_paper_mse"] = _sig(t3["NDO-NFTSM"]["paper_mse"], 3)

    ee = _csv(root, "docs/results/table_equal_effort.csv")
    ranked = sorted(ee, key=lambda r: int(r["rank_heldout_mse"]))
    out["ee_order"] = " < ".join(
        f"{r['controller']} ({_sig(r['heldout_mse_mean'])})" for r in ranked
    )
    return out


def render(root: Path = ROOT) -> str:
    """The README that the template and the data give now."""
    template = (root / TEMPLATE).read_text(encoding="utf-8")
    values = numbers(root)
    used = set(_PLACEHOLDER.findall(template))
    unknown = sorted(used - values.keys())
    if unknown:
        raise KeyError(f"{TEMPLATE} uses placeholders with no data: {unknown}")
    unused = sorted(values.keys() - used)
    if unused:
        raise KeyError(f"numbers() has keys that {TEMPLATE} does not use: {unused}")
    return _PLACEHOLDER.sub(lambda m: values[m.group(1)], template)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    text = render()
    path = ROOT / README
    if args.check:
        current = path.read_text(encoding="utf-8") if path.exists() else ""
        if current != text:
            print(f"{README} is stale: run python docs/render_readme.py", file=sys.stderr)
            return 1
        return 0
    path.write_text(text, encoding="utf-8")
    print(f"wrote {README} ({len(text.splitlines())} lines)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
