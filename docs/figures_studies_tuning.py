"""The figures of the tuning study page (docs/studies/tuning.md) and of the tuning guide's
figures that come from study data (docs/tuning.md).

`numbers(root) -> {key: text}` for the `<!--n:tstudy....-->` marks (docs/render_pages.py), from
docs/benchmarks/tuning_studies.json (benchmarks/tuning_studies.py), refine_walltime.json and
pso_functions.json; the per-joint page's (per_joint*.json) come from
docs/figures_studies_per_joint.py. Standard library only; the shared formatting is
docs/figures.py's.
"""

from __future__ import annotations

import importlib
import math
import re
import statistics
from pathlib import Path

_figures = importlib.import_module("figures")
_json, _table, _and, _pct = _figures._json, _figures._table, _figures._and, _figures._pct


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


_CTRL = {**_figures.LAW_NAMES, "ndo_nftsm": "NDO-NFTSM, `phi = 0`"}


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


_NAMES = _figures.LAW_NAMES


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
    per_joint = importlib.import_module(
        "figures_studies_per_joint"
    )._per_joint_page  # docs/studies/per_joint.md
    parts = (_pso_on_tuning, _old_box_faces, _refine_walltime, per_joint, _tuning_studies)
    for part in parts:
        out.update(part(root))
    return out
