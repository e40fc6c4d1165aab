"""The performance study's figures from committed data (docs/benchmarks/*.json).

Each function returns `{key: text}` for the `<!--n:key-->...<!--/n-->` marks
(docs/render_pages.py). Standard library only.
"""

from __future__ import annotations

import importlib
from pathlib import Path

_f = importlib.import_module("figures")
_json, _load, _and, _table, _rate = _f._json, _f._load, _f._and, _f._table, _f._rate
_uptime_loads, _thousands, _sig = _f._uptime_loads, _f._thousands, _f._sig


def _first_calls(root: Path) -> dict[str, str]:
    """docs/studies/performance.md: benchmarks/first_call.py (first_call*.json)."""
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
    """docs/studies/performance.md: benchmarks/throughput.py (throughput.json)."""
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
    cc = tp["cross_check"]
    b64 = cc["float64"]["baselines"].values()
    b32 = [b for k, b in cc["float32"]["baselines"].items() if k != "python_loop"]
    out["throughput.cc64_max"] = _sig(max(b["max_rel"] for b in b64), 2)
    out["throughput.cc_particles"] = str(max(b["particles"] for b in b64))
    out["throughput.cc32_median"] = _sig(max(b["median_rel"] for b in b32), 1)
    out["throughput.cc32_max"] = _sig(max(b["max_rel"] for b in b32), 2)
    out["throughput.us_step_1"] = f"{1e6 / (rate['jaxfinger'][1] * steps):.2f}"
    out["throughput.us_step_numba_1"] = f"{1e6 / (rate['numba_parallel'][1] * steps):.2f}"
    return out


_LAW = _f.LAW_NAMES


def _gradients(root: Path) -> dict[str, str]:
    """docs/studies/performance.md: gradient.json, gradient_defaults_off.json,
    gradient_modes.json, throughput_float64.json."""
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
    """docs/studies/performance.md: chain_dynamics.json, pso.json, scaling.json."""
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
    out["scaling.rates"] = (  # docs/cli.md
        f"{rate['1x1']} rollouts/s in 1 process x 1 device, {rate['1x2']} in 1 x 2 and "
        f"{rate['2x1']} in 2 x 1"
    )
    return out
