"""Figures of the committed runs of `jaxfinger reproduce` (docs/results/, docs/results_tendon/:
their CSVs, provenance.json and tables.md): docs/reproduce.md, docs/paper_corrections.md,
docs/model.md and the study pages docs/studies/paper_results.md, docs/studies/tendons.md.
Called from docs/figures_pages.numbers(). Standard library only.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

_p = importlib.import_module("figures_pages")
_readme = importlib.import_module("render_readme")
_json, _csv, _by, _cell, _e, _span, _and = (
    _p._json,
    _p._csv,
    _p._by,
    _p._cell,
    _p._e,
    _p._span,
    _p._and,
)
_readme_table = _p._readme_table


_CONTROLLERS = ("NDO-NFTSM", "NDO-ERLSMC", "NA-SMC", "NDO-PID")


def _pm(mean: str, std: str) -> str:
    m, s = float(mean), float(std)
    return f"{_cell(m)} ± {_cell(s, 2)}"


def _paired(root: Path, folder: str) -> tuple[str, str, str]:
    """(runner-up, best, `diff [lo, hi]`) of the equal-effort observation in `tables.md`."""
    text = (root / folder / "tables.md").read_text(encoding="utf-8")
    m = re.search(r"(\S+) minus (\S+), paired [^:]*: (\S+) \[(\S+), (\S+)\] rad\^2", text)
    a, b, d, lo, hi = m.groups()
    return a, b, f"{_e(float(d), 2)} [{_e(float(lo), 2)}, {_e(float(hi), 2)}]"


def _run_settings(root: Path, folder: str) -> dict:
    return _json(root, f"{folder}/provenance.json")["parameters"]["settings"]


def results_tendon(root: Path) -> dict[str, str]:
    """docs/model.md, docs/studies/tendons.md: `jaxfinger reproduce --plant finger_tendon`
    (docs/results_tendon/*.csv, provenance.json, tables.md) against docs/results/."""
    folder = "docs/results_tendon"
    s = _run_settings(root, folder)
    v = _json(root, f"{folder}/provenance.json")["verdicts"]
    v0 = _json(root, "docs/results/provenance.json")["verdicts"]
    out = {"rt.setting": f"{s['t_final']:g} s, {s['n_seeds']} seeds"}
    out["rt.t_final"] = f"{s['t_final']:g}"
    out["rt.holds"] = _and([c for c, x in v.items() if x == "holds"])
    out["rt.fails"] = _and([c for c, x in v.items() if x != "holds" and v0[c] == "holds"])
    tr = _by(_csv(root, f"{folder}/table_transient.csv"), "controller")
    out["rt.settling"] = f"{float(tr['NDO-NFTSM']['settling_time_noise_free_s']):.2f}"
    dist = _csv(root, f"{folder}/table_disturbances.csv")
    out["rt.rms_e"] = f"{float(dist[0]['rms_error_rad']):.2f}"
    tt = _csv(root, f"{folder}/table_tendons.csv")
    noisy = [r for r in tt if "Gaussian" in r["scenario"]]
    out["rt.limit_time"] = _span([float(r["limit_time_s"]) for r in noisy], lambda x: f"{x:.1f}")
    out["rt.slack"] = _span([float(r["slack_time_s"]) for r in noisy], lambda x: f"{x:.2f}")
    cut = max(float(r["infeasible_time_s"]) for r in tt)
    out["rt.cut"] = "no command cut" if cut == 0 else f"commands cut for up to {cut:.2g} s"
    out["rt.cut_sentence"] = (
        "no torque command was ever cut by the distribution"
        if cut == 0
        else f"the distribution cut commands for up to {cut:.2g} s"
    )
    steady = [r for r in tt if r["scenario"].startswith("Gaussian")]
    start = [r for r in tt if r["scenario"].startswith("initial error")]
    literal = next(r for r in tt if "unscaled" in r["scenario"])
    out["rt.tension_steady"] = f"{max(float(r['peak_tension_N']) for r in steady):.0f}"
    peaks = [float(r["peak_tension_N"]) for r in start]
    out["rt.tension_start"] = _span(peaks, lambda x: f"{x:.0f}")
    out["rt.tension_literal"] = f"{float(literal['peak_tension_N']):.0f}"
    ee = _by(_csv(root, f"{folder}/table_equal_effort.csv"), "controller")
    lo = min(float(r["heldout_mse_ci_low"]) for r in ee.values())
    hi = max(float(r["heldout_mse_ci_high"]) for r in ee.values())
    mean = [float(r["heldout_mse_mean"]) for r in ee.values()]
    out["rt.ee_mse"] = f"{_cell(sum(mean) / len(mean))} [{_cell(lo)}, {_cell(hi)}]"
    t1 = [float(r["table1_heldout_mse_mean"]) for r in ee.values()]
    out["rt.ee_table1"] = _span(t1, lambda x: _cell(x, 2))
    ranking = _json(root, f"{folder}/provenance.json")["parameters"]["equal_effort"]
    order = ranking["ranking_heldout_mse"]
    runner, best, diff = _paired(root, folder)
    out["rt.ee_order"] = f"{order[0]} first, ahead of {order[1]}"
    out["rt.ee_paired"] = diff.split(" [")[0]
    # the claims table, finger against finger_tendon
    base = "docs/results"
    tr0 = _by(_csv(root, f"{base}/table_transient.csv"), "controller")
    t3 = {f: _by(_csv(root, f"{f}/table3_controllers.csv"), "controller") for f in (base, folder)}
    t2 = {f: _csv(root, f"{f}/table2_inertia.csv") for f in (base, folder)}
    di = {f: _csv(root, f"{f}/table_disturbances.csv") for f in (base, folder)}
    tr_ = {base: tr0, folder: tr}

    def ratio(f: str) -> str:
        m = [float(r["mse_mean"]) for r in t2[f]]
        return f"{max(m) / min(m):.2f}"

    def others(f: str) -> str:
        m = [float(t3[f][c]["mse_mean"]) for c in _CONTROLLERS[1:]]
        return f"{_cell(float(t3[f]['NDO-NFTSM']['mse_mean']))} vs {_span(m, _cell)}"

    def figure(claim: str, f: str) -> str:
        if claim == "1":
            return f"{float(tr_[f]['NDO-NFTSM']['settling_time_noise_free_s']):.3g} s"
        if claim == "2":
            return f"MSE {others(f)}"
        if claim == "3":
            return f"max/min MSE {ratio(f)}"
        if claim in ("4a", "4b", "4c"):
            row = {"4a": 0, "4b": 2, "4c": 3}[claim]
            return f"rms e {_cell(float(di[f][row]['rms_error_rad']), 2)} rad"
        if claim == "4a'":
            r = di[f][1]
            if r["diverged"] == "yes":
                return f"diverges at {float(r['t_diverged_s']):.2g} s"
            return f"no divergence, rms e {_cell(float(r['rms_error_rad']), 3)} rad"
        if claim == "6a":
            return f"chattering {_cell(float(tr_[f]['NDO-NFTSM']['chattering_index_Nm']), 3)} N m"
        return ""

    rows = []
    for claim in ("1", "2", "3", "4a", "4b", "4c", "4a'", "5", "6a", "6b"):
        cells = []
        for f, verdicts in ((base, v0), (folder, v)):
            text = verdicts[claim]
            fig = figure(claim, f)
            bold = f"**{text}**" if text != v0[claim] else text
            cells.append(bold + (f" ({fig})" if fig else ""))
        rows.append([claim, *cells])
    table = _readme_table(["claim", "`finger`", "`finger_tendon`"], rows)
    out["rt.claims_table"] = "\n\n" + table + "\n\n"
    return out


_GREEK = {"beta": "β", "gamma1": "γ1", "eta": "η"}


def _gains(text: str) -> str:
    """`beta=0.0087676; k1=545.8; K=82.41` -> `β 0.00877, k1 546, K 82.4`."""
    parts = [p.strip().split("=") for p in text.split(";")]
    return ", ".join(f"{_GREEK.get(k, k)} {_cell(float(x))}" for k, x in parts)


def _interval(r: dict, name: str, digits: int = 3) -> str:
    m, lo, hi = (float(r[f"heldout_{name}_{s}"]) for s in ("mean", "ci_low", "ci_high"))
    return f"{_cell(m, digits)} [{_cell(lo, digits)}, {_cell(hi, digits)}]"


def results(root: Path) -> dict[str, str]:
    """docs/reproduce.md, docs/studies/paper_results.md, docs/model.md: the committed default
    run of `jaxfinger reproduce` (docs/results/*.csv, provenance.json, tables.md)."""
    f = "docs/results"
    prov = _json(root, f"{f}/provenance.json")
    s, v, w = prov["parameters"]["settings"], prov["verdicts"], prov["wall_times_s"]
    dtype = prov["parameters"]["dtype"]
    out = {"repro.setting": f"{s['plant']}, {s['t_final']:g} s, {s['n_seeds']} seeds, {dtype}"}
    sims = [x for k, x in w.items() if k.startswith("simulate ")]
    figs = [x for k, x in w.items() if k.endswith(".png")]
    out["repro.wall_total"] = f"{w['total']:.0f}"
    out["repro.wall_sims"] = f"{sum(sims):.1f}"
    out["repro.n_sims"] = str(len(sims))
    out["repro.wall_pso"] = f"{w['pso']:.1f}"
    out["repro.wall_figs"] = f"{sum(figs):.1f}"
    out["repro.wall_ee"] = f"{w['equal effort']:.0f}"
    runs = [x for k, x in w.items() if k.startswith("equal effort: pso run")]
    comp = [x for k, x in w.items() if k.startswith("equal effort: pso compile")]
    out["repro.ee_pso_run"] = _span(runs, lambda x: f"{x:.1f}")
    out["repro.ee_pso_compile"] = _span(comp, lambda x: f"{x:.1f}")

    t2 = _csv(root, f"{f}/table2_inertia.csv")
    rows = [
        [
            f"{float(r['inertia_scale']):.1f} J0",
            _cell(float(r["paper_mse"])),
            _pm(r["mse_mean"], r["mse_std"]),
            _cell(float(r["paper_mae"])),
            _pm(r["mae_mean"], r["mae_std"]),
        ]
        for r in t2
    ]
    head = ["inertia", "MSE paper", "MSE ours (rad²)", "MAE paper", "MAE ours (rad)"]
    out["repro.table2"] = "\n\n" + _readme_table(head, rows) + "\n\n"
    t3 = _by(_csv(root, f"{f}/table3_controllers.csv"), "controller")
    rows = [
        [
            c,
            _cell(float(t3[c]["paper_mse"])),
            _pm(t3[c]["mse_mean"], t3[c]["mse_std"]),
            _cell(float(t3[c]["paper_mae"])),
            _pm(t3[c]["mae_mean"], t3[c]["mae_std"]),
        ]
        for c in _CONTROLLERS
    ]
    head[0] = "controller"
    out["repro.table3"] = "\n\n" + _readme_table(head, rows) + "\n\n"
    mse = {c: float(t3[c]["mse_mean"]) for c in _CONTROLLERS}
    chat = {c: float(t3[c]["chattering_index_mean_Nm"]) for c in _CONTROLLERS}
    worse = [mse[c] / mse["NDO-NFTSM"] for c in _CONTROLLERS[1:]]
    out["repro.worse"] = _span(worse, lambda x: f"{x:.0f}")
    out["repro.chat_nftsm"] = f"{chat['NDO-NFTSM']:.0f}"
    out["repro.chat_others"] = _span([chat[c] for c in _CONTROLLERS[1:]], lambda x: f"{x:.2g}")
    var = _by(_csv(root, f"{f}/table_variants.csv"), "controller")
    tanh = var["NDO-NFTSM, tanh surface (paper eq. 16)"]
    mult = var["NA-SMC, gamma1 multiplies"]
    out["repro.chat_tanh"] = f"{float(tanh['chattering_index_mean_Nm']):.0f}"
    out["repro.var_nasmc"] = f"{mse['NA-SMC']:.2f} vs {float(mult['mse_mean']):.2f}"
    out["repro.var_surface"] = f"{_cell(mse['NDO-NFTSM'])} vs {_cell(float(tanh['mse_mean']))}"
    out["repro.var_chat"] = (
        f"{float(tanh['chattering_index_mean_Nm']):.0f} vs {chat['NDO-NFTSM']:.0f}"
    )

    # claims
    tr = _by(_csv(root, f"{f}/table_transient.csv"), "controller")
    di = _csv(root, f"{f}/table_disturbances.csv")
    pso = _csv(root, f"{f}/table_pso.csv")
    m2 = [float(r["mse_mean"]) for r in t2]
    a2 = [float(r["mae_mean"]) for r in t2]
    p2 = [float(r["paper_mse"]) for r in t2]
    q2 = [float(r["paper_mae"]) for r in t2]
    limit = float(prov["parameters"]["plant"]["torque_limit"][0])
    best = [float(r["best_fitness"]) for r in pso]
    plateau = 100 * (best[-11] - best[-1]) / best[-11]
    peak = {c: float(tr[c]["peak_torque_Nm"]) for c in _CONTROLLERS}
    chat7 = {c: float(tr[c]["chattering_index_Nm"]) for c in _CONTROLLERS}
    settle = float(tr["NDO-NFTSM"]["settling_time_noise_free_s"])
    others = _span([mse[c] for c in _CONTROLLERS[1:]], _cell)
    band = f"max/min {max(m2) / min(m2):.2f} (MSE) and {max(a2) / min(a2):.2f} (MAE)"
    paper = f"paper {max(p2) / min(p2):.2f} and {max(q2) / min(q2):.2f}"
    rms = [float(r["rms_error_rad"]) for r in di]
    rel = float(di[3]["observer_relative_error"])
    t_div = float(di[1]["t_diverged_s"])
    chat_max = max(chat7[c] for c in _CONTROLLERS[1:])
    figures = {
        "1": f"{settle:.3f} s settling time (2 % band, noise-free run)",
        "2": f"NDO-NFTSM MSE {_cell(mse['NDO-NFTSM'])}, the others {others}",
        "3": f"{band}, {paper}",
        "4a": f"rms e {_cell(rms[0], 2)} rad (scaled step)",
        "4b": f"rms e {_cell(rms[2], 2)} rad",
        "4c": f"observer relative error {rel:.2f}, rms e {rms[3]:.3f} rad",
        "4a'": f"{5 / limit:.1f} times the torque limit, the rollout diverges at {t_div:.2g} s",
        "5": f"the best fitness still improves by {plateau:.2f} % over the last 10 iterations",
        "5b": "w1, w2, the horizon and the units of eq. (38) are not stated",
        "6a": f"chattering index {chat7['NDO-NFTSM']:.0f} vs at most {chat_max:.1f} N m",
        "6b": f"peak torque NDO-NFTSM {peak['NDO-NFTSM']:.2f}, NDO-PID {peak['NDO-PID']:.2f} N m",
    }
    claims = {
        "1": "NFTSM steady in about 0.3 s",
        "2": "NFTSM lowest MSE and MAE under noise",
        "3": "Table 2 within a narrow band",
        "4a": "observer tracks the step (scaled) disturbance; error small",
        "4b": "the same, sine disturbance",
        "4c": "the same under Gaussian noise",
        "4a'": "the literal -5 N m step",
        "5": "PSO converges within 30 iterations",
        "5b": "fitness 3.988",
        "6a": "NFTSM torque without chattering",
        "6b": "NDO-PID largest torque",
    }
    rows = [[c, claims[c], f"{v[c]}: {figures[c]}"] for c in claims]
    out["repro.claims"] = "\n\n" + _readme_table(["#", "claim", "verdict"], rows) + "\n\n"

    ee = _by(_csv(root, f"{f}/table_equal_effort.csv"), "controller")
    rows = [
        [
            c,
            _gains(ee[c]["tuned_gains"]),
            _interval(ee[c], "mse"),
            _interval(ee[c], "mae", 2),
            f"{float(ee[c]['heldout_chattering_index_mean']):.0f}",
            _cell(float(ee[c]["table1_heldout_mse_mean"])),
            ee[c]["on_box_face"] or "—",
        ]
        for c in _CONTROLLERS
    ]
    head = ["controller", "tuned gains", "held-out MSE (rad²)", "held-out MAE (rad)"]
    head += ["chattering (N m)", "Table 1 gains, held-out MSE", "on a box face"]
    out["repro.ee_table"] = "\n\n" + _readme_table(head, rows) + "\n\n"
    r0 = ee["NDO-NFTSM"]
    out["repro.ee_budget"] = (
        f"PSO {r0['n_particles']} × {r0['n_iterations']} on {r0['n_training_seeds']} training "
        f"seeds each; {r0['n_heldout_seeds']} held-out seeds"
    )
    out["repro.ee_conf"] = f"{100 * prov['parameters']['equal_effort']['confidence']:.0f}"
    out["repro.ee_rollouts"] = f"{float(r0['pso_rollouts']):,.0f}"
    gain = {
        c: float(ee[c]["table1_heldout_mse_mean"]) / float(ee[c]["heldout_mse_mean"])
        for c in _CONTROLLERS
    }
    lo_c, hi_c = min(gain, key=gain.get), max(gain, key=gain.get)
    hi = _readme._thousands(float(f"{gain[hi_c]:.2g}"))
    out["repro.ee_gain"] = f"{gain[lo_c]:,.0f} ({lo_c}) to {hi} ({hi_c})"
    order = prov["parameters"]["equal_effort"]["ranking_heldout_mse"]
    out["repro.ee_order"] = " < ".join(order)
    runner, best_c, diff = _paired(root, f)
    out["repro.ee_paired"] = f"{runner} minus {best_c} is {diff}"
    ch = [float(ee[c]["heldout_chattering_index_mean"]) for c in _CONTROLLERS]
    out["repro.ee_chat"] = _span(ch, lambda x: f"{x:.0f}")
    out["repro.ee_chat_nftsm"] = f"{float(r0['heldout_chattering_index_mean']):.0f}"
    par = prov["parameters"]
    jbar = float(par["plant"]["jbar"][0])
    out["repro.heavier"] = f"{par['J_liu'] / jbar:.0f}"
    out["repro.step_ratio"] = f"{5 / limit:.1f}"
    out["repro.step_diverged"] = f"{float(di[1]['t_diverged_s']):.2g}"
    out["repro.step_scaled"] = f"{par['step_disturbance_scaled_Nm'][0]:.3f}"
    faces = [c for c in _CONTROLLERS if ee[c]["on_box_face"]]
    out["repro.ee_faces"] = "No tuned gain is" if not faces else f"{_and(faces)} have a gain"
    return out


def corrections(root: Path) -> dict[str, str]:
    """docs/paper_corrections.md, docs/reproduce.md: MSE / MAE^2 of the paper's Tables 2 and 3
    (the paper's values, as `jaxfinger reproduce` records them in docs/results/)."""
    t2 = _csv(root, "docs/results/table2_inertia.csv")
    t3 = _by(_csv(root, "docs/results/table3_controllers.csv"), "controller")
    r2 = [float(r["paper_mse"]) / float(r["paper_mae"]) ** 2 for r in t2]
    r3 = [float(t3[c]["paper_mse"]) / float(t3[c]["paper_mae"]) ** 2 for c in _CONTROLLERS]
    out = {"corr.ratios_t2": _and([f"{x:.1f}" for x in r2])}
    out["corr.ratios_t3"] = _and([f"{x:.1f}" for x in r3])
    out["corr.ratio_t2_mid"] = f"{r2[1]:.1f}"
    out["corr.ratio_t3_first"] = f"{r3[0]:.1f}"
    out["corr.paper_mae_t2"] = f"{float(t2[1]['paper_mae']):.4f}"
    t_final = _json(root, "docs/results/provenance.json")["parameters"]["settings"]["t_final"]
    tau = t_final / (2 * r2[1])  # ratio = T / (2 tau) for e0 exp(-t / tau)
    out["corr.tau"] = f"{tau:.2f}"
    out["corr.mae"] = f"{tau / t_final:.3f}"
    return out
