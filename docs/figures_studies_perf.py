"""The figures of the performance, identification and scaling studies (docs/studies/) that
docs/figures_performance.py does not give, from committed data (docs/benchmarks/*.json).

`_studies(root)` returns `{key: text}` for the `<!--n:key-->...<!--/n-->` marks
(docs/render_pages.py). Standard library only.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

_f = importlib.import_module("figures")
_json, _and, _table, _rate, _thousands, _sig = (
    _f._json,
    _f._and,
    _f._table,
    _f._rate,
    _f._thousands,
    _f._sig,
)


def _range(xs, digits: int = 1, unit: str = "") -> str:
    lo, hi = min(xs), max(xs)
    a, b = f"{lo:.{digits}f}", f"{hi:.{digits}f}"
    return f"{a}{unit}" if a == b else f"{a}-{b}{unit}"


def _e(x: float, digits: int = 1) -> str:
    """`x` in e-notation with `digits` decimals, no exponent's leading zero (`1e-5`, `3.5e-5`)."""
    return _f._e(x, digits + 1)


def _block(head: list[str], rows: list[list[str]]) -> str:
    return "\n\n" + _table(head, rows) + "\n\n"


def _studies(root: Path) -> dict[str, str]:
    """Every key of this module."""
    out: dict[str, str] = {}
    for part in (_machine, _xla_settings, _perf_misc, _scaling, _identification, _mujoco):
        out.update(part(root))
    out.update(_identify_then_tune(root))
    return out


def _machine(root: Path) -> dict[str, str]:
    m = _json(root, "docs/benchmarks/throughput.json")["machine"]
    v = m["versions"]
    soft = f"Python {v['python']}, jax {v['jax']}, NumPy {v['numpy']}"
    soft += f", Numba {v['numba']}" if "numba" in v else ""
    return {"perf.machine": f"`{m['cpu']}` (KVM guest), {m['cores']} cores; {soft}"}


_SETTING = {
    "off": "`off`: XLA's own settings",
    "fusion": "`fusion`",
    "fusion_threshold": "`fusion_threshold`",
    "defaults": "`defaults` (jaxfinger's)",
    "large_threshold": "`large_threshold`",
}


def _xla_settings(root: Path) -> dict[str, str]:
    """docs/studies/performance.md: benchmarks/xla_settings.py (xla_settings.json)."""
    x = _json(root, "docs/benchmarks/xla_settings.json")
    f32, f64 = x["float32"], x["float64"]
    out: dict[str, str] = {}
    loads = [ld[0] for d in (f32, f64) for r in d.values() for pair in r["loads"] for ld in pair]
    out["perf.xla_load"] = _range(loads)
    out["perf.xla_rounds"] = str(x["rounds"])
    cores = x["environment"]["cpu_count"]
    out["perf.xla_busy"] = (
        f"the load stayed above the {cores} cores throughout: the second device had no "
        "free core and single figures are disturbed, so read the ratios as rough."
        if min(loads) > cores
        else "the load stayed below the core count."
        if max(loads) < cores
        else "the load crossed the core count, so read single figures as rough."
    )
    sizes = [str(n) for n in x["sizes"]]
    head = ["setting", "devices", "one rollout", "its gradient (ms)"] + [
        f"swarm of {n}" for n in sizes
    ]
    rows = []
    for s, r in f32.items():
        rows.append(
            [_SETTING[s], str(r["devices"]), _rate(r["single"]["rollouts_per_s"])]
            + [f"{r['single_value_and_grad']['min_s'] * 1e3:.3g}"]
            + [_rate(r["swarm"][n]["rollouts_per_s"]) for n in sizes]
        )
    out["perf.xla_table"] = _block(head, rows)

    def speed(r):
        return [r["single"]["rollouts_per_s"], 1 / r["single_value_and_grad"]["min_s"]] + [
            r["swarm"][n]["rollouts_per_s"] for n in sizes
        ]

    rows = []
    for new, old, label in (
        ("fusion", "off", "multi-output fusion"),
        ("fusion_threshold", "fusion", "the small-loop threshold, on top"),
        ("defaults", "fusion_threshold", "one host device per core, on top"),
        ("defaults", "off", "all of jaxfinger's defaults"),
    ):
        a, b = speed(f32[new]), speed(f32[old])
        rows.append([label, f"`{old}`"] + [f"{p / q:.2f}x" for p, q in zip(a, b, strict=True)])
    head = ["added", "against", "one rollout", "its gradient"] + [f"swarm of {n}" for n in sizes]
    out["perf.xla_effects"] = _block(head, rows)
    out["perf.xla_gain_sets"] = str(x["gain_sets"])
    out["perf.xla_rounding_t"] = f"{x['rounding_t_s']:g}"
    out["perf.xla_round64_max"] = _sig(f64["defaults"]["costs_rel_to_off"]["max"], 2)
    out["perf.xla_round32_median"] = _sig(f32["defaults"]["costs_rel_to_off"]["median"], 2)
    out["perf.xla_round32_max"] = _sig(f32["defaults"]["costs_rel_to_off"]["max"], 2)
    out["perf.xla_threshold"] = _thousands(x["threshold_large"])
    out["perf.xla_finger3_t"] = f"{x['finger3_t_s']:g}"
    d64, l64 = f64["defaults"]["finger3"], f64["large_threshold"]["finger3"]
    rows = []
    for b, label in (("batch1", "`finger3`, one rollout"), ("batch4", "`finger3`, 4-seed batch")):
        a, c = d64[b]["min_s"], l64[b]["min_s"]
        rows.append([label, f"{a * 1e3:.3g} ms", f"{c * 1e3:.3g} ms", f"{a / c:.2f}x"])
    d32, l32 = f32["defaults"]["swarm"], f32["large_threshold"]["swarm"]
    swarm = []
    for n in sizes:
        a, c = d32[n]["rollouts_per_s"], l32[n]["rollouts_per_s"]
        swarm.append(c / a)
        rows.append([f"`finger`, swarm of {n}", f"{_rate(a)}/s", f"{_rate(c)}/s", f"{c / a:.2f}x"])
    head = ["workload", "defaults", "larger threshold", "larger over defaults (speed)"]
    out["perf.xla_threshold_table"] = _block(head, rows)
    f3 = [d64[b]["min_s"] / l64[b]["min_s"] for b in ("batch1", "batch4")]
    verdict = (
        f"The larger threshold made the `finger3` fitness {_range(f3, 2, 'x')} as fast and the "
        f"`finger` swarms {_range(swarm, 2, 'x')} as fast in this run (load "
        f"{out['perf.xla_load']})."
    )
    if min(swarm) < 0.95:
        verdict += " It slowed some `finger` swarms, so the default stays."
    else:
        idle = max(loads) < cores  # below the core count throughout
        verdict += (
            " No `finger` swarm was more than 5 % slower with it here"
            + (
                ", on a machine below its core count. The default is still unchanged: a new "
                "threshold changes every program's compiled loops, so the throughput, gradient "
                "and identification benchmarks and the byte comparisons of saved results have "
                "to be rerun with it first"
                if idle
                else "; the default is unchanged until a run on an idle machine confirms it"
            )
            + " (XLA takes the option once per process, not per program, so the threshold is "
            "one choice for every workload of a process)."
        )
    out["perf.xla_threshold_verdict"] = verdict
    h = _json(root, "docs/benchmarks/hlo_profile.json")
    cos = [
        h[k]["transcendentals_per_particle_step"]["cosine"] for k in ("default", "tuned_xla_flags")
    ]
    out["perf.hlo_cos"] = (
        f"{cos[0]} `cos` per particle-step under XLA's settings, {cos[1]} with the defaults "
        "(the RK4 stages' gravity)"
    )
    out["perf.hlo_kernels"] = str(h["tuned_xla_flags"]["n_kernels_per_step"])
    return out


def _perf_misc(root: Path) -> dict[str, str]:
    """docs/studies/performance.md: first calls, throughput goals, chain dynamics, PSO."""
    out: dict[str, str] = {}
    fc = _json(root, "docs/benchmarks/first_call.json")
    out["perf.first_call_runs"] = str(len(fc["first_calls"]["import"]["cold"]))
    out["perf.evaluate_devices"] = str(fc["batch_throughput"]["devices"])
    tp = _json(root, "docs/benchmarks/throughput.json")["results"]
    compiles = [r["compile_s"] for r in tp["jaxfinger"]["rows"]]
    out["perf.compile_met"] = "yes" if max(compiles) < 5 else "no"
    off = {r["n"]: r["rollouts_per_s"] for r in tp["jaxfinger_defaults_off"]["rows"]}
    ok = all(r["rollouts_per_s"] > off[r["n"]] for r in tp["jaxfinger"]["rows"])
    out["perf.no_regression_met"] = "yes" if ok else "no"
    mem = _json(root, "docs/benchmarks/gradient.json")["memory"]
    out["perf.grad_mem_t"] = f"{max(m['t_final_s'] for m in mem):g}"
    c = _json(root, "docs/benchmarks/chain_dynamics.json")["settings"]
    out["perf.chain_t"] = f"{c['t_final']:g}"
    out["perf.chain_repeats"] = str(c["repeats"])
    p = _json(root, "docs/benchmarks/pso.json")
    b, hp = p["budget"], p["hyperparameters"]
    out["perf.pso_budget"] = f"{b['n_particles']} particles x {b['n_iterations']} iterations"
    out["perf.pso_inertia"] = f"{hp['w'][0]:g} -> {hp['w'][1]:g}"
    out["perf.pso_c1"], out["perf.pso_c2"] = f"{hp['c1']:g}", f"{hp['c2']:g}"
    on, off = p["results"]["jaxfinger"]["runs"], p["results"]["jaxfinger_defaults_off"]["runs"]
    out["perf.pso_seeds"] = str(len(on))
    same = [a["best_position"] == b["best_position"] for a, b in zip(on, off, strict=True)]
    differ = [
        f"seed {a['seed']}: {a['final_cost_jaxfinger']:.6g} against {b['final_cost_jaxfinger']:.6g}"
        for a, b, s in zip(on, off, same, strict=True)
        if not s
    ]
    text = f"{sum(same)} of the {len(on)} seeds reach the same best position bit for bit"
    if differ:
        other = "the other takes" if len(differ) == 1 else "the others take"
        text += f"; {other} another float32 path (final cost " + _and(differ) + ")"
    rounding = sum(
        a["best_fitness"] != b["best_fitness"] for a, b, s in zip(on, off, same, strict=True) if s
    )
    out["perf.pso_paths"] = (
        f"{text}. Of the seeds with the same position, {rounding} report a best fitness that "
        "differs in the last bits (the same position, two compiled programs)."
    )
    return out


def _scaling(root: Path) -> dict[str, str]:
    """docs/studies/performance.md: benchmarks/scaling.py (scaling.json)."""
    sc = _json(root, "docs/benchmarks/scaling.json")
    rows, base = [], sc["rows"][0]["rollouts_per_s"]
    label = {
        "1x1": "1x1",
        "1x2": "1x2 (`--xla_force_host_platform_device_count=2`)",
        "2x1": "2x1 (`jax.distributed`, gloo)",
    }
    for r in sc["rows"]:
        rows.append(
            [
                label.get(r["layout"], r["layout"]),
                f"{r['processes']} x {r['devices_per_process']}",
                _thousands(r["rollouts_per_s"]),
                " / ".join(_thousands(x) for x in r["all_rollouts_per_s"]),
                f"{r['rollouts_per_s'] / base:.2f}x",
            ]
        )
    head = ["layout", "processes x devices", "rollouts/s (best round)", "each round", "vs 1 x 1"]
    out = {"perf.scaling_table": _block(head, rows)}
    out["perf.scaling_repeats"] = str(len(sc["rows"][0]["times_s"]))
    out["perf.scaling_rounds"] = str(len(sc["rows"][0]["all_rollouts_per_s"]))
    out["perf.scaling_load"] = ", ".join(f"{x:.1f}" for x in sc["load_average"])
    shas = {r["fitness_sha"] for r in sc["rows"]}
    out["perf.scaling_bits"] = (
        f"the same fitness bits in all {len(sc['rows'])} (sha256 prefix `{shas.pop()}`)"
        if sc["identical"] and len(shas) == 1
        else "the fitness bits differ between layouts"
    )
    first = {r["layout"]: r["first_call_s"] for r in sc["rows"]}
    out["perf.scaling_first_call"] = (
        f"{first['2x1']:.2f} s against {first['1x2']:.2f} s in one process (best round)"
    )
    return out


def _identification(root: Path) -> dict[str, str]:
    """docs/studies/identification.md: identification.json, identification_xla.json."""
    d = _json(root, "docs/benchmarks/identification.json")
    cov, sp = d["coverage"], d["speed"]
    out = {
        "ident.cov_plant": f"`{cov['plant']}`",
        "ident.cov_free": _and([f"`{k}`" for k in cov["free"]]),
        "ident.cov_t": f"{cov['t_final_s']:g}",
        "ident.cov_seeds": str(cov["seeds"]),
        "ident.coverage": f"{100 * cov['coverage_95']:.1f}",
        "ident.cov_max_z": f"{cov['max_abs_z']:.2f}",
        "ident.cov_iters": f"{cov['iterations_median']:g}",
    }
    ad, fd, ms, pso = sp["autodiff"], sp["finite_differences"], sp["multiple_shooting"], sp["pso"]
    prof = sp["profile"]
    out["ident.speed_n"] = str(sp["n_unknowns"])
    out["ident.speed_t"] = f"{sp['t_final_s']:g}"
    out["ident.speed_load"] = _range([sp["uptime_before"][0], sp["uptime_after"][0]])
    segments = prof["multiple"]["segments"]

    def it(r):
        return f"{r['iterations']}" + ("" if r["converged"] else ", not converged")

    rows = [
        [
            "LM, autodiff Jacobian (`jax.jacfwd`)",
            f"{ad['wall_s']:.1f} s",
            it(ad),
            _sig(ad["cost"], 3),
        ],
        ["LM, forward-difference Jacobian", f"{fd['wall_s']:.1f} s", it(fd), _sig(fd["cost"], 3)],
        [
            f"LM, multiple shooting ({segments} segments)",
            f"{ms['wall_s']:.1f} s",
            it(ms),
            _sig(ms["cost"], 3),
        ],
        [
            f"PSO, {pso['particles']} x {pso['iterations']} evaluations",
            f"{pso['run_s']:.1f} s",
            str(pso["iterations"]),
            _sig(pso["best_cost"], 3),
        ],
    ]
    head = ["fit", "wall after compilation", "iterations", "cost"]
    out["ident.speed_table"] = _block(head, rows)
    out["ident.ms_segment_length"] = str(ms["segment_length"])
    out["ident.pso_budget"] = f"{pso['particles']} particles, {pso['iterations']} iterations"
    single = prof["single"]
    out["ident.residual_s"] = f"{single['residual_s']:.3f}"
    out["ident.jacobian_s"] = f"{single['jacobian_s']:.2f}"
    out["ident.tangents"] = str(single["unknowns"])
    out["ident.jac_over_res"] = f"{single['jacobian_over_residual']:.0f}"
    out["ident.ad_iters"] = str(ad["iterations"])
    out["ident.fd_rollouts"] = str(single["unknowns"] + 1)
    out["ident.ad_over_fd"] = f"{1 / sp['fd_over_autodiff']:.1f}"
    out["ident.ms_jacobian_s"] = f"{prof['multiple']['jacobian_s']:.2f}"
    out["ident.ms_unknowns"] = str(prof["multiple"]["unknowns"])
    out["ident.ms_iters"] = str(ms["iterations"])
    out["ident.pso_wall"] = f"{pso['run_s']:.1f}"
    out["ident.pso_over_lm_wall"] = f"{pso['ratio_lower_bound']:.1f}"
    out["ident.pso_over_lm_cost"] = f"{pso['best_over_lm_cost']:.0f}"
    out["ident.ad_wall"] = f"{ad['wall_s']:.1f}"
    out["ident.goal_wall_met"] = "met" if ad["wall_s"] < 30 else "not met"
    out["ident.goal_fd_met"] = "met" if sp["fd_over_autodiff"] >= 3 else "not met"
    reached = pso["time_to_lm_cost_s"] is not None
    out["ident.goal_pso"] = (
        f"PSO reached it after {pso['time_to_lm_cost_s']:.1f} s"
        if reached
        else "not shown (PSO never reached it within its budget, so the ratio is only known "
        f"to exceed {pso['ratio_lower_bound']:.1f})"
    )
    x = _json(root, "docs/benchmarks/identification_xla.json")
    runs = x["runs"]
    loads = [r[k][0] for r in runs.values() for k in ("load_before", "load_after")]
    out["ident.xla_load"] = _range(loads, 0)
    big = re.search(r"threshold=(\d+)", runs["large_threshold"]["xla_flags"]).group(1)
    out["ident.xla_threshold"] = _thousands(int(big))
    out["ident.xla_jac"] = (
        f"{runs['defaults']['jacobian_s']:.2f} s and {runs['large_threshold']['jacobian_s']:.2f} s "
        f"({x['jacobian_speedup']:.1f}x faster)"
    )
    out["ident.xla_res"] = (
        f"{runs['defaults']['residual_s']:.3f} s and {runs['large_threshold']['residual_s']:.3f} s"
    )
    out["ident.xla_t"] = f"{x['t_final_s']:g}"
    return out


def _mujoco(root: Path) -> dict[str, str]:
    """docs/studies/identification.md: identify_mujoco.json."""
    d = _json(root, "docs/benchmarks/identify_mujoco.json")
    rows, worst = [], {}
    for plant, p in d["plants"].items():
        for c in p["cases"]:
            rows.append(
                [
                    f"`{plant}`",
                    f"{c['integrator']}, {_e(c['timestep_s'], 0)} s",
                    f"{_e(c['noise_free_max_q_difference_to_jaxfinger_rk4_rad'])} rad",
                    f"{c['max_abs_error_in_std']:.2f}",
                    f"{100 * c['max_relative_error']:.2f} %",
                    f"{_e(c['rms']['q'], 2)} rad",
                ]
            )
        worst[plant] = p["cases"]
    head = [
        "plant",
        "MuJoCo integrator, step",
        "noise-free q against jaxfinger's RK4 at that step",
        "largest error in standard errors",
        "largest relative error",
        "residual RMS q",
    ]
    out = {"ident.mj_table": _block(head, rows)}
    out["ident.mj_version"] = d["mujoco_version"]
    out["ident.mj_t"] = f"{d['t_final_s']:g}"
    noise = d["plants"]["finger"]["cases"][0]["noise"]
    out["ident.mj_noise"] = f"{noise:g}"
    out["ident.mj_factors"] = _and([f"`{k}` {v:g}x" for k, v in d["factors"].items()])
    out["ident.mj_substeps"] = _and([str(p["fit_substeps"]) for p in d["plants"].values()])
    rk4 = {pl: next(c for c in cs if c["integrator"] == "RK4") for pl, cs in worst.items()}
    first = {pl: [c for c in cs if c["integrator"] != "RK4"] for pl, cs in worst.items()}
    diff = max(r["noise_free_max_q_difference_to_jaxfinger_rk4_rad"] for r in rk4.values())
    out["ident.mj_rk4_diff"] = _e(diff, 0)
    out["ident.mj_rk4_step"] = _e(rk4["finger"]["timestep_s"], 0)
    out["ident.mj_rk4_z"] = _and(
        [f"`{pl}` within {r['max_abs_error_in_std']:.2f}" for pl, r in rk4.items()]
    )
    # the finger3 RK4 case's worst parameter
    name, j, z, rel, std = _worst(rk4["finger3"]["parameters"])
    out["ident.mj_rk4_worst"] = (
        f"`{name}[{j}]`, off by {100 * rel:+.1f} % with a standard error of {100 * std:.1f} %"
    )
    key = "noise_free_max_q_difference_to_jaxfinger_rk4_rad"
    moves = [c[key] for cs in first.values() for c in cs]
    out["ident.mj_first_step"] = _e(first["finger"][0]["timestep_s"], 0)
    out["ident.mj_first_move"] = _e(max(moves))
    out["ident.mj_first_share"] = f"{max(moves) / noise:.2f}"
    name, j, z, rel, _ = _worst(first["finger"][0]["parameters"])
    others = [
        abs(e)
        for k, v in first["finger"][0]["parameters"].items()
        for i, e in enumerate(v["error_in_std"])
        if (k, i) != (name, j)
    ]
    out["ident.mj_first_finger"] = (
        f"on `finger` the largest error is `{name}` at {100 * rel:+.1f} % ({z:+.1f} standard "
        f"errors; the other parameters within {max(others):.2f})"
    )
    f3 = max(c["max_abs_error_in_std"] for c in first["finger3"])
    out["ident.mj_first_finger3"] = f"{f3:.2f}"
    return out


def _worst(params: dict) -> tuple[str, int, float, float, float]:
    """The parameter entry with the largest error in standard errors:
    (name, joint, error in std, relative error, relative standard error)."""
    best = None
    for k, v in params.items():
        for i, e in enumerate(v["error_in_std"]):
            if best is None or abs(e) > abs(best[2]):
                rel_std = v["std"][i] / v["identified"][i]
                best = (k, i, e, v["relative_error"][i], rel_std)
    return best


def _identify_then_tune(root: Path) -> dict[str, str]:
    """docs/studies/identification.md: identify_then_tune.json."""
    d = _json(root, "docs/benchmarks/identify_then_tune.json")
    t, ident = d["tuning"], d["identification"]
    out = {
        "ident.itt_factors": _and([f"`{k}` {v:g}x" for k, v in d["factors"].items()]),
        "ident.itt_record": f"{d['record_s']:g}",
        "ident.itt_noise": f"{d['noise_rad']:g}",
        "ident.itt_budget": (
            f"{t['particles']} particles, {t['iterations']} iterations, "
            f"{t['t_final_s']:g} s horizon"
        ),
        "ident.itt_draws": str(t["draws"]),
        "ident.itt_train_seeds": str(t["noise_seeds"]),
        "ident.itt_holdout": str(t["holdout_seeds"]),
    }
    z = [abs(e) for p in ident["parameters"].values() for e in p["error_in_std"]]
    out["ident.itt_max_z"] = f"{max(z):.2f}"
    keys = t["swarm_keys"]
    labels = {
        "nominal": "the nominal preset",
        "identified": "the identified plant",
        "robust": f"{t['draws']} plants drawn from the covariance",
        "oracle": "the true finger (oracle)",
    }
    rows = []
    for arm, label in labels.items():
        cells = [label]
        for s in d["swarms"]:
            h = s[arm]["true_holdout"]
            cells.append(f"{h['mean']:.3e} +- {h['se']:.1e}")
        rows.append(cells)
    head = ["tuned on"] + [f"held-out cost on the true finger, swarm key {k}" for k in keys]
    out["ident.itt_table"] = _block(head, rows)
    ratio = [s["nominal"]["true_holdout"]["mean"] / s["identified"]["true_holdout"]["mean"]
             for s in d["swarms"]]  # fmt: skip
    out["ident.itt_ratio"] = _range(ratio, 1)
    out["ident.itt_paired"] = _and(
        [
            f"{s['identified']['minus_nominal']['mean']:.3g} +- "
            f"{s['identified']['minus_nominal']['se']:.2g}"
            for s in d["swarms"]
        ]
    )
    rel_std = [
        p["std"][i] / p["identified"][i]
        for p in ident["parameters"].values()
        for i in range(len(p["std"]))
    ]
    out["ident.itt_std"] = _range([100 * r for r in rel_std], 2, " %")
    robust = [
        100 * (s["robust"]["true_holdout"]["mean"] / s["identified"]["true_holdout"]["mean"] - 1)
        for s in d["swarms"]
    ]
    out["ident.itt_robust"] = _range(robust, 1, " %")
    same = all(s["identified"]["gains"] == s["oracle"]["gains"] for s in d["swarms"])
    out["ident.itt_same_gains"] = (
        "its PSO run follows the oracle's to the same gains in every swarm"
        if same
        else "its PSO run ends near the oracle's gains"
    )
    return out
