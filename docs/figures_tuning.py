"""The tuning page's per-joint figures from committed data (docs/benchmarks/per_joint*.json).

Each function returns `{key: text}` for the `<!--n:key-->...<!--/n-->` marks of a page
(docs/render_pages.py). Standard library only; the shared formatting is docs/figures.py's.
"""

from __future__ import annotations

import importlib
from pathlib import Path

_figures = importlib.import_module("figures")
_json, _table, _pct = _figures._json, _figures._table, _figures._pct


def _per_joint(root: Path) -> dict[str, str]:
    """docs/tuning.md: benchmarks/per_joint.py (per_joint.json, per_joint_many.json)."""
    out: dict[str, str] = {}
    for key, name in (("pj", "per_joint"), ("pjm", "per_joint_many")):
        d = _json(root, f"docs/benchmarks/{name}.json")
        n_alone = d["settings"]["iterations_alone"]
        rows = []
        for r in d["runs"]:
            a, b = r["refined"], r["alone"]
            start = f"{a['holdout_before_refine']:.5f}"
            if a["selected"] != "refined":
                start += " (refinement rejected)"
            change = (b["holdout"] - a["holdout"]) / b["holdout"]
            rows.append(
                [
                    str(r["seed"]),
                    f"{a['holdout']:.5f} ± {a['holdout_se']:.4f}",
                    start,
                    f"{b['holdout']:.5f} ± {b['holdout_se']:.4f}",
                    f"{100 * change:+.1f} %",
                    f"{a['wall_s']:.0f} / {b['wall_s']:.0f}",
                ]
            )
        head = [
            "key",
            "held-out, PSO + refine",
            "(its PSO start)",
            f"held-out, PSO alone ({n_alone} it.)",
            "change",
            "wall (s) refine / alone",
        ]
        out[f"{key}.table"] = "\n\n" + _table(head, rows) + "\n\n"
        s = d["summary"]
        out[f"{key}.summary"] = (
            f"Median {100 * s['median_relative_gain']:+.1f} % (min "
            f"{100 * s['min_relative_gain']:+.1f} %, max {100 * s['max_relative_gain']:+.1f} %); "
            f"refinement better on {s['refined_better']} of {s['n']} keys; sign test p = "
            f"{s['sign_test_p']:.3g}, Wilcoxon p = {s['wilcoxon_p']:.3g}"
        )
        out[f"{key}.met"] = "met" if s["goal_met"] else "not met"
        out[f"{key}.iterations_alone"] = str(n_alone)
        w = d["warmup"]
        out[f"{key}.per_iteration"] = f"{w['pso_s_per_iteration']:.3g}"
        out[f"{key}.wall_refined"] = f"{w['wall_refined_s']:.3g}"
        out[f"{key}.wall_pso"] = f"{w['wall_alone_at_same_iterations_s']:.3g}"
        out[f"{key}.walls"] = (
            f"median {s['median_wall_refined_s']:.0f} s vs {s['median_wall_alone_s']:.0f} s"
        )
    return out


def _per_joint_reruns(root: Path) -> dict[str, str]:
    """docs/tuning.md: the per-joint reruns after the `finger3` speed-up (per_joint_fast*.json,
    per_joint_lbfgs24_matched.json, per_joint_many_8.json, per_joint_many_24*.json)."""
    out: dict[str, str] = {}

    def load(name: str) -> dict:
        return _json(root, f"docs/benchmarks/{name}.json")

    def alone_its(d: dict) -> str:
        its = [r["alone"].get("iterations") for r in d["runs"]]
        if d["settings"].get("match_each_key") and all(its):
            return f"{min(its)}-{max(its)} it."
        return f"{d['settings']['iterations_alone']} it."

    rows = []
    for name, label in (
        ("per_joint_fast_matched", "6 steps, `--match-each-key`"),
        ("per_joint_fast", "6 steps, warm-up matched"),
        ("per_joint_lbfgs24_matched", "24 L-BFGS steps, autodiff, `--match-each-key`"),
    ):
        d = load(name)
        s = d["summary"]
        rows.append(
            [
                label,
                alone_its(d),
                _pct(s["median_relative_gain"]),
                f"{_pct(s['min_relative_gain'])} / {_pct(s['max_relative_gain'])}",
                f"{s['refined_better']} of {s['n']}",
                f"{s['wilcoxon_p']:.3g}",
                f"{s['median_wall_refined_s']:.1f} / {s['median_wall_alone_s']:.1f} s",
            ]
        )
    head = [
        "setting",
        "PSO alone",
        "median change",
        "min / max",
        "refinement better",
        "Wilcoxon p",
        "median wall, refine / alone",
    ]
    out["pjf.table"] = "\n\n" + _table(head, rows) + "\n\n"

    m8 = load("per_joint_many_8")
    s = m8["summary"]
    out["pjm8.iterations"] = str(m8["settings"]["iterations_alone"])
    out["pjm8.summary"] = (
        f"a median {_pct(s['median_relative_gain'])} (min {_pct(s['min_relative_gain'])}, max "
        f"{_pct(s['max_relative_gain'])}; refinement better on {s['refined_better']} of "
        f"{s['n']} keys; Wilcoxon p = {s['wilcoxon_p']:.3g})"
    )
    out["pjm8.met"] = "met" if s["goal_met"] else "not met"

    eq, mk = load("per_joint_many_24"), load("per_joint_many_24_matched")
    rows = []
    for a, b in zip(eq["runs"], mk["runs"], strict=True):
        r, e, k = a["refined"], a["alone"], b["alone"]
        rows.append(
            [
                str(a["seed"]),
                f"{r['holdout']:.5f} ± {r['holdout_se']:.4f}",
                f"{r['holdout_before_refine']:.5f}",
                f"{e['holdout']:.5f} ± {e['holdout_se']:.4f}",
                _pct((e["holdout"] - r["holdout"]) / e["holdout"]),
                f"{k['holdout']:.5f} ± {k['holdout_se']:.4f} ({k['iterations']} it.)",
                _pct((k["holdout"] - b["refined"]["holdout"]) / k["holdout"]),
            ]
        )
    n_eq = eq["settings"]["iterations_alone"]
    head = [
        "key",
        "held-out, PSO + refine (24 L-BFGS steps)",
        "(its PSO start)",
        f"PSO alone, equal warm-up time ({n_eq} it.)",
        "change",
        "PSO alone, each key's time (`--match-each-key`)",
        "change",
    ]
    out["pjm24.table"] = "\n\n" + _table(head, rows) + "\n\n"
    for key, d in (("eq", eq), ("mk", mk)):
        s = d["summary"]
        out[f"pjm24.{key}_median"] = _pct(s["median_relative_gain"])
        out[f"pjm24.{key}_better"] = f"{s['refined_better']} of {s['n']}"
        out[f"pjm24.{key}_p"] = (
            f"sign test p = {s['sign_test_p']:.3g}, Wilcoxon p = {s['wilcoxon_p']:.3g}"
        )
        out[f"pjm24.{key}_walls"] = (
            f"{s['median_wall_refined_s']:.1f} s against {s['median_wall_alone_s']:.1f} s"
        )
    out["pjm24.eq_iterations"] = str(n_eq)
    s = mk["summary"]
    out["pjm24.mk_range"] = (
        f"min {_pct(s['min_relative_gain'])}, max {_pct(s['max_relative_gain'])}"
    )
    its = [r["alone"]["iterations"] for r in mk["runs"]]
    out["pjm24.mk_iterations"] = f"{min(its)}-{max(its)}"
    return out
