"""The guides' figures from committed data: shared formatting, the sweeps page and the tuning
page's PSO, refinement-rule and search-box figures (per joint: docs/figures_tuning.py).

Each function returns `{key: text}` for the `<!--n:key-->...<!--/n-->` marks of a page
(docs/render_pages.py). Standard library only.
"""

from __future__ import annotations

import importlib
import math
from pathlib import Path

_readme = importlib.import_module("render_readme")
_sig, _thousands, _json, _csv = _readme._sig, _readme._thousands, _readme._json, _readme._csv

# the four laws' names as the pages print them
LAW_NAMES = {"ndo_nftsm": "NDO-NFTSM", "ndo_erlsmc": "NDO-ERLSMC", "na_smc": "NA-SMC",
             "ndo_pid": "NDO-PID"}  # fmt: skip


def _pct(x: float, digits: int = 1) -> str:
    """A signed percentage: `0.012` -> `+1.2 %`."""
    return f"{100 * x:+.{digits}f} %"


def _e(x: float, digits: int = 3) -> str:
    """`x` to `digits` significant figures in e-notation without `+` and leading zeros
    (`8.50e3`, `1.7e-5`)."""
    m, e = f"{float(x):.{digits - 1}e}".split("e")
    return f"{m}e{int(e)}"


def _load(uptime: str) -> str:
    """`uptime`'s 1-minute load average (`... load average: 1.68, 2.41, 3.13` -> `1.7`)."""
    return f"{float(uptime.split('load average:')[1].split(',')[0]):.1f}"


def _and(items: list[str]) -> str:
    """`["1", "2", "3"]` -> `1, 2 and 3`."""
    return ", ".join(items[:-1]) + f" and {items[-1]}" if len(items) > 1 else items[0]


def _uptime_loads(uptime: str) -> str:
    """`... load average: 7.17, 5.56, 3.60` -> `7.17, 5.56, 3.60`."""
    return uptime.split("load average:")[1].strip()


def _rate(x: float) -> str:
    return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"


def _plain(x: float, digits: int = 2) -> str:
    """`x` to `digits` significant figures without an exponent (`0.00088`, `0.68`)."""
    return f"{x:.{max(0, digits - 1 - math.floor(math.log10(abs(x))))}f}" if x else "0"


def _table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def _k(k: float) -> str:
    """An observer gain as the page writes it: `6.8`, `368`."""
    return f"{k:.2g}" if k < 10 else f"{k:.0f}"


def _sweeps(root: Path) -> dict[str, str]:
    """docs/sweeps.md: the maps (sweep_maps.py, sweep_maps_facts.py) and sweep.json."""
    out: dict[str, str] = {}
    maps = _json(root, "docs/sweeps/maps.json")
    names = ("stiffness_x_K", "stiffness_x_gamma1_na_smc", "period_x_stiffness", "inertia_x_noise")
    m = [maps["maps"][k] for k in names]
    out["maps.programs"] = ", ".join(str(x["programs"]) for x in m[:3]) + f" and {m[3]['programs']}"
    out["maps.wall_s"] = (
        ", ".join(f"{x['wall_s']:.0f}" for x in m[:3]) + f" and {m[3]['wall_s']:.0f}"
    )
    out["maps.load"] = _load(maps["uptime"])
    period = maps["maps"]["period_x_stiffness"]
    n_ctrl = len(period["controllers"])
    out["maps.period_pairs"] = str(period["programs"] // n_ctrl)
    out["maps.period_s_per_program"] = f"{period['wall_s'] / period['programs']:.1f}"

    f = _json(root, "docs/sweeps/facts.json")
    out["facts.rollouts"] = _thousands(f["rollouts"])
    osc = f["oscillation"]
    out["facts.k_max_mse"] = f"{f['max_mse']['stiffness_x_K']:.2f}"
    out["facts.k_max_error"] = f"{osc['max_error_above']:.2f}"
    out["facts.gamma1_max_mse"] = f"{f['max_mse']['stiffness_x_gamma1_na_smc']:.2f}"
    inertia = f["inertia"]
    lo, hi = inertia["ndo_nftsm"]["inertia_range"]
    out["facts.inertia_range"] = f"{lo:.2f}-{hi:.2f}"
    nftsm = inertia["ndo_nftsm"]["mse_range"]
    out["facts.inertia_nftsm"] = f"{_sig(nftsm[0])} to {_sig(nftsm[1])}"
    out["facts.inertia_nftsm_lowest"] = f"{inertia['ndo_nftsm']['lowest_at_inertia']:.2f}"
    for c, digits in (("ndo_erlsmc", 3), ("ndo_pid", 2), ("na_smc", 2)):
        a, b = inertia[c]["mse_range"]
        out[f"facts.inertia_{c}"] = f"{_sig(a, digits)}-{_sig(b, digits)}"
    out["facts.inertia_others_lowest"] = f"{inertia['ndo_pid']['lowest_at_inertia']:.2f}"
    r1, r2 = f["ranking_inertia_x_noise"], f["ranking_period_x_stiffness"]
    out["facts.ranking_inertia_points"] = str(r1["points"]) if r1["held"] == r1["points"] else "?"
    out["facts.ranking_period_points"] = str(r2["points"]) if r2["held"] == r2["points"] else "?"
    og = f["observer_gain"]
    out["facts.k_table1_grid"] = f"{og['table1_K_grid']:.1f}"
    out["facts.k_stiffness"] = f"{og['stiffness']:.0f}"
    out["facts.k_nftsm_mse"] = _sig(og["nftsm_mse_table1_K"])
    out["facts.k_nftsm_max_mse"] = _sig(og["nftsm_max_mse_table1_K_all_stiffness"])
    out["facts.k_best"] = f"{og['nftsm_best_K']:.0f}"
    out["facts.k_best_mse"] = _sig(og["nftsm_best_mse"])
    out["facts.k_ratio"] = f"{og['ratio_table1_over_best']:.1f}"
    out["facts.osc_points"] = str(osc["points_above"])
    out["facts.osc_of"] = str(osc["points"])
    out["facts.osc_threshold"] = f"{osc['threshold_mse']:g}"
    a, b = osc["mse_range_above"]
    out["facts.osc_range"] = f"{a:.2f}-{b:.2f}"
    axis = maps["maps"]["stiffness_x_K"]["axes"][0]  # plant.tendon_stiffness=log:LO:HI:N
    lo_s, hi_s, n_s = axis.split("=log:")[1].split(":")
    n_grid = int(n_s)
    grid = [float(lo_s) * (float(hi_s) / float(lo_s)) ** (i / (n_grid - 1)) for i in range(n_grid)]

    def stiff(xs: list[float]) -> str:
        """Grid stiffnesses as runs of neighbours: `25-251 and 1000`, `every stiffness`."""
        if len(xs) == n_grid:
            return "every stiffness"
        idx = [min(range(n_grid), key=lambda i: abs(math.log(grid[i] / x))) for x in sorted(xs)]
        runs, start = [], idx[0]
        for a, b in zip(idx, [*idx[1:], None], strict=True):
            if b != a + 1:
                lo, hi = f"{grid[start]:.0f}", f"{grid[a]:.0f}"
                runs.append(lo if lo == hi else f"{lo}-{hi}")
                if b is not None:
                    start = b
        return _and(runs)

    for c in ("ndo_nftsm", "ndo_erlsmc", "ndo_pid"):
        parts = [
            f"K = {_k(float(k))} ({stiff(v)})"
            for k, v in sorted(osc.get(c, {}).items(), key=lambda kv: float(kv[0]))
        ]
        out[f"facts.osc_{c}"] = _and(parts) if parts else "no K"
    per = f["period"]
    lo_sub, hi_sub = per["substeps_range"]
    out["facts.period_substeps"] = f"{lo_sub}-{hi_sub}"
    nf, pid = per["ndo_nftsm"]["mse"], per["ndo_pid"]["mse"]
    out["facts.period_nftsm"] = f"{_sig(nf[0])} to {_sig(nf[-1])}"
    out["facts.period_pid"] = f"{_sig(pid[0])} to {_sig(pid[-1])}"
    out["facts.period_monotone"] = (
        "grows smoothly" if all(a < b for a, b in zip(nf[:-1], nf[1:], strict=True)) else "changes"
    )
    sub = maps["maps"]["stiffness_x_K"]["controllers"]["ndo_nftsm"]["substeps"]
    out["maps.substeps"] = f"{min(sub)} to {max(sub)} substeps, {len(sub)} distinct counts"

    s = _json(root, "docs/benchmarks/sweep.json")
    e = s["sweep_vs_engine"]
    out["sweep.load_before"] = _load(s["uptime_before"])
    out["sweep.load_after"] = _load(s["uptime_after"])
    out["sweep.rollouts"] = _thousands(e["rollouts"])
    out["sweep.sweep_s"] = f"{e['sweep_s']:.2f}"
    out["sweep.bare_s"] = f"{e['bare_sharded_s']:.2f}"
    out["sweep.over_bare"] = f"{e['sweep_over_bare']:.2f}"
    out["sweep.over_bare_1024"] = f"{e['sweep_chunk_1024_over_bare']:.2f}"
    out["sweep.met_over_bare"] = (
        "yes" if e["sweep_over_bare"] <= e["goal_sweep_over_bare"] else "no"
    )
    out["sweep.map_s"] = f"{e['map_100x100_K_x_noise_after_compilation_s']:.2f}"
    out["sweep.map_first_s"] = f"{e['map_100x100_K_x_noise_first_call_s']:.2f}"
    bare = e["times_s"]["bare"]
    out["sweep.bare_spread"] = f"{min(bare):.2f}-{max(bare):.2f}"
    st = s["stream"]
    out["sweep.stream_rss"] = f"{st['resume_maxrss_mib']:.0f}"
    out["sweep.stream_chunks"] = str(st["chunks_total"])
    out["sweep.stream_chunk"] = str(st["chunk_size"])
    out["sweep.stream_t"] = f"{st['t_final_s']:g}"
    out["sweep.stream_killed_after"] = str(st["chunks_done_at_sigkill"])
    out["sweep.stream_kept"] = str(st["chunks_kept_on_resume"])
    out["sweep.stream_computed"] = str(st["chunks_computed_on_resume"])
    c2 = s["compile_two_static_axes"]
    out["sweep.compile_programs"] = str(c2["programs"])
    out["sweep.compile_s"] = f"{c2['wall_s']:.1f}"
    out["sweep.compile_per_program"] = f"{c2['wall_s'] / c2['programs']:.0f}"
    return out


def _pso_functions(root: Path) -> dict[str, str]:
    """docs/tuning.md: benchmarks/pso_functions.py (pso_functions.json, part "functions")."""
    out: dict[str, str] = {}
    f = _json(root, "docs/benchmarks/pso_functions.json")["functions"]
    default = f["jf_default_is"][0]
    rank = {k: f"{v['mean_rank']:.2f}" for k, v in f["summary"].items()}
    for key, name in (
        ("default", default),
        ("constriction", "jf_constriction"),
        ("paper", "jf_paper"),
        ("pyswarms_constriction", "pyswarms_constriction"),
        ("pyswarms_doc", "pyswarms_doc"),
        ("evosax", "evosax_default"),
    ):
        out[f"pso_functions.rank_{key}"] = rank[name]
    out["pso_functions.settings"] = str(len(f["summary"]))
    rows = f["results"]
    out["pso_functions.problems"] = str(len(rows))
    wins = sum(
        r["methods"][default]["error"]["median"] < r["methods"]["jf_paper"]["error"]["median"]
        for r in rows
    )
    out["pso_functions.default_wins"] = f"{wins} of {len(rows)}"
    out["pso_functions.total_s"] = f"{f['total_time_s']:.0f}"
    lo, hi = f["loadavg_before"][0], f["loadavg_after"][0]
    out["pso_functions.load"] = f"{min(lo, hi):.0f}-{max(lo, hi):.0f}"
    selected = [
        ("sphere", 2),
        ("rastrigin", 2),
        ("schwefel", 2),
        ("sphere", 30),
        ("rosenbrock", 30),
        ("griewank", 30),
        ("rastrigin", 30),
    ]
    cols = [default, "jf_paper", "jf_constriction", "pyswarms_constriction", "evosax_default"]
    table = []
    for fn, dim in selected:
        r = next(r for r in rows if r["function"] == fn and r["dim"] == dim)
        cells = [f"{r['methods'][c]['error']['median']:.3g}" for c in cols]
        name = fn.capitalize()
        if fn == "sphere":
            name = "sphere"
        table.append([name, str(dim), f"{r['n_particles']} x {r['n_iterations']}", *cells])
    head = [
        "function",
        "d",
        "budget",
        "default",
        "paper",
        "constriction",
        "pyswarms (constr.)",
        "evosax",
    ]
    out["pso_functions.table"] = "\n\n" + _table(head, table) + "\n\n"

    def wall(prefix: str) -> str:
        w = [
            m["wall_s"]["median"]
            for r in rows
            for k, m in r["methods"].items()
            if k.startswith(prefix)
        ]
        return f"{_plain(min(w))}-{_plain(max(w))}"

    out["pso_functions.wall_jf"] = wall("jf_")
    out["pso_functions.wall_pyswarms"] = wall("pyswarms")
    out["pso_functions.wall_evosax"] = wall("evosax")
    return out


def _sensitivity_rows(root: Path, controller: str) -> list[tuple[str, float, str]]:
    """(parameter, elasticity, verdict) of docs/sweeps/sensitivity_<controller>.txt."""
    lines = (root / f"docs/sweeps/sensitivity_{controller}.txt").read_text().splitlines()[2:]
    rows = []
    for line in lines:
        cells = line.split(None, 6)
        rows.append((cells[0], float(cells[5]), cells[6]))
    return rows


_FRIENDLY = {
    "scenario.inertia_scale": "the inertia scale",
    "plant.tendon_stiffness": "the tendon stiffness",
    "plant.jbar": "the nominal inertia `jbar` the controller uses",
    "plant.com": "the centre of mass",
}


def _sensitivities(root: Path) -> dict[str, str]:
    """docs/sweeps.md: benchmarks/sweep_maps.py (docs/sweeps/sensitivity_*.txt)."""
    pid = _sensitivity_rows(root, "ndo_pid")
    nftsm = _sensitivity_rows(root, "ndo_nftsm")
    out = {"sens.n": str(len(nftsm))}
    agree = sum(v == "autodiff" for _, _, v in pid)
    out["sens.pid_agree"] = str(agree) if agree < len(pid) else f"all {agree}"
    finite = [r for r in nftsm if math.isfinite(r[1])]
    top = sorted(finite, key=lambda r: -abs(r[1]))[:4]
    parts = [f"{_FRIENDLY[name]} ({e:+.1f})" for name, e, _ in top]
    out["sens.nftsm_top"] = ", ".join(parts[:3]) + f" and {parts[3]}"
    return out


def _refine_rule(root: Path) -> dict[str, str]:
    """docs/tuning.md: benchmarks/refine_rule.py (refine_rule.json)."""
    d = _json(root, "docs/benchmarks/refine_rule.json")
    out: dict[str, str] = {}
    problems: dict[str, list[dict]] = {}
    for r in d["rows"]:
        problems.setdefault(r["problem"], []).append(r)
    rows = []
    for name, runs in problems.items():
        r0 = runs[0]
        what = (
            f"{r0['controller']} on {r0['plant']}, {r0['dim']} numbers, "
            f"PSO {r0['pso'][0]} x {r0['pso'][1]}"
        )
        skips = sum(r["rule_skips"] for r in runs)
        acc = sum(r["accepted"] for r in runs)
        change = ", ".join(f"{100 * r['heldout_change']:+.1f} %" for r in runs)
        rows.append([f"`{name}`", what, f"{skips}/{len(runs)}", f"{acc}/{len(runs)}", change])
    head = [
        "problem",
        "what",
        "rule skips",
        "refinement accepted",
        "held-out change, result vs PSO's finalist",
    ]
    out["refine_rule.table"] = "\n\n" + _table(head, rows) + "\n\n"
    s = d["summary"]
    out["refine_rule.accepted"] = f"{s['accepted']} of {s['runs']}"
    out["refine_rule.skips"] = f"{s['rule_skips']} of the {s['runs']}"
    out["refine_rule.skipped_but_accepted"] = str(s["skipped_but_accepted"])
    out["refine_rule.kept"] = str(s["kept_and_accepted"])
    out["refine_rule.saved"] = f"{s['refine_s_saved']:.0f} s of the {s['refine_s_total']:.0f} s"
    out["refine_rule.seeds"] = str(d["settings"]["seeds"])
    return out


def _search_boxes(root: Path) -> dict[str, str]:
    """docs/tuning.md: benchmarks/search_boxes.py (search_boxes.json)."""
    runs = _json(root, "docs/benchmarks/search_boxes.json")["runs"]

    def wide(ctrl: str, gain: str) -> tuple[float, float]:
        xs = [v["x"][gain] for k, v in runs.items() if k.startswith(f"{ctrl}/wide/")]
        return min(xs), max(xs)

    def ratios(ctrl: str) -> list[float]:
        pairs = [
            (v, runs[k.replace("/default/", "/wide/")])
            for k, v in runs.items()
            if k.startswith(f"{ctrl}/default/")
        ]
        return [a["holdout"] / b["holdout"] for a, b in pairs]

    def sci(x: float) -> str:
        e = math.floor(math.log10(x))
        return f"{x / 10**e:.3g}e{e}"

    out: dict[str, str] = {}
    lo, hi = wide("ndo_pid", "kp")
    out["boxes.pid_kp"] = f"{sci(lo)}-{sci(hi)}"
    for g in ("c", "k"):
        lo, hi = wide("ndo_erlsmc", g)
        out[f"boxes.erlsmc_{g}"] = f"{lo:.0f}-{hi:.0f}"
    lo, hi = wide("na_smc", "gamma1")
    out["boxes.nasmc_gamma1"] = f"about {_sig((lo + hi) / 2, 1)}"
    lo, hi = wide("na_smc", "eta")
    out["boxes.nasmc_eta"] = f"{lo:.0f}-{hi:.0f}"
    r = ratios("na_smc")
    out["boxes.nasmc_holdout"] = f"{min(r):.0f}-{max(r):.0f}x lower"
    lo, hi = wide("ndo_nftsm", "k1")
    out["boxes.nftsm_k1"] = f"{_thousands(lo)}-{_thousands(hi)}"
    out["boxes.nftsm_k1_max"] = _thousands(hi)
    r = [100 * (1 - 1 / x) for x in ratios("ndo_nftsm")]
    out["boxes.nftsm_holdout"] = f"{min(r):.0f}-{max(r):.0f} % lower"
    return out


def _run_line(rec: dict) -> str:
    """`2026-12-17, commit cf4c9dd, load 1.4, command ...` of one provenance record."""
    parts = [f"{rec['date']}, commit `{rec['commit']}`"]
    if rec.get("load") is not None:
        parts.append(f"load {rec['load']:.1f} at its start")
    if rec.get("command"):
        parts.append(f"`{rec['command']}`")
    return ", ".join(parts)


def _runs(root: Path) -> dict[str, str]:
    """`run.<folder>.<stem>`: where each data file came from (docs/benchmarks/provenance.json,
    written by docs/provenance.py), and `studies.data_files`, the table of all of them."""
    records = _json(root, "docs/benchmarks/provenance.json")
    out = {}
    for rel, rec in records.items():
        out["run." + rel.rsplit(".", 1)[0].replace("/", ".")] = _run_line(rec)
    tables = []
    for folder in dict.fromkeys(rel.split("/")[0] for rel in records):  # in the file's order
        rows = [
            [f"`{rel.split('/', 1)[1]}`", rec["date"] or "", f"`{rec['commit']}`", _cmd(rec)]
            for rel, rec in records.items()
            if rel.split("/")[0] == folder
        ]
        head = [f"`docs/{folder}/`", "committed", "commit", "written by"]
        tables.append(_table(head, rows))
    out["studies.data_files"] = "\n" + "\n\n".join(tables) + "\n"
    return out


def _cmd(rec: dict) -> str:
    return f"`{rec['command']}`" if rec.get("command") else "not recorded in the file"
