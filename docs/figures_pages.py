"""The guides' figures that the code computes or a committed run measured: docs/model.md,
docs/tendons.md and the study page docs/studies/tendons.md here; the runs of `jaxfinger
reproduce` (docs/reproduce.md, docs/paper_corrections.md, docs/studies/paper_results.md) in
docs/figures_results.py.

Sources: docs/benchmarks/page_facts.json (`benchmarks/page_facts.py`: modes, inertias, gravity,
substeps, tendon presets), docs/benchmarks/tendon_study.json (`benchmarks/tendon_study.py`),
the CSVs of `jaxfinger reproduce` in docs/results/ and docs/results_tendon/. Each function
returns `{key: text}` for docs/render_pages.py. Standard library only.
"""

from __future__ import annotations

import importlib
from pathlib import Path

_f = importlib.import_module("figures")
_sig, _json, _csv, _and, _e = _f._sig, _f._json, _f._csv, _f._and, _f._e


def _by(rows: list[dict], key: str) -> dict[str, dict]:
    return {r[key]: r for r in rows}


def _g(x: float, digits: int = 3) -> str:
    """`x` to `digits` significant figures, e-notation only below 1e-3 (`5.38e-4`, `0.107`)."""
    return _sig(x, digits, e_below=1e-3)


def _span(xs: list[float], fmt) -> str:
    """`lo-hi` of `xs` formatted by `fmt` (one value when they agree)."""
    lo, hi = fmt(min(xs)), fmt(max(xs))
    return lo if lo == hi else f"{lo}-{hi}"


def _cell(x: float, digits: int = 3) -> str:
    """A table cell: `0`, `5.38e-4`, `0.107`, `126`, `8.50e3`."""
    x = float(x)
    if x == 0:
        return "0"
    return _e(x, digits) if abs(x) >= 1e3 or abs(x) < 1e-3 else _g(x, digits)


def _list(xs: list[float], digits: int = 3) -> str:
    return ", ".join(_cell(x, digits) for x in xs)


def _pair(mode: dict) -> str:
    return f"{mode['re']:.1f} ± {mode['im']:.1f}j"


def _model(root: Path) -> dict[str, str]:
    """docs/model.md: benchmarks/page_facts.py (page_facts.json, part "joint")."""
    j = _json(root, "docs/benchmarks/page_facts.json")["facts"]["joint"]
    f, f3 = j["finger"], j["finger3"]
    names = ("finger", "finger3", "liu")
    out = {f"model.substeps_{k}": str(j[k]["substeps_rk4_1ms"]) for k in names}
    (p,) = f["modes"]["pairs"]
    out["model.finger_pair"] = _pair(p)
    out["model.finger_undamped_hz"] = f"{p['undamped_hz']:.1f}"
    out["model.finger_formula_hz"] = f"{f['formula_hz']:.1f}"
    out["model.finger_damped_hz"] = f"{p['damped_hz']:.1f}"
    out["model.finger_zeta"] = f"{p['damping_ratio']:.2f}"
    slow, fast = max(f["modes"]["real"]), min(f["modes"]["real"])
    out["model.finger_real"] = f"{fast:.1f} and the return-spring mode {slow:.1f}"
    out["model.finger_j"] = _sig(f["inertia_q0_diag"][0], 3)
    for i, m in enumerate(f3["modes"]["pairs"], 1):
        out[f"model.finger3_pair{i}"] = _pair(m)
        out[f"model.finger3_pair{i}_hz"] = (
            f"{m['undamped_hz']:.1f} Hz undamped, {m['damped_hz']:.1f} Hz damped, "
            f"ratio {m['damping_ratio']:.2f}"
        )
    out["model.finger3_fastest"] = _e(min(f3["modes"]["real"]), 3)
    out["model.finger3_fastest_abs"] = _e(-min(f3["modes"]["real"]), 2)
    out["model.finger_com_mm"] = f"{1e3 * f['com']:.1f}"
    out["model.jbar_finger"] = _sig(f["jbar"][0], 3)
    out["model.jbar_finger3"] = ", ".join(_sig(x, 3) for x in f3["jbar"])
    g0 = f["gravity_q0"][0]
    out["model.g0"] = f"{g0:.4f}"
    out["model.g0_share"] = f"{100 * g0 / f['torque_limit'][0]:.0f}"
    fall = f["fall_q"]
    out["model.fall_01"] = f"{fall['0.1'][0]:.3f}"
    out["model.fall_02"] = f"{fall['0.2'][0]:.3f}"
    mcp, pip, dip = f3["fall_q"]["0.2"]
    out["model.fall3_02"] = f"MCP {mcp:.3f}, PIP {pip:.3f}, DIP {dip:.3f}"
    out["model.fall_speed"] = f"{f['gravity_speed']:.2f}"
    out["model.pid_kp_over_jbar"] = _e(f["pid_kp_over_jbar"], 2)
    return out


def _tendon_facts(root: Path) -> dict[str, str]:
    """docs/tendons.md: page_facts.json (part "tendon")."""
    t = _json(root, "docs/benchmarks/page_facts.json")["facts"]["tendon"]
    a, b = t["finger_tendon"], t["finger3_tendon"]
    out = {}
    common, tendon = a["rest_modes"]["pairs"]
    out["tendons.mode_hz"] = f"{tendon['undamped_hz']:.1f}"
    out["tendons.common_mode_hz"] = f"{common['undamped_hz']:.1f}"
    out["tendons.null3"] = "(" + ", ".join(f"{x:.2g}" for x in b["null_vector"]) + ")"
    out["tendons.null1"] = "(" + ", ".join(f"{x:.2g}" for x in a["null_vector"]) + ")"
    out["tendons.tau_max1"] = _sig(a["torque_limit"][0], 3)
    out["tendons.tau_max3"] = ", ".join(_sig(x, 3) for x in b["torque_limit"])
    out["tendons.jbar1"] = _sig(a["jbar"][0], 3)
    out["tendons.jbar3"] = ", ".join(_sig(x, 3) for x in b["jbar"])
    out["tendons.ks1"] = _sig(a["stop_stiffness"][0], 3)
    out["tendons.ks3"] = ", ".join(_sig(x, 3) for x in b["stop_stiffness"])
    out["tendons.cs1"] = _sig(a["stop_damping"][0], 3)
    out["tendons.cs3"] = ", ".join(_sig(x, 3) for x in b["stop_damping"])
    out["tendons.pen1"] = f"{a['stop_penetration'][0]:.3f}"
    out["tendons.pen3"] = _span(b["stop_penetration"], lambda x: f"{x:.3f}")
    out["tendons.margin_ratio"] = f"{a['margin_over_penetration']:.0f}"
    out["tendons.rotor_damping"] = _sig(a["motor_damping"][0], 3)
    out["tendons.u_max"] = _sig(a["motor_torque_limit"][0], 2)
    out["tendons.substeps1"] = str(a["substeps_rk4_1ms"])
    out["tendons.substeps3"] = str(b["substeps_rk4_1ms"])
    out["tendons.substeps3_critical"] = str(b["substeps_critical_stop_damping"])
    out["tendons.substeps_grasp"] = str(a["substeps_grasp"])
    out["tendons.fastest3"] = _e(-min(b["rest_modes"]["real"]), 2)
    s = _json(root, "docs/benchmarks/tendon_study.json")["grasp"]["substep_check"]
    out["tendons.grasp_check"] = (
        f"{s['substeps'][0]} and {s['substeps'][1]} substeps agree to "
        f"{_e(s['max_q_diff'], 2)} rad and {1e3 * s['max_force_diff']:.0f} mN"
    )
    return out


_PLANT_LABEL = {
    "finger": "finger (flexible, paper)",
    "finger_tendon": "finger_tendon",
    "finger_tendon_no_stops": "finger_tendon, no stops",
    "finger_tendon_f_internal_f_min": "finger_tendon, `f_internal = f_min`",
    "finger3": "finger3 (flexible, paper)",
    "finger3_tendon": "finger3_tendon",
}
_SCENARIO_LABEL = {
    "gaussian_noise": "gaussian_noise (sin t)",
    "in_range": "in range",
    "step": "step -5 N m",
}


def _study_row(r: dict) -> list[str]:
    tendon = "limit_time" in r
    stops = tendon and "no_stops" not in r["plant"]
    lo, hi = r["q_range"]
    if not tendon:
        past = "(not modelled)" if r["scenario"] == "gaussian_noise" else ""
    elif stops:
        past = _list(r["limit_time"])
    else:
        past = f"({_list(r['limit_time'])} outside)" if not r["diverged"] else ""
    diverged = "no"
    if r["diverged"]:
        diverged = f"yes, {float(r['t_diverged']):.3g} s"
    return [
        _PLANT_LABEL[r["plant"]],
        _SCENARIO_LABEL[r["scenario"]],
        _cell(r["mse"]),
        _cell(r["chattering_index"]),
        _cell(r["peak_torque"]),
        f"[{lo:.3f}, {hi:.3f}]",
        past,
        _list(r["slack_time"]) if tendon else "",
        _list(r["infeasible_time"]) if tendon else "",
        _list(r["max_tension"]) if tendon else "",
        diverged,
    ]


def _tendon_study(root: Path) -> dict[str, str]:
    """docs/studies/tendons.md (and its summaries on docs/tendons.md, docs/model.md):
    benchmarks/tendon_study.py (tendon_study.json)."""
    d = _json(root, "docs/benchmarks/tendon_study.json")
    rows = {(r["plant"], r["scenario"]): r for r in d["rows"]}
    head = [
        "plant",
        "scenario",
        "MSE rad^2",
        "chattering N m",
        "peak tau N m",
        "q range rad",
        "past a stop s",
        "slack s",
        "infeasible s",
        "max tension N",
        "diverged",
    ]
    table = _readme_table(head, [_study_row(r) for r in d["rows"]])
    out = {"tstudy.table": "\n\n" + table + "\n\n"}
    out["tstudy.t_finger"] = f"{rows['finger', 'gaussian_noise']['t_final']:g}"
    out["tstudy.t_finger3"] = f"{rows['finger3', 'in_range']['t_final']:g}"
    gn, ir = rows["finger_tendon", "gaussian_noise"], rows["finger_tendon", "in_range"]
    flex_gn, flex_ir = rows["finger", "gaussian_noise"], rows["finger", "in_range"]
    nostop = rows["finger_tendon_no_stops", "gaussian_noise"]
    low = rows["finger_tendon_f_internal_f_min", "in_range"]
    out["tstudy.gn_limit_time"] = f"{gn['limit_time'][0]:.1f}"
    out["tstudy.gn_mse"] = _cell(gn["mse"])
    out["tstudy.gn_ratio"] = f"{gn['mse'] / flex_gn['mse']:.0f}"
    out["tstudy.gn_nostops_mse"] = _cell(nostop["mse"], 2)
    out["tstudy.gn_nostops_mse3"] = _cell(nostop["mse"])
    out["tstudy.gn_flex_mse"] = _cell(flex_gn["mse"])
    out["tstudy.gn_low"] = f"{gn['q_range'][0]:.3f}"
    out["tstudy.gn_peak"] = _cell(gn["peak_torque"])
    out["tstudy.gn_tension"] = f"{gn['max_tension'][1]:.0f}"
    out["tstudy.ir_mse"] = _cell(ir["mse"], 2)
    out["tstudy.ir_flex_mse"] = _cell(flex_ir["mse"], 2)
    out["tstudy.ir_mse3"] = _cell(ir["mse"])
    out["tstudy.ir_flex_mse3"] = _cell(flex_ir["mse"])
    out["tstudy.ir_chat"] = _cell(ir["chattering_index"])
    out["tstudy.ir_slack_ms"] = f"{1e3 * max(ir['slack_time']):.0f}"
    out["tstudy.ir_low_slack_ms"] = f"{1e3 * max(low['slack_time']):.0f}"
    step, step_ns = rows["finger_tendon", "step"], rows["finger_tendon_no_stops", "step"]
    flex_step = rows["finger", "step"]
    out["tstudy.step_q"] = f"{step['q_range'][1]:.3f}"
    out["tstudy.step_slack"] = f"{step['slack_time'][0]:.0f}"
    out["tstudy.step_ns_ms"] = f"{1e3 * float(step_ns['t_diverged']):.0f}"
    out["tstudy.step_flex_t"] = f"{float(flex_step['t_diverged']):.1f}"
    f3, f3t = rows["finger3", "in_range"], rows["finger3_tendon", "in_range"]
    out["tstudy.f3_infeasible"] = f"{f3t['infeasible_time'][0]:.2f}"
    out["tstudy.f3_ratio"] = f"{f3t['mse'] / f3['mse']:.0f}"
    g = d["grasp"]
    out["tstudy.grasp_setting"] = (
        f"{g['t_final']:g} s, {g['ndo_nftsm']['substeps']} substeps, window "
        f"{g['window_start']:g}-{g['t_final']:g} s, target force {g['target_force']:g} N"
    )
    names = (
        ("ndo_nftsm", "NDO-NFTSM (Table 1)"),
        ("ndo_nftsm_phi_0.01", "NDO-NFTSM, `phi = 0.01`"),
        ("ndo_pid", "NDO-PID (Table 1)"),
    )
    grows = []
    for key, label in names:
        r = g[key]
        tau = f"{r['final_tau']:.3g}"
        if abs(r["final_tau"]) >= r["torque_limit"] - 1e-9:
            tau += " (saturated)"
        grows.append(
            [
                label,
                f"{r['force_rmse']:.2f}",
                f"{r['peak_force']:.2f}",
                f"{1e3 * r['slip']:.2f}",
                f"{r['contact_fraction']:.2f}",
                tau,
                f"{r['final_q']:.3f}",
            ]
        )
    ghead = ["controller", "force RMSE N", "peak force N", "slip mm", "contact fraction"]
    ghead += ["final tau N m", "final q rad"]
    out["tstudy.grasp_table"] = "\n\n" + _readme_table(ghead, grows) + "\n\n"
    n, p = g["ndo_nftsm"], g["ndo_pid"]
    out["tstudy.grasp_force"] = f"{n['peak_force']:.2f}"
    out["tstudy.grasp_q"] = f"{n['final_q']:.3f}"
    out["tstudy.grasp_slip"] = f"{1e3 * n['slip']:.2f}"
    out["tstudy.grasp_pid_force"] = f"{p['peak_force']:.2f}"
    out["tstudy.wall_s"] = f"{d['wall_s']:.0f}"
    return out


def _readme_table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def _cli(root: Path) -> dict[str, str]:
    """docs/cli.md: benchmarks/first_call.py (first_call.json), benchmarks/scaling.py."""
    fc = _json(root, "docs/benchmarks/first_call.json")["first_calls"]
    imports = [r["import_jaxfinger_s"] for step in fc.values() for rs in step.values() for r in rs]
    out = {"cli.import_s": _span(imports, lambda x: f"{x:.2f}")}
    for kind in ("cold", "warm"):
        out[f"cli.cache_{kind}"] = _span(
            [r["process_s"] for r in fc["simulate"][kind]], lambda x: f"{x:.1f}"
        )
    load = _json(root, "docs/benchmarks/scaling.json")["load_average"]
    out["cli.scaling_load"] = f"{load[0]:.1f}"
    return out


def _axis(spec: str) -> str:
    """`NAME=log:1.0:1000.0:16` -> `1-1000`; `NAME=0.0005,...,0.01` (s) -> `0.5-10` (ms)."""
    name, values = spec.split("=")
    if values.startswith(("lin:", "log:")):
        lo, hi = (float(x) for x in values.split(":")[1:3])
    else:
        xs = [1e3 * float(x) for x in values.split(",")]  # config.dt, s -> ms
        lo, hi = min(xs), max(xs)
    return f"{lo:g}-{hi:g}"


def _sweep_study(root: Path) -> dict[str, str]:
    """docs/studies/sweeps.md: the settings and goals of docs/sweeps/maps.json and
    docs/benchmarks/sweep.json (their figures: docs/figures.py `_sweeps`)."""
    m = _json(root, "docs/sweeps/maps.json")
    maps = m["maps"]
    out = {"sstudy.t_final": f"{m['t_final']:g}", "sstudy.n": str(m["n"])}
    stiff, k = maps["stiffness_x_K"]["axes"]
    out["sstudy.axis_stiffness"] = _axis(stiff)
    out["sstudy.axis_k"] = _axis(k)
    out["sstudy.k_max"] = _axis(k).split("-")[1]
    out["sstudy.axis_gamma1"] = _axis(maps["stiffness_x_gamma1_na_smc"]["axes"][1])
    out["sstudy.axis_dt"] = _axis(maps["period_x_stiffness"]["axes"][0])
    inertia, noise = maps["inertia_x_noise"]["axes"]
    out["sstudy.axis_inertia"] = _axis(inertia)
    out["sstudy.axis_noise"] = _axis(noise)
    facts = _json(root, "docs/benchmarks/page_facts.json")["facts"]["joint"]
    out["sstudy.torque_limit"] = f"{facts['finger']['torque_limit'][0]:g}"
    s = _json(root, "docs/benchmarks/sweep.json")
    e, st, c = s["sweep_vs_engine"], s["stream"], s["compile_two_static_axes"]
    out["sstudy.devices"] = str(e["devices"])
    out["sstudy.goal_ratio"] = f"{e['goal_sweep_over_bare']:g}"
    out["sstudy.t_sweep"] = f"{e['t_final_s']:g}"
    out["sstudy.substeps"] = str(e["substeps"])
    out["sstudy.goal_map_s"] = f"{e['goal_map_after_compilation_s']:g}"
    met = e["map_100x100_K_x_noise_after_compilation_s"] <= e["goal_map_after_compilation_s"]
    out["sstudy.map_met"] = "yes" if met else "no"
    out["sstudy.stream_rollouts"] = f"{st['rollouts']:,}"
    out["sstudy.goal_rss"] = f"{st['goal_maxrss_mib']:,}"
    out["sstudy.stream_met"] = "yes" if st["met"] else "no"
    out["sstudy.goal_compile_s"] = f"{c['goal_s']:g}"
    out["sstudy.compile_met"] = "yes" if c["met"] else "no"
    out["sstudy.chunk"] = str(e["sweep_chunk_size"])
    return out


def numbers(root: Path) -> dict[str, str]:
    """Every figure of this module's pages (docs/render_pages.numbers() adds them)."""
    out: dict[str, str] = {}
    r = importlib.import_module("figures_results")
    parts = (_model, _tendon_facts, _tendon_study, _cli, _sweep_study)
    parts += (r.results_tendon, r.results, r.corrections)
    for part in parts:
        out.update(part(root))
    return out
