"""The figures of the tuning study pages (docs/studies/tuning.md, docs/studies/per_joint.md)
and of the tuning guide's figures that come from study data (docs/tuning.md).

`numbers(root) -> {key: text}` for the `<!--n:tstudy....-->` marks (docs/render_pages.py), from
docs/benchmarks/tuning_studies.json (benchmarks/tuning_studies.py), refine_walltime.json,
pso_functions.json and per_joint*.json. Standard library only; the shared formatting is
docs/figures.py's.
"""

from __future__ import annotations

import importlib.util
import math
import re
import statistics
from pathlib import Path


def _sibling(name: str):
    """The module `docs/<name>.py` (docs/ is no package)."""
    spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_figures = _sibling("figures")
_json, _table, _and = _figures._json, _figures._table, _figures._and


def _pct(x: float, digits: int = 1) -> str:
    return f"{100 * x:+.{digits}f} %"


def _range(values, fmt) -> str:
    lo, hi = min(values), max(values)
    return fmt(lo) if fmt(lo) == fmt(hi) else f"{fmt(lo)}-{fmt(hi)}"


def wilcoxon_p(diffs: list[float]) -> float:
    """Exact two-sided Wilcoxon signed-rank p of paired differences (no zeros, no ties).

    The null distribution of `W+` (the rank sum of the positive differences) by counting the
    `2^n` sign patterns; p = min(1, 2 min(P(W+ <= w), P(W+ >= w))), as `scipy.stats.wilcoxon`.
    """
    d = [x for x in diffs if x != 0]
    n = len(d)
    order = sorted(range(n), key=lambda i: abs(d[i]))
    w = sum(rank + 1 for rank, i in enumerate(order) if d[i] > 0)
    counts = [1] + [0] * (n * (n + 1) // 2)  # counts[s]: sign patterns with W+ = s
    for r in range(1, n + 1):
        for s in range(len(counts) - 1, r - 1, -1):
            counts[s] += counts[s - r]
    total = 2**n
    low, high = sum(counts[: w + 1]) / total, sum(counts[w:]) / total
    return min(1.0, 2 * min(low, high))


# --- docs/tuning.md (the guide): the PSO settings on the tuning problems -----------------


def _pso_on_tuning(root: Path) -> dict[str, str]:
    """The jf default against the paper's PSO values on the tuning problems (training cost)."""
    t = _json(root, "docs/benchmarks/pso_functions.json")["tune"]
    by = {(r["controller"], r["config"]): r for r in t["rows"]}
    names = sorted({r["controller"] for r in t["rows"]})
    new, old = [], []
    for c in names:
        new += by[(c, "jf_default")]["train_costs"]
        old += by[(c, "jf_paper")]["train_costs"]
    wins = sum(a < b for a, b in zip(new, old, strict=True))
    ratio = math.exp(statistics.fmean(math.log(a / b) for a, b in zip(new, old, strict=True)))
    n_keys = len(by[(names[0], "jf_default")]["train_costs"])
    each = {
        c: math.exp(
            statistics.fmean(
                math.log(x / y)
                for x, y in zip(
                    by[(c, "jf_default")]["train_costs"],
                    by[(c, "jf_paper")]["train_costs"],
                    strict=True,
                )
            )
        )
        for c in names
    }
    driver = max(each, key=lambda c: abs(math.log(each[c])))
    p = wilcoxon_p([a - b for a, b in zip(new, old, strict=True)])
    return {
        "tstudy.pso_tune_setup": f"{len(names)} controllers x {n_keys} keys, 20 x 30, single "
        f"seed, {t['t_final']:g} s",
        "tstudy.pso_tune_result": f"{wins} wins for the new default, {len(new) - wins} for the "
        f"paper's, exact Wilcoxon p = {p:.2f}; geometric-mean cost ratio {ratio:.3f}, driven by "
        f"{_NAMES.get(driver, driver)} ({each[driver]:.3f})",
    }


def _old_box_faces(root: Path) -> dict[str, str]:
    """docs/tuning.md: which optima of search_boxes.json sat on a face of the 0.1.0 boxes."""
    runs = _json(root, "docs/benchmarks/search_boxes.json")["runs"]
    found = [
        f"{_NAMES.get(k.split('/')[0], k)} `{g}` ({side}, seed {k.split('/')[2]})"
        for k, v in runs.items()
        if "/default/" in k
        for g, side in v["on_face"].items()
    ]
    n = sum("/default/" in k for k in runs)
    return {"tstudy.old_box_faces": f"{_and(found) if found else 'none'}, of {n} runs"}


# --- docs/studies/tuning.md: refinement vs PSO at equal wall time (refine_walltime.json) ---


_CTRL = {
    "ndo_nftsm": "NDO-NFTSM, `phi = 0`",
    "ndo_erlsmc": "NDO-ERLSMC",
    "na_smc": "NA-SMC",
    "ndo_pid": "NDO-PID",
}


def _refine_walltime(root: Path) -> dict[str, str]:
    d = _json(root, "docs/benchmarks/refine_walltime.json")
    s, rows = d["settings"], d["rows"]
    out = {}
    its = [r[f"pso_eq_{o}"]["iterations"] for r in rows for o in ("adam", "lbfgs")]
    out["tstudy.rw.setup"] = (
        f"{s['t_final']:g} s, robust objective, {s['seeds']} PSO keys, {s['particles']} "
        f"particles x {s['iterations']} iterations, then {s['adam_steps']} Adam or "
        f'{s["lbfgs_steps"]} L-BFGS steps; "PSO alone" continues the same swarm for as many '
        f"iterations as the refinement took wall time ({min(its)}-{max(its)}); "
        f"{d['dtype']}; {d['total_s']:,.0f} s in all"
    )
    table = []
    for ctrl in ("ndo_nftsm", "na_smc", "ndo_pid", "ndo_erlsmc"):
        cells = [_CTRL[ctrl]]
        for opt in ("adam", "lbfgs"):
            c = d["summary"][ctrl][opt]["change_vs_equal_time_pso"]
            cell = f"{_pct(c['median'], 2)} ({_pct(c['min'])} to {_pct(c['max'])})"
            cell += f", p = {c['sign_flip_p_one_sided']:.2g}"
            cells.append(cell)
        table.append(cells)
    out["tstudy.rw.table"] = "\n\n" + _table(["controller", "Adam", "L-BFGS"], table) + "\n\n"
    # what refinement itself did: accepted runs and their own change
    for ctrl in ("ndo_nftsm",):
        mine = [r for r in rows if r["controller"] == ctrl]
        for opt in ("adam", "lbfgs"):
            acc = sum(r[opt]["improved"] for r in mine)
            out[f"tstudy.rw.{ctrl}_{opt}_accepted"] = f"{acc} of {len(mine)}"
    nf = [r for r in rows if r["controller"] == "ndo_nftsm"]
    gains = []
    for r in nf:
        m = re.search(r"validation cost ([\d.e-]+) does not beat the start's ([\d.e-]+)",
                      r["adam"]["message"])  # fmt: skip
        if m:
            gains.append(1 - float(m.group(1)) / float(m.group(2)))
    pos = [g for g in gains if g > 0]
    out["tstudy.rw.nftsm_adam_rejected"] = (
        f"{_range(pos, lambda x: f'{100 * x:.1f}')} % validation gains on {len(pos)} keys"
    )
    na = {r["seed"]: r for r in rows if r["controller"] == "na_smc"}
    worst = min(na, key=lambda k: na[k]["pso_eq_adam"]["change_refined_vs_this"])
    out["tstudy.rw.na_key"] = str(worst)
    out["tstudy.rw.na_key_change"] = (
        f"{_pct(na[worst]['pso_eq_adam']['change_refined_vs_this'], 0)} Adam, "
        f"{_pct(na[worst]['pso_eq_lbfgs']['change_refined_vs_this'], 0)} L-BFGS"
    )
    cos = [c for r in na.values() if (c := r["adam"]["gradient_cosine"]) < -0.5]
    out["tstudy.rw.na_cosine"] = (
        f"cosine {_range(cos, lambda x: f'{x:.1f}')} on {len(cos)} NA-SMC keys" if cos else "none"
    )
    lb = []
    for ctrl in ("ndo_nftsm", "na_smc", "ndo_pid", "ndo_erlsmc"):
        ratio = statistics.median(
            r["lbfgs"]["wall_s"] / r["adam"]["wall_s"] for r in rows if r["controller"] == ctrl
        )
        lb.append(f"{_CTRL[ctrl].split(',')[0]} {ratio:.2f}")
    out["tstudy.rw.lbfgs_over_adam"] = ", ".join(lb)
    ratios = [
        d["summary"][c][o]["wall_ratio_refined_over_equal_time_pso_median"]
        for c in d["summary"]
        for o in ("adam", "lbfgs")
    ]
    out["tstudy.rw.wall_ratios"] = _range(ratios, lambda x: f"{x:.2f}")
    return out


# --- docs/studies/per_joint.md (per_joint*.json, benchmarks/per_joint.py) ----------------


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


_NAMES = {"ndo_nftsm": "NDO-NFTSM", "ndo_erlsmc": "NDO-ERLSMC", "na_smc": "NA-SMC",
          "ndo_pid": "NDO-PID"}  # fmt: skip


def _g(x: float, digits: int = 4) -> str:
    """`x` to `digits` significant figures, plain where short (`0.03825`, `9995`, `5.38e-04`)."""
    if x == 0 or 1e-3 <= abs(x) < 1e5:
        return _figures._plain(x, digits)
    return f"{x:.{digits - 1}e}"


def _gains_text(gains: dict, on_face: dict | None = None) -> str:
    on_face = on_face or {}
    return ", ".join(f"{k} {_g(v, 3)}{'*' if k in on_face else ''}" for k, v in gains.items())


def _pm(entry: dict) -> str:
    return f"{_g(entry['cost'])} ± {_g(entry['se'], 2)}"


def _rel(a: float, b: float) -> str:
    """`a` relative to `b` as a signed percentage."""
    return _pct(a / b - 1, 0)


def _tuning_studies(root: Path) -> dict[str, str]:
    d = _json(root, "docs/benchmarks/tuning_studies.json")
    st, f32, f64 = d["settings"], d["float32"], d["float64"]
    out = {}
    budget = f"{st['particles']} x {st['iterations']}"
    out["tstudy.horizon"] = f"{st['t_final']:g}"
    out["tstudy.budget"] = budget
    out["tstudy.total"] = f"{d['total_s'] / 60:.1f} min"
    out["tstudy.loads"] = (
        f"{d['load_average_at_start'][0]:.1f} at the start, {d['load_average_at_end'][0]:.1f} at "
        f"the end"
    )
    # (a) the robust default and the boundary layer (float32)
    df = f32["defaults"]
    one, eight, phi = df["single_seed"], df["default_seeds"], df["phi_0.01"]
    out["tstudy.def.setup"] = (
        f"NDO-NFTSM, {st['scenario']}, {st['t_final']:g} s, {budget} PSO with key 0, no "
        f"refinement, float32, each `jf.tune` run twice in one process (the second pass has "
        f"every program compiled); held-out: {eight['n_holdout']} seeds of the held-out stream, "
        f"mean eq. (38) cost ± standard error"
    )
    nf64 = f64["controllers"].get("ndo_nftsm", {})
    rows = []
    for label, r in (
        ("single seed (`jf.Seeds.single()`)", one),
        (f"{eight['n_training']} seeds (default `jf.Seeds()`)", eight),
        (f"{phi['n_training']} seeds, `phi = 0.01` preset", phi),
    ):
        rows.append(
            [
                label,
                f"{r['pso_run_s_compiled']:.2f}",
                f"{r['tune_wall_s_compiled']:.1f} / {r['tune_wall_s_first_call']:.1f}",
                _g(r["train"]),
                _pm(r["holdout"]["final"]),
                _gains_text(r["gains"], r["on_face"]),
            ]
        )
    t1 = nf64.get("table1", {}).get("gains")
    rows.append(
        [
            "Table 1 gains (no tuning)",
            "",
            "",
            "",
            _pm(eight["holdout"]["table1"]),
            _gains_text(t1) if t1 else "",
        ]  # fmt: skip
    )
    head = [
        "training",
        "PSO run (s), compiled",
        "`tune` wall (s), compiled / first call",
        "training cost",
        "held-out cost ± SE",
        "tuned gains",
    ]
    out["tstudy.def.table"] = "\n\n" + _table(head, rows) + "\n\n"
    out["tstudy.def.pso_ratio"] = f"{eight['pso_run_s_compiled'] / one['pso_run_s_compiled']:.1f}"
    out["tstudy.def.tune_ratio"] = (
        f"{eight['tune_wall_s_compiled'] / one['tune_wall_s_compiled']:.1f}"
    )
    first = [r["tune_wall_s_first_call"] - r["tune_wall_s_compiled"] for r in (one, eight)]
    out["tstudy.def.first_extra"] = _range(first, lambda x: f"{x:.0f}") + " s"
    a, b = one["holdout"]["final"], eight["holdout"]["final"]
    gap = (a["cost"] - b["cost"]) / math.hypot(a["se"], b["se"])
    out["tstudy.def.one_vs_eight"] = (
        f"{_g(a['cost'])} against {_g(b['cost'])}, {abs(gap):.1f} combined standard errors "
        + ("apart: within the noise" if abs(gap) < 2 else "apart")
    )
    out["tstudy.def.one_vs_eight_verdict"] = (
        "as well as" if abs(gap) < 2 else ("better than" if gap < 0 else "worse than")
    )
    out["tstudy.def.phi_tuned"] = (
        f"{_rel(phi['holdout']['final']['cost'], eight['holdout']['final']['cost'])} "
        f"({_g(phi['holdout']['final']['cost'])} vs {_g(eight['holdout']['final']['cost'])})"
    )
    out["tstudy.def.phi_untuned"] = (
        f"{_rel(phi['holdout']['start']['cost'], phi['holdout']['table1']['cost'])} held out "
        f"({_g(phi['holdout']['start']['cost'])} vs {_g(phi['holdout']['table1']['cost'])})"
    )
    out["tstudy.def.phi_preset"] = (
        f"Table 1 with `phi = 0.01`: "
        f"{_rel(phi['holdout']['start']['cost'], phi['holdout']['table1']['cost'])} held out; "
        f"tuned: {_rel(phi['holdout']['final']['cost'], eight['holdout']['final']['cost'])} held "
        f"out against the tuned paper law"
    )
    runs = (one, eight, phi)
    diff = max(abs(r["pso_best_alone"] / r["pso_best_batched"] - 1) for r in runs)
    won = sum(r["selected"] == "pso" for r in runs)
    out["tstudy.def.batched"] = (
        f"agreed within a relative {diff:.1e} for the PSO bests of the {len(runs)} runs above, and "
        f"PSO's own best was the float64 winner among the finalists in {won} of {len(runs)}"
    )
    out["tstudy.def.batched_short"] = (
        f"agreed within a relative {diff:.1e} for the PSO bests of {len(runs)} tuning runs, and "
        f"PSO's own best won the float64 finalists in {won} of {len(runs)}"
    )
    # (b) the paper's PSO
    rows = []
    for dtype in ("float32", "float64"):
        runs = d[dtype]["pso_wall"]["runs"]
        later = [r["run_s"] for r in runs[1:]]
        rows.append(
            [
                dtype,
                f"{runs[0]['compile_s']:.1f}",
                f"{runs[0]['run_s']:.2f}",
                f"{_range(later, lambda x: f'{x:.2f}')} ({len(later)} runs)",
            ]
        )
    head = ["precision", "compile (s), first run", "first run (s)", "later runs (s)"]
    out["tstudy.pso.table"] = "\n\n" + _table(head, rows) + "\n\n"
    n = f32["pso_wall"]["rollouts"]
    per = [
        r["run_s"] / n * 1e3
        for dtype in ("float32", "float64")
        for r in d[dtype]["pso_wall"]["runs"]
    ]
    out["tstudy.pso.rollouts"] = str(n)
    out["tstudy.pso.per_rollout"] = _range(per, lambda x: f"{x:.1f}") + " ms"
    # (c) the four controllers (float64)
    ctrls = f64["controllers"]
    rows = []
    for name, c in ctrls.items():
        t, u = c["table1"], c["tuned"]
        rows.append(
            [
                _NAMES.get(name, name),
                f"{_g(t['train'], 3)} / {_g(t['mse'], 3)} / {_g(t['mae'], 3)}",
                f"{_g(u['train'], 3)} / {_g(u['mse'], 3)} / {_g(u['mae'], 3)}",
                f"{_g(t['holdout']['cost'], 3)} -> {_g(u['holdout']['cost'], 3)}",
                f"{_g(t['chattering_index'], 2)} -> {_g(u['chattering_index'], 3)}",
                _gains_text(u["gains"], c["on_face"]),
            ]
        )
    head = [
        "controller",
        "Table 1: cost / MSE / MAE",
        "tuned: cost / MSE (rad^2) / MAE (rad)",
        "held-out cost, Table 1 -> tuned",
        "chattering (N m), Table 1 -> tuned",
        "tuned gains",
    ]
    out["tstudy.ctrl.table"] = "\n\n" + _table(head, rows) + "\n\n"
    any_c = next(iter(ctrls.values()))
    out["tstudy.ctrl.setup"] = (
        f"{st['scenario']}, {st['t_final']:g} s, float64; `jf.tune` with "
        f"`(jf.PSO({st['particles']}, {st['iterations']}), jf.Refine(n_steps="
        f'{st["refine_steps"]}, when="always"))`, the default seeds '
        f"({any_c['n_training']} training, {any_c['n_holdout']} held out) and key 0 for every "
        f"controller"
    )
    by_tuned = sorted(ctrls, key=lambda k: ctrls[k]["tuned"]["holdout"]["cost"])
    by_table1 = sorted(ctrls, key=lambda k: ctrls[k]["table1"]["holdout"]["cost"])
    out["tstudy.ctrl.rank_tuned"] = " < ".join(_NAMES.get(k, k) for k in by_tuned)
    out["tstudy.ctrl.rank_table1"] = " < ".join(_NAMES.get(k, k) for k in by_table1)
    faces = [
        f"{_NAMES.get(k, k)} `{g}` ({side})"
        for k, c in ctrls.items()
        for g, side in c["on_face"].items()
    ]
    out["tstudy.ctrl.faces"] = (
        _and(faces) + " (a wider box could change the ranking there)" if faces else "none"
    )
    first = by_table1[0]
    out["tstudy.ctrl.reversal"] = (
        f"{_NAMES.get(first, first)}, first at the Table 1 gains (as in the paper's Table 3), is "
        + (
            "last after tuning"
            if by_tuned[-1] == first
            else f"number {by_tuned.index(first) + 1} of {len(by_tuned)} after tuning"
        )
    )
    acc = [k for k, c in ctrls.items() if c["refine"]["improved"]]
    held = {
        k: ctrls[k]["tuned"]["holdout"]["cost"] / ctrls[k]["finalist_holdout"]["cost"] - 1
        for k in acc
    }
    listed = _and([f"{_NAMES.get(k, k)} {_pct(h)} held out" for k, h in held.items()])
    out["tstudy.ctrl.accepted"] = f"{len(acc)} of {len(ctrls)} controllers ({listed or 'none'})"
    more = [
        k
        for k, c in ctrls.items()
        if c["tuned"]["chattering_index"] > c["table1"]["chattering_index"]
    ]
    out["tstudy.ctrl.chatter"] = (
        "every tuned controller chatters more than its Table 1 gains"
        if len(more) == len(ctrls)
        else f"tuning raised the chattering of {_and([_NAMES.get(k, k) for k in more]) or 'none'}"
    )
    ref = []
    for k, c in ctrls.items():
        r = c["refine"]
        if r["improved"]:
            h = c["tuned"]["holdout"]["cost"] / c["finalist_holdout"]["cost"] - 1
            ref.append(
                f"{_NAMES.get(k, k)} {_pct(r['change'], 1)} training, {_pct(h, 1)} held out "
                f"({r['gradient']} gradient)"
            )
        else:
            ref.append(f"{_NAMES.get(k, k)} rejected (start returned, {r['gradient']} gradient)")
    out["tstudy.ctrl.refine"] = "; ".join(ref)
    nf = ctrls.get("ndo_nftsm")
    if nf:
        out["tstudy.nftsm.costs"] = (
            f"Table 1 {_g(nf['table1']['train'])}, PSO optimum {_g(nf['pso']['train'])}, result "
            f"{_g(nf['tuned']['train'])} (training cost, {nf['n_training']} seeds); held out "
            f"{_pm(nf['table1']['holdout'])}, {_pm(nf['pso']['holdout'])} and "
            f"{_pm(nf['tuned']['holdout'])}"
        )
        out["tstudy.nftsm.pso_gain"] = _rel(nf["pso"]["train"], nf["table1"]["train"])
        out["tstudy.nftsm.refine"] = nf["refine"]["message"]
        out["tstudy.nftsm.chatter"] = f"{nf['tuned']['chattering_index']:.0f}"
        out["tstudy.nftsm.gains"] = _gains_text(nf["tuned"]["gains"], nf["on_face"])
        out["tstudy.nftsm.table1_gains"] = _gains_text(nf["table1"]["gains"])
    # (d) memory
    mem = {(dt, r["t_final"], r["checkpoint"]): r for dt in ("float32", "float64")
           for r in d[dt]["memory"]}  # fmt: skip
    rows = []
    for t_final in (st["t_final"], st["long"]):

        def mb(dt, flag, t_final=t_final):
            return f"{mem[(dt, t_final, flag)]['temp_bytes'] / 1e6:.2f}"

        runs = mem[("float64", t_final, True)]["run_s"] + mem[("float64", t_final, False)]["run_s"]
        fin = all(mem[(dt, t_final, f)]["finite"] for dt in ("float32", "float64")
                  for f in (True, False))  # fmt: skip
        rows.append(
            [
                f"{t_final:g} s",
                f"{mb('float64', True)} / {mb('float32', True)}",
                f"{mb('float64', False)} / {mb('float32', False)}",
                f"{_range(runs, lambda x: f'{x:.3f}')} s" + (", finite" if fin else ", NOT finite"),
            ]
        )
    head = [
        "horizon",
        "checkpointed scan body: temp MB (f64 / f32)",
        "without: temp MB (f64 / f32)",
        "value_and_grad (f64), compiled",
    ]
    out["tstudy.mem.table"] = "\n\n" + _table(head, rows) + "\n\n"
    lo, hi = st["t_final"], st["long"]
    grow = [mem[(dt, hi, f)]["temp_bytes"] / mem[(dt, lo, f)]["temp_bytes"]
            for dt in ("float32", "float64") for f in (True, False)]  # fmt: skip
    out["tstudy.mem.growth"] = (
        f"{_range(grow, lambda x: f'{x:.1f}')}x the memory for {hi / lo:g}x the horizon"
    )
    shrink = [mem[(dt, hi, False)]["temp_bytes"] / mem[(dt, hi, True)]["temp_bytes"]
              for dt in ("float32", "float64")]  # fmt: skip
    out["tstudy.mem.shrink"] = _range(shrink, lambda x: f"{x:.1f}")
    out["tstudy.mem.long"] = f"{hi:g}"
    return out


def numbers(root: Path) -> dict[str, str]:
    """Every `tstudy.` figure."""
    out: dict[str, str] = {}
    parts = (_pso_on_tuning, _old_box_faces, _refine_walltime, _per_joint_page, _tuning_studies)
    for part in parts:
        out.update(part(root))
    return out
