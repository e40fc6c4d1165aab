"""The figures of the per-joint study page (docs/studies/per_joint.md), from
docs/benchmarks/per_joint*.json (benchmarks/per_joint.py).

`_per_joint_page(root) -> {key: text}` for its `<!--n:tstudy....-->` marks, called by
docs/figures_studies_tuning.py's `numbers`. Standard library only.
"""

from __future__ import annotations

import importlib
import math
import re
from pathlib import Path

_figures = importlib.import_module("figures")
_tuning = importlib.import_module("figures_studies_tuning")
_json, _table, _and = _figures._json, _figures._table, _figures._and
_pct, _range, wilcoxon_p = _tuning._pct, _tuning._range, _tuning.wilcoxon_p


def _pj(root: Path, name: str) -> dict:
    return _json(root, f"docs/benchmarks/{name}.json")


def _setup(d: dict) -> str:
    """The problem and budget of a per_joint.py run, as the page writes it."""
    s, p = d["settings"], d["problem"]
    gains = s.get("gains") or "beta,k1,K"
    opt = s.get("optimizer") or "adam"
    text = (
        f"`{p['plant']}()`, `{p['controller']}` with `{', '.join(gains.split(','))}` per joint "
        f"({p['n_tuned']} numbers), eq. (38) cost over {s['t_final']:g} s, "
        f"{s['noise_seeds']} training, {s['validation_seeds']} validation and "
        f"{s['holdout_seeds']} held-out noise seeds, {'float64' if s['x64'] else 'float32'}, "
        f'{s["particles"]} particles; "PSO + refine": {s["iterations"]} PSO iterations, then '
        f"{s['refine_steps']} {'L-BFGS' if opt == 'lbfgs' else 'Adam'} steps "
        f'(`gradient="{s["gradient"]}"`)'
    )
    if "phi" in p["base_gains"]:
        text += f", boundary layer `phi = {p['base_gains']['phi']:g}`"
    return text


def _self_change(d: dict) -> list[float]:
    """Held-out change of each accepted refinement against its own PSO start."""
    return [
        r["refined"]["holdout"] / r["refined"]["holdout_before_refine"] - 1
        for r in d["runs"]
        if r["refined"]["selected"] == "refined"
    ]


def _self_text(d: dict) -> str:
    ch = _self_change(d)
    lo, hi = sorted(-100 * c for c in ch)[:: len(ch) - 1] if len(ch) > 1 else (-100 * ch[0],) * 2
    n = len(d["runs"])
    rejected = [str(r["seed"]) for r in d["runs"] if r["refined"]["selected"] != "refined"]
    text = f"{lo:.0f}-{hi:.0f} % lower on {len(ch)} of {n} keys"
    if rejected:
        text += f" (key {_and(rejected)}: refinement rejected by the validation noise floor)"
    else:
        text += " (every key)"
    return text


def _best_steps(d: dict) -> str:
    steps = [
        re.search(r"best at step (\d+) of (\d+)", r["refined"]["refine_message"])
        for r in d["runs"]
        if r["refined"]["selected"] == "refined"
    ]
    last = sum(int(m.group(1)) == int(m.group(2)) for m in steps)
    return (
        f"best iterate at step {_and([m.group(1) for m in steps])} of "
        f"{steps[0].group(2)}; the last step on {last} of {len(steps)} keys"
    )


def _walls(d: dict) -> str:
    return _range([r["refined"]["wall_s"] for r in d["runs"]], lambda x: f"{x:.0f}") + " s"


def _agree(a: dict, b: dict) -> str:
    """How far the refined held-out costs of two runs of one problem are apart."""
    rel = [
        (abs(x["refined"]["holdout"] / y["refined"]["holdout"] - 1), x["seed"])
        for x, y in zip(a["runs"], b["runs"], strict=True)
    ]
    worst, key = max(rel)
    same = sum(r < 1e-4 for r, _ in rel)
    return (
        f"agree within 0.01 % on {same} of {len(rel)} keys (largest difference "
        f"{100 * worst:.2g} %, key {key})"
    )


def _step_cost(d: dict) -> float:
    """One refinement step's warm wall time in PSO iterations (from the warm-up)."""
    w, s = d["warmup"], d["settings"]
    return (w["wall_refined_s"] - w["wall_alone_at_same_iterations_s"]) / (
        s["refine_steps"] * w["pso_s_per_iteration"]
    )


def _faces(d: dict, arm: str, tol: float = 1e-3) -> str:
    """Coordinates within `tol` of the log box width of a bound, per key (`on_faces`' rule)."""
    space, found = d["problem"]["space"], []
    for r in d["runs"]:
        for gain, values in r[arm]["gains"].items():
            for j, v in enumerate(values if isinstance(values, list) else [values]):
                box = space.get(f"{gain}[{j}]")
                if box is None:
                    continue
                lo, hi = math.log10(box["lower"]), math.log10(box["upper"])
                u = (math.log10(v) - lo) / (hi - lo)
                if u < tol or u > 1 - tol:
                    side = "lower" if u < tol else "upper"
                    found.append(f"`{gain}[{j}]` {side} (key {r['seed']}, {v:.3g})")
    return _and(found) if found else "none"


def _per_joint_page(root: Path) -> dict[str, str]:
    pj, pjf = _pj(root, "per_joint"), _pj(root, "per_joint_fast")
    pjfm, pjl = _pj(root, "per_joint_fast_matched"), _pj(root, "per_joint_lbfgs24_matched")
    pjm, pjm8 = _pj(root, "per_joint_many"), _pj(root, "per_joint_many_8")
    eq, mk = _pj(root, "per_joint_many_24"), _pj(root, "per_joint_many_24_matched")
    out = {"tstudy.pj.goal": pj["summary"]["goal"].split(" (")[0] + " at equal wall time"}
    for key, d in (("pj", pj), ("pjm", pjm)):
        s = d["settings"]
        out[f"tstudy.{key}.setup"] = _setup(d)
        out[f"tstudy.{key}.iterations"] = str(s["iterations"])
        out[f"tstudy.{key}.compile"] = f"{d['warmup']['compile_s']:.0f}"
        out[f"tstudy.{key}.self"] = _self_text(d)
        out[f"tstudy.{key}.more"] = str(s["iterations_alone"] - s["iterations"])
        out[f"tstudy.{key}.loads"] = _range([r["load"] for r in d["runs"]], lambda x: f"{x:.1f}")
    del out["tstudy.pjm.compile"], out["tstudy.pjm.loads"]  # the page cites pj's alone
    longer = sum(r["refined"]["wall_s"] > r["alone"]["wall_s"] for r in pj["runs"])
    out["tstudy.pj.longer"] = f"{longer} of {len(pj['runs'])}"
    smoothed = [str(r["seed"]) for r in pj["runs"] if r["refined"]["gradient"] == "smoothed"]
    out["tstudy.pj.smoothed_keys"] = _and(smoothed)
    out["tstudy.pj.refine_walls"] = _walls(pj)
    # after the speed-up
    out["tstudy.pjf.per_iteration"] = _range(
        [x["warmup"]["pso_s_per_iteration"] for x in (pjf, pjfm)], lambda x: f"{x:.2f}"
    )
    out["tstudy.pjf.refine_walls"] = _range(
        [r["refined"]["wall_s"] for x in (pjf, pjfm) for r in x["runs"]], lambda x: f"{x:.0f}"
    ) + " s"  # fmt: skip
    out["tstudy.pjf.agree"] = _agree(pj, pjf)
    out["tstudy.pjf.warm_refined"] = f"{pjf['warmup']['wall_refined_s']:.1f}"
    out["tstudy.pjf.key_walls"] = _walls(pjf)
    s = pjf["summary"]
    out["tstudy.pjf.ratio"] = f"{s['median_wall_alone_s'] / s['median_wall_refined_s']:.1f}"
    out["tstudy.pjf.met"] = (
        "not met in any of the three settings"
        if not any(x["summary"]["goal_met"] for x in (pjf, pjfm, pjl))
        else "met in at least one setting"
    )
    out["tstudy.pjf.self6"] = _self_text(pjfm)
    out["tstudy.pjf.self24"] = _self_text(pjl)
    rejected = set.intersection(
        *[
            {r["seed"] for r in x["runs"] if r["refined"]["selected"] != "refined"}
            for x in (pj, pjf, pjfm, pjl)
        ]  # fmt: skip
    )
    out["tstudy.pjf.rejected"] = _and([str(k) for k in sorted(rejected)]) if rejected else "none"
    k1 = next(r for r in pjl["runs"] if r["seed"] == min(rejected, default=1))
    m = re.search(
        r"validation cost ([\d.e-]+) does not beat the start's ([\d.e-]+) by more than the "
        r"noise floor ([\d.e-]+)",
        k1["refined"]["refine_message"],
    )
    best, start, floor = (float(x) for x in m.groups())
    out["tstudy.pjf.k1"] = (
        f"{best:.4f} against the start's {start:.4f} ({_pct(best / start - 1, 0)}), "
        f"noise floor {floor:.4f}"
    )
    for key, d in (("steps6", pjfm), ("steps24", pjl)):
        st = d["settings"]
        opt = "L-BFGS" if st.get("optimizer") == "lbfgs" else "Adam"
        out[f"tstudy.pjf.{key}"] = f"{st['refine_steps']} {opt} steps"
    out["tstudy.pjf.validation_seeds"] = str(pjl["settings"]["validation_seeds"])
    # many per-joint gains
    sp = pjm["problem"]["space"]
    boxes = {}
    for name, box in sp.items():
        boxes.setdefault(name.split("[")[0], (box["lower"], box["upper"]))
    out["tstudy.pjm.boxes"] = ", ".join(f"`{g}` [{lo:g}, {hi:g}]" for g, (lo, hi) in boxes.items())
    out["tstudy.pjm.ki_base"] = f"{pjm['problem']['base_gains']['ki']:g}"
    out["tstudy.pjm.step_cost"] = f"{_step_cost(pjm):.1f}"
    s = pjm["summary"]
    out["tstudy.pjm.medians"] = (
        f"{s['median_holdout_refined']:.5f} (refine) vs {s['median_holdout_alone']:.5f} (alone)"
    )
    out["tstudy.pjm.alone_better"] = f"{s['n'] - s['refined_better']} of {s['n']}"
    out["tstudy.pjm.best_steps"] = _best_steps(pjm)
    out["tstudy.pjm.faces_refined"] = _faces(pjm, "refined")
    out["tstudy.pjm.faces_alone"] = _faces(pjm, "alone")
    rollouts = pjm["settings"]["particles"] * pjm["settings"]["noise_seeds"]
    out["tstudy.pjm.rollouts"] = (
        f"about {_step_cost(pjm) * rollouts:.0f} rollouts, against {rollouts} per PSO iteration"
    )
    pil = pjm["pilots"]
    pid = pil["ndo_pid_lbfgs_autodiff_12"]
    r0, p0 = pjm["runs"][0], pid["runs"][0]
    out["tstudy.pjm.pilot_pid"] = (
        f"PSO alone got {pid['settings']['iterations_alone']} iterations; refined held-out "
        f"{p0['refined']['holdout']:.5f} on key 0 against {r0['refined']['holdout']:.5f} here, "
        f"change {_pct(p0['relative_holdout_gain'])}"
    )
    na = pil["na_smc_adam_lr0.1_auto_15"]
    n0, ns = na["runs"][0], na["settings"]
    nsp = na["problem"]["space"]
    m = re.search(
        r"validation cost ([\d.e-]+) does not beat the start's ([\d.e-]+) by more than the "
        r"noise floor ([\d.e-]+)",
        n0["refined"]["refine_message"],
    )
    out["tstudy.pjm.pilot_na_setup"] = (
        f"`{', '.join(ns['gains'].split(','))}` per joint ({na['problem']['n_tuned']} numbers; "
        f"`phi = {na['problem']['base_gains']['phi']:g}`; `width` "
        f"[{nsp['width[0]']['lower']:g}, {nsp['width[0]']['upper']:g}] and `spread` "
        f"[{nsp['spread[0]']['lower']:g}, {nsp['spread[0]']['upper']:g}], log, around the "
        f"textbook's {na['problem']['base_gains']['width']:g} and "
        f"{na['problem']['base_gains']['spread']:g}), {ns['refine_steps']} Adam steps at "
        f'learning rate {ns["learning_rate"]:g}, `gradient="{ns["gradient"]}"`'
    )
    out["tstudy.pjm.pilot_na"] = (
        f"the check chose the {n0['refined']['gradient']} gradient; the best iterate's "
        f"validation cost {float(m.group(1)):.4f} did not beat the start's "
        f"{float(m.group(2)):.4f} by the noise floor {float(m.group(3)):.4f}, so the start came "
        f"back; PSO alone ({ns['iterations_alone']} iterations, {n0['alone']['wall_s']:.0f} s vs "
        f"{n0['refined']['wall_s']:.0f} s) was {-100 * n0['relative_holdout_gain']:.1f} % "
        f"better held out ({n0['alone']['holdout']:.4f} vs {n0['refined']['holdout']:.4f})"
    )
    # after the speed-up
    w = pjm8["warmup"]
    out["tstudy.pjm8.step_cost"] = f"{_step_cost(pjm8):.1f}"
    out["tstudy.pjm8.warmup"] = (
        f"{w['wall_refined_s']:.1f} s for {pjm8['settings']['iterations']} PSO iterations + "
        f"{pjm8['settings']['refine_steps']} steps, {w['pso_s_per_iteration']:.2f} s per iteration"
    )
    out["tstudy.pjm8.agree"] = _agree(pjm, pjm8)
    out["tstudy.pjm8.old"] = _pct(pjm["summary"]["median_relative_gain"], 0)
    met = [x["summary"]["goal_met"] for x in (eq, mk)]
    out["tstudy.pjm24.goal"] = (
        f"{'met' if met[0] else 'missed'} under the first matching and "
        f"{'met' if met[1] else 'missed'} under the second"
    )
    sig = [x["summary"]["wilcoxon_p"] < 0.05 for x in (eq, mk)]
    out["tstudy.pjm24.significant"] = (
        "neither" if not any(sig) else "both" if all(sig) else "one"
    ) + f" significant at Wilcoxon p < 0.05 on {len(eq['runs'])} keys"
    out["tstudy.pjm24.self"] = _self_text(eq)
    out["tstudy.pjm24.best_steps"] = _best_steps(eq)
    # the key whose PSO alone got worse held out with more iterations, the most
    k2e, k2m = max(
        zip(eq["runs"], mk["runs"], strict=True),
        key=lambda p: p[1]["alone"]["holdout"] / p[0]["alone"]["holdout"],
    )
    out["tstudy.pjm24.key2_key"] = str(k2e["seed"])
    out["tstudy.pjm24.key2"] = (
        f"training cost {k2e['alone']['train']:.5f} at {eq['settings']['iterations_alone']} "
        f"iterations, {k2m['alone']['train']:.5f} at {k2m['alone']['iterations']}; held-out "
        f"{k2e['alone']['holdout']:.5f} and {k2m['alone']['holdout']:.5f}: "
        + (
            "worse on the training seeds as well, so not overfitting: the longer swarm ended at "
            "another finalist"
            if k2m["alone"]["train"] > k2e["alone"]["train"]
            else "better on the training seeds, worse held out: overfitting the training seeds"
        )
    )
    return out


# --- docs/studies/tuning.md and the guide: benchmarks/tuning_studies.py ------------------
