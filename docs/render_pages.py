"""Fill the measured figures of the guides (docs/*.md) from committed data.

    python docs/render_pages.py          # rewrite the marked figures in docs/*.md
    python docs/render_pages.py --check  # exit 1 where a page and its data disagree

A figure in a guide is written `<!--n:key-->2.21<!--/n-->` (units outside the marks): the
comment pair is invisible on the site, and this script replaces what lies between with entry
`key` of `numbers()`, read from a JSON or CSV file a script wrote (`docs/benchmarks/*.json` from
`benchmarks/`, `docs/sweeps/*` from `benchmarks/sweep_maps*.py`). An unknown key, or a number
that no page uses, is an error. README.md has its own template (docs/render_readme.py), whose
formatting helpers this script shares. Standard library only.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_MARK = re.compile(r"<!--n:([a-z0-9_.]+)-->(.*?)<!--/n-->", re.S)

_spec = importlib.util.spec_from_file_location(
    "render_readme", Path(__file__).with_name("render_readme.py")
)
_readme = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_readme)
_sig, _thousands = _readme._sig, _readme._thousands


def _json(root: Path, rel: str) -> dict:
    return json.loads((root / rel).read_text(encoding="utf-8"))


def _load(uptime: str) -> str:
    """`uptime`'s 1-minute load average (`... load average: 1.68, 2.41, 3.13` -> `1.7`)."""
    return f"{float(uptime.split('load average:')[1].split(',')[0]):.1f}"


def _and(items: list[str]) -> str:
    """`["1", "2", "3"]` -> `1, 2 and 3`."""
    return ", ".join(items[:-1]) + f" and {items[-1]}" if len(items) > 1 else items[0]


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
    per = f["period"]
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


def _first_calls(root: Path) -> dict[str, str]:
    """docs/performance.md: benchmarks/first_call.py (first_call*.json)."""
    out: dict[str, str] = {}
    fc = _json(root, "docs/benchmarks/first_call.json")
    out["first_call.load_start"] = _uptime_loads(fc["uptime_before"])
    out["first_call.load_end"] = _uptime_loads(fc["uptime_after"])
    s = fc["summary"]
    steps = [
        ("`import jaxfinger`", "import", 3),
        ("`import jax` (first use, after it)", "import_jax", 2),
        ("first 6-s `jf.simulate`", "simulate", 2),
        ("first `jax.value_and_grad` of the 6-s cost", "value_and_grad", 2),
        ("default `jf.tune`: first progress line", "tune_first_progress", 2),
        ("default `jf.tune`: to its end", "tune", 2),
        ("10 x 10 `jf.sweep` (6 s)", "sweep", 2),
    ]
    rows = [[label, f"{s[k]['cold']:.{d}f}", f"{s[k]['warm']:.{d}f}"] for label, k, d in steps]
    head = ["step (fresh process, float32)", "cold: empty cache (s)", "warm: second process (s)"]
    out["first_call.table"] = "\n\n" + _table(head, rows) + "\n\n"
    imports = [
        r["import_jax_s"]
        for step in fc["first_calls"].values()
        for runs in step.values()
        for r in runs
    ]
    out["first_call.import_jax_range"] = f"{min(imports):.0f}-{max(imports):.0f}"
    out["first_call.warm_simulate"] = f"{s['simulate']['warm']:.2f}"
    out["first_call.warm_simulate_met"] = (
        "met" if s["goals"]["warm_simulate_below_1s"] else "not met"
    )
    out["first_call.warm_progress"] = f"{s['tune_first_progress']['warm']:.2f}"
    met = s["goals"]["warm_tune_first_progress_below_2s"]
    out["first_call.warm_progress_met"] = "met" if met else "not met"
    out["first_call.warm_progress_s"] = f"{s['tune_first_progress']['warm']:.0f}"

    head = [
        "particles",
        "`jf.evaluate`",
        "`jax.jit(jax.vmap(cost))`",
        "numba_parallel",
        "evaluate / jit(vmap)",
        "evaluate / Numba",
        "CPU ratio",
    ]
    for name, data in (
        ("loaded", fc),
        ("quiet", _json(root, "docs/benchmarks/first_call_throughput.json")),
    ):
        rows = []
        for n, r in data["batch_throughput"]["sizes"].items():
            e, j, nb = r["evaluate"], r["jit_vmap_one_device"], r["numba_parallel"]
            rows.append(
                [
                    n,
                    _rate(e["rollouts_per_s"]),
                    _rate(j["rollouts_per_s"]),
                    _rate(nb["rollouts_per_s"]),
                    f"{r['evaluate_over_jit_vmap']:.2f}x",
                    f"{r['evaluate_over_numba']:.2f}x",
                    f"{e['cpu_median_s'] / j['cpu_median_s']:.2f}",
                ]
            )
            tag = f"evaluate.{name}_{n}"
            out[f"{tag}_over_jit"] = f"{r['evaluate_over_jit_vmap']:.2f}"
            out[f"{tag}_over_numba"] = f"{r['evaluate_over_numba']:.2f}"
            out[f"{tag}_cpu"] = f"{e['cpu_median_s'] / j['cpu_median_s']:.2f}"
        out[f"evaluate.{name}_table"] = "\n\n" + _table(head, rows) + "\n\n"
        loads = [float(_load(data[k])) for k in ("uptime_before", "uptime_mid", "uptime_after")]
        out[f"evaluate.{name}_load"] = f"{min(loads):.1f}-{max(loads):.1f}"
    for key in (
        "quiet_20_over_jit",
        "quiet_20_over_numba",
        "quiet_20_cpu",
        "loaded_20_over_jit",
        "loaded_20_over_numba",
        "loaded_4096_over_jit",
        "loaded_4096_over_numba",
        "loaded_4096_cpu",
        "loaded_20_cpu",
    ):
        out.pop(f"evaluate.{key}")
    return out


def _throughput(root: Path) -> dict[str, str]:
    """docs/performance.md: benchmarks/throughput.py (throughput.json)."""
    out: dict[str, str] = {}
    tp = _json(root, "docs/benchmarks/throughput.json")
    res = tp["results"]
    out["throughput.load"] = f"{tp['machine']['load_average_at_start'][0]:.1f}"
    names = [
        "jaxfinger",
        "jaxfinger_defaults_off",
        "numba_parallel",
        "numpy_vectorised",
        "python_loop",
    ]
    sizes = [r["n"] for r in res["jaxfinger"]["rows"]]
    rate = {k: {r["n"]: r["rollouts_per_s"] for r in res[k]["rows"]} for k in names}
    rows = []
    for i, n in enumerate(sizes):
        cells = [str(n)]
        for k in names:
            r = res[k]["rows"][i]
            cells.append(_rate(r["rollouts_per_s"]) + ("*" if r.get("extrapolated") else ""))
        rows.append(cells)
    head = [
        "particles",
        "jaxfinger",
        "defaults off",
        "numba_parallel",
        "numpy_vectorised",
        "python_loop",
    ]
    out["throughput.table"] = "\n\n" + _table(head, rows) + "\n\n"
    ratio_rows = []
    for k, label in (
        ("jaxfinger_defaults_off", "defaults off"),
        ("numba_parallel", "numba_parallel"),
        ("numpy_vectorised", "numpy_vectorised"),
        ("python_loop", "python_loop"),
    ):
        ratio_rows.append(
            [f"jaxfinger / {label}"] + [f"{rate['jaxfinger'][n] / rate[k][n]:.3g}x" for n in sizes]
        )
    out["throughput.ratios"] = (
        "\n\n" + _table(["ratio (same run)"] + [str(n) for n in sizes], ratio_rows) + "\n\n"
    )
    jf_compile = [r["compile_s"] for r in res["jaxfinger"]["rows"]]
    off_compile = [r["compile_s"] for r in res["jaxfinger_defaults_off"]["rows"]]
    out["throughput.compile"] = f"{min(jf_compile):.2f}-{max(jf_compile):.2f}"
    out["throughput.compile_off"] = f"{min(off_compile):.2f}-{max(off_compile):.2f}"
    out["throughput.compile_short"] = f"{min(jf_compile):.1f}-{max(jf_compile):.1f}"
    out["throughput.numba_compile"] = f"{res['numba_parallel']['compile_s']:.1f}"
    steps = tp["workload"]["n_steps"] * tp["workload"]["substeps"]
    big = rate["jaxfinger"][4096]
    out["throughput.r4096"] = _thousands(big)
    out["throughput.msteps_4096"] = f"{big * steps / 1e6:.1f}"
    out["throughput.msteps_4096_short"] = f"{big * steps / 1e6:.0f}"
    out["throughput.goal_share"] = f"{100 * big / 20000:.0f}"
    out["throughput.ns_per_step"] = f"{tp['machine']['cores'] / (big * steps) * 1e9:.0f}"
    r = {
        k: rate["jaxfinger"][n] / rate[k][n]
        for k in names[1:]
        for n in (1, 20, 4096)
        for k, n in [(k, n)]
    }
    ratio = {(k, n): rate["jaxfinger"][n] / rate[k][n] for k in names[1:] for n in sizes}
    out["throughput.numba_4096"] = f"{ratio[('numba_parallel', 4096)]:.2f}"
    out["throughput.numpy_4096"] = f"{ratio[('numpy_vectorised', 4096)]:.2f}"
    out["throughput.numba_20"] = f"{ratio[('numba_parallel', 20)]:.2f}"
    out["throughput.numba_1"] = f"{ratio[('numba_parallel', 1)]:.2f}"
    off = [ratio[("jaxfinger_defaults_off", n)] for n in sizes]
    out["throughput.off_range"] = f"{min(off):.2f}x-{max(off):.2f}x"
    out["throughput.met_numba_4096"] = "yes" if ratio[("numba_parallel", 4096)] >= 5 else "no"
    out["throughput.met_numpy_4096"] = "yes" if ratio[("numpy_vectorised", 4096)] >= 9 else "no"
    out["throughput.met_numba_20"] = "yes" if ratio[("numba_parallel", 20)] >= 1 else "no"
    out["throughput.us_step_1"] = f"{1e6 / (rate['jaxfinger'][1] * steps):.2f}"
    out["throughput.us_step_numba_1"] = f"{1e6 / (rate['numba_parallel'][1] * steps):.2f}"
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


_LAW = {
    "ndo_nftsm": "NDO-NFTSM",
    "ndo_pid": "NDO-PID",
    "ndo_erlsmc": "NDO-ERLSMC",
    "na_smc": "NA-SMC",
}


def _gradients(root: Path) -> dict[str, str]:
    """docs/performance.md: gradient.json, gradient_defaults_off.json, gradient_modes.json,
    throughput_float64.json."""
    out: dict[str, str] = {}
    rows = []
    for xla, name in (("defaults", "gradient"), ("off", "gradient_defaults_off")):
        timing = _json(root, f"docs/benchmarks/{name}.json")["timing"]
        for case, label in (("single", "1 rollout"), ("swarm64", "vmap, 64")):
            for ckpt in ("True", "False"):
                r = timing[f"checkpoint={ckpt}"][case]
                ms = {
                    k: r[k]["median_s"] * 1e3
                    for k in ("forward", "value_and_grad", "value_and_grad_forward")
                }
                rows.append(
                    [
                        xla,
                        "on" if ckpt == "True" else "off",
                        label,
                        f"{ms['forward']:.3g}",
                        f"{ms['value_and_grad']:.3g}",
                        f"{r['ratio_median']:.2g}",
                        f"{ms['value_and_grad_forward']:.3g}",
                        f"{r['ratio_forward_mode_median']:.2g}",
                    ]
                )
                if xla == "defaults" and ckpt == "True":
                    out[f"gradient.{case}_reverse_ratio"] = f"{r['ratio_median']:.2g}"
                    out[f"gradient.{case}_forward_ratio"] = f"{r['ratio_forward_mode_median']:.2g}"
    head = [
        "XLA",
        "checkpoint",
        "case",
        "forward (ms)",
        "reverse (ms)",
        "ratio",
        "forward mode (ms)",
        "ratio",
    ]
    out["gradient.table"] = "\n\n" + _table(head, rows) + "\n\n"
    last, above = float(rows[-1][3]), float(rows[-2][3])
    out["gradient.last_forward"] = rows[-1][3]
    out["gradient.last_over_above"] = f"{last / above:.1f}"
    mem = {
        (m["t_final_s"], m["program"], m["checkpoint"]): m
        for m in _json(root, "docs/benchmarks/gradient.json")["memory"]
    }
    for key, prog, ck in (
        ("forward", "forward", True),
        ("forward_mode", "value_and_grad_forward", True),
        ("reverse_ckpt", "value_and_grad", True),
        ("reverse", "value_and_grad", False),
    ):
        m = mem[(30.0, prog, ck)]
        out[f"gradient.mem30_{key}"] = f"{m['temp_bytes'] / 2**20:.2f}"
        out[f"gradient.mem30_{key}_per_step"] = f"{m['temp_bytes_per_step']:.0f}"

    gm = _json(root, "docs/benchmarks/gradient_modes.json")
    rows, right, miss = [], 0, 0.0
    for r in gm["rows"]:
        label = f"{r['plant']}, {_LAW[r['controller']]}" + (" per joint" if r["k"] > 3 else "")
        f = r["forward_pass_s"]
        rows.append(
            [
                label,
                str(r["k"]),
                str(r["batch"]),
                f"{f * 1e3:.1f}",
                f"{r['forward_mode_s'] / f:.2g}x",
                f"{r['reverse_mode_s'] / f:.2g}x",
                f"{r['forward_over_reverse']:.2f}",
            ]
        )
        ok = (r["lanes"] <= 24) == (r["forward_over_reverse"] < 1)
        right += ok
        miss = miss if ok else max(miss, abs(r["forward_over_reverse"] - 1))
    head = [
        "plant, controller",
        "k",
        "B",
        "forward pass (ms)",
        "forward mode",
        "reverse mode",
        "forward / reverse",
    ]
    out["gradient_modes.table"] = "\n\n" + _table(head, rows) + "\n\n"
    out["gradient_modes.right"] = f"{right} of the {len(rows)}"
    out["gradient_modes.miss"] = f"{100 * miss:.0f}"
    loads = [r["load"] for r in gm["rows"]]
    out["gradient_modes.load"] = f"{min(loads):.1f}-{max(loads):.1f}"

    f64 = {
        r["n"]: r["rollouts_per_s"]
        for r in _json(root, "docs/benchmarks/throughput_float64.json")["results"]["jaxfinger"][
            "rows"
        ]
    }
    f32 = {
        r["n"]: r["rollouts_per_s"]
        for r in _json(root, "docs/benchmarks/throughput.json")["results"]["jaxfinger"]["rows"]
    }
    sizes = sorted(f64)
    out["float64.rates"] = _and([_thousands(f64[n]) for n in sizes])
    out["float64.rates32"] = _and([_thousands(f32[n]) for n in sizes])
    ratio = {n: f32[n] / f64[n] for n in sizes}
    out["float64.ratio_1"] = f"{ratio[1]:.2f}"
    out["float64.ratio_1_met"] = "met" if ratio[1] <= 2 else "not met"
    out["float64.ratio_20"] = f"{ratio[20]:.1f}"
    big = [ratio[n] for n in sizes if n > 20]
    out["float64.ratio_big"] = f"{min(big):.1f}-{max(big):.1f}"
    return out


def _chain_pso_scaling(root: Path) -> dict[str, str]:
    """docs/performance.md: chain_dynamics.json, pso.json, scaling.json."""
    out: dict[str, str] = {}
    c = _json(root, "docs/benchmarks/chain_dynamics.json")
    rows = []
    for key, label in (("batch1", "1 rollout"), ("batch4", "4-seed robust batch")):
        r = c["summary"][key]
        rows.append(
            [label, f"{r['base_s'] * 1e3:.1f}", f"{r['this_s'] * 1e3:.1f}", f"{r['speedup']:.1f}x"]
        )
    out["chain.batch4_ms"] = rows[1][2]
    out["chain.table"] = "\n\n" + _table(["", "before (ms)", "after (ms)", "speed-up"], rows)
    out["chain.table"] += "\n\n"
    loads = [r["load"] for side in c["runs"].values() for r in side]
    out["chain.load"] = f"{min(loads):.1f}-{max(loads):.1f}"

    p = _json(root, "docs/benchmarks/pso.json")
    s, big, big_off = p["summary"], p["large"], p["large_defaults_off"]
    on, off = s["jaxfinger"], s["jaxfinger_defaults_off"]
    rows = [
        [
            "default process (2 host devices)",
            f"{on['median_final_cost']:.6g}",
            f"{on['best_final_cost']:.6g} / {on['worst_final_cost']:.6g}",
            f"run {on['median_run_s']:.3g}, compile {on['compile_s_first']:.1f}",
        ],
        [
            "`JAXFINGER_XLA_DEFAULTS=0`",
            f"{off['median_final_cost']:.6g}",
            f"{off['best_final_cost']:.6g} / {off['worst_final_cost']:.6g}",
            f"run {off['median_run_s']:.3g}, compile {off['compile_s_first']:.1f}",
        ],
    ]
    for r, label in ((big, "default"), (big_off, "defaults off")):
        rows.append(
            [
                f"large run, 4096 x 100, {label}",
                f"best {r['best_fitness']:.6g}",
                "",
                f"run {r['run_s']:.1f} ({_thousands(r['rollouts_per_s'])} rollouts/s), "
                f"compile {r['compile_s']:.1f}",
            ]
        )
    head = ["run", "median final cost", "best / worst", "time (s, median)"]
    out["pso.table"] = "\n\n" + _table(head, rows) + "\n\n"
    out["pso.speedup"] = f"{off['median_run_s'] / on['median_run_s']:.1f}"
    out["pso.met"] = "met" if on["median_run_s"] < 1 else "not met"
    out["pso.large_speedup"] = f"{big['rollouts_per_s'] / big_off['rollouts_per_s']:.1f}"

    sc = _json(root, "docs/benchmarks/scaling.json")
    rate = {r["layout"]: _thousands(r["rollouts_per_s"]) for r in sc["rows"]}
    out["scaling.particles"] = str(sc["rows"][0]["particles"])
    out["scaling.rates"] = (
        f"{rate['1x1']} rollouts/s in 1 process x 1 device, {rate['1x2']} in 1 x 2 and "
        f"{rate['2x1']} in 2 x 1"
    )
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


def numbers(root: Path = ROOT) -> dict[str, str]:
    """Every marked figure of the guides, formatted, keyed by its name."""
    return {
        **_sweeps(root),
        **_sensitivities(root),
        **_first_calls(root),
        **_throughput(root),
        **_pso_functions(root),
        **_gradients(root),
        **_chain_pso_scaling(root),
        **_refine_rule(root),
        **_search_boxes(root),
    }


def pages(root: Path = ROOT) -> list[Path]:
    return sorted((root / "docs").glob("*.md"))


def render_page(text: str, values: dict[str, str], name: str = "page") -> str:
    """`text` with every `<!--n:key-->...<!--/n-->` filled from `values`."""
    unknown = sorted({key for key, _ in _MARK.findall(text)} - values.keys())
    if unknown:
        raise KeyError(f"{name} marks figures with no data: {unknown}")
    return _MARK.sub(lambda m: f"<!--n:{m.group(1)}-->{values[m.group(1)]}<!--/n-->", text)


def render(root: Path = ROOT) -> dict[Path, str]:
    """Every guide as the data give it now; a key of `numbers()` that no page uses is an error."""
    values = numbers(root)
    out, used = {}, set()
    for path in pages(root):
        text = path.read_text(encoding="utf-8")
        used |= {m[0] for m in _MARK.findall(text)}
        out[path] = render_page(text, values, path.name)
    unused = sorted(values.keys() - used)
    if unused:
        raise KeyError(f"numbers() has figures that no page marks: {unused}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    stale = []
    for path, text in render().items():
        if path.read_text(encoding="utf-8") != text:
            stale.append(path.name)
            if not args.check:
                path.write_text(text, encoding="utf-8")
    if args.check and stale:
        print(f"stale figures in {stale}: run python docs/render_pages.py", file=sys.stderr)
        return 1
    print(("stale: " if args.check else "rewrote: ") + (", ".join(stale) or "none"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
