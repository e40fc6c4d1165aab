"""The paper's quantitative claims (docs/paper_corrections.md sec. 4), each decided by its rule.

`claims` turns `Results` (and the PSO outcome) into one `Claim` per claim with the verdict its
rule in `jaxfinger.paper.rules` gives; `claims_markdown` writes them as `claims.md`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from .analysis import Results, pm
from .formatting import fmt, markdown_table
from .pso import PSOOutcome
from .rules import (
    CLAIM1_LIMIT_S,
    CLAIM3_MAX_RATIO,
    CLAIM4_MAX_OBSERVER_ERROR,
    CLAIM4_MAX_RMS_ERROR,
    PSO_PAPER_ITERATIONS,
    PSO_PLATEAU_ITERATIONS,
    PSO_PLATEAU_TOL,
    SETTLING_BAND,
    STEADY_START_S,
)
from .specs import (
    GAUSSIAN,
    NASMC,
    NASMC_MULTIPLY,
    NFTSM,
    NFTSM_PSO,
    NFTSM_TANH,
    SINE,
    STEP_SCALED,
    STEP_UNSCALED,
    TABLE2,
    step_value_for,
)
from .tuned import tuned_status


class Claim(NamedTuple):
    """One quantitative claim of the paper checked against our results."""

    number: str
    claim: str
    paper: str
    ours: str
    settings: str
    rule: str
    verdict: str  # "holds" | "does not hold" | "not comparable" | "not run"
    explanation: str


def pso_plateau(best_history: Sequence[float]) -> tuple[bool, float]:
    """Claim 5 rule: is the best fitness flat over the last iterations (up to iteration 30)?

    Args:
      best_history: best fitness per iteration, (n_iterations,).

    Returns:
      `(holds, relative improvement)` with the improvement `(f[k-w] - f[k]) / |f[k]|`, `k` the
      last iteration <= `PSO_PAPER_ITERATIONS` and `w = PSO_PLATEAU_ITERATIONS` (shortened
      when fewer iterations ran). Not finite: does not hold.
    """
    hist = np.asarray(best_history, dtype=float)
    k = min(PSO_PAPER_ITERATIONS, hist.size) - 1
    start = max(k - PSO_PLATEAU_ITERATIONS, 0)
    if k < 1 or not np.isfinite(hist[k]) or not np.isfinite(hist[start]):
        return False, math.inf
    improvement = float((hist[start] - hist[k]) / max(abs(hist[k]), 1e-300))
    return improvement <= PSO_PLATEAU_TOL, improvement


def _verdict(ok: bool) -> str:
    return "holds" if ok else "does not hold"


def tuned_table3_words(res: Results) -> str:
    """Claim 5: Table 3 mean MSE of the PSO-tuned vs the Table 1 NDO-NFTSM gains, in words."""
    tuned = res.summaries.get("tuned")
    if tuned is None:
        return f"Table 3 with the tuned gains: {tuned_status(res)}"
    a, b = tuned["table3"][NFTSM_PSO]["mse"], res.summaries["table3"][NFTSM]["mse"]
    ratio = a.mean / b.mean if b.mean > 0 else math.nan
    return (
        f"Table 3 mean MSE over {len(res.seeds)} seeds: PSO-tuned {pm(a)} vs Table 1 gains "
        f"{pm(b)} rad^2 (ratio {ratio:.3g})"
    )


def claims(res: Results, pso: PSOOutcome | None = None, pso_status: str = "") -> list[Claim]:
    """Claims 1-6 of docs/paper_corrections.md sec. 4, each decided by its documented rule."""
    s = res.settings
    out: list[Claim] = []
    horizon = f"{res.settings.plant}, {s.t_final:g} s, dt {s.dt * 1e3:g} ms, {s.integrator}"
    tr = res.summaries["transient"]

    # 1. settling time of NDO-NFTSM.
    ts = tr["ndo_nftsm"]["settling_time_noise_free_s"]
    entry = tr["ndo_nftsm"]["first_entry_noisy_s"]
    others = {k: v["settling_time_noise_free_s"] for k, v in tr.items() if k != "ndo_nftsm"}
    out.append(
        Claim(
            "1",
            "NDO-NFTSM reaches steady tracking in about 0.3 s (Fig. 7)",
            "≈ 0.3 s",
            f"{fmt(ts)} s (noise-free); first entry into the band with noise {fmt(entry)} s; "
            + ", ".join(f"{k} {fmt(v)} s" for k, v in others.items()),
            f"{horizon}; initial error 1 rad at rest; seed {s.seed}",
            f"settling time (last exit from a {SETTLING_BAND:.0%} band of the reference "
            f"amplitude) of the noise-free run <= {CLAIM1_LIMIT_S:g} s",
            _verdict(ts <= CLAIM1_LIMIT_S),
            "The noise is switched off for this number because with the 0.1 s-held noise the "
            "error keeps leaving a 0.02 rad band; the noisy run's first entry is given too.",
        )
    )

    # 2. lowest Table 3 errors.
    t3 = res.summaries["table3"]
    mse = {spec.name: st["mse"].mean for spec, st in t3.items()}
    mae = {spec.name: st["mae"].mean for spec, st in t3.items()}
    best_mse, best_mae = min(mse, key=mse.get), min(mae, key=mae.get)
    ok2 = best_mse == "ndo_nftsm" and best_mae == "ndo_nftsm"
    diverged3 = sum(st["n_diverged"] for st in t3.values())
    out.append(
        Claim(
            "2",
            "Under Gaussian noise NDO-NFTSM has the lowest MSE and MAE (Table 3)",
            "NFTSM MSE 1.44e-4, MAE 0.0088 (lowest)",
            "mean MSE: " + ", ".join(f"{k} {fmt(v)}" for k, v in mse.items()),
            f"{horizon}; Gaussian var 0.01, 0.1 s hold; {len(res.seeds)} seeds",
            "NDO-NFTSM has the lowest mean MSE and the lowest mean MAE of the four",
            _verdict(ok2 and diverged3 == 0),
            f"Lowest mean MSE: {best_mse}; lowest mean MAE: {best_mae}. Our absolute values "
            "differ from the paper's because the plant is a finger (Jbar 20x smaller than the "
            "paper's) and the noise hold time is an assumption.",
        )
    )

    # 3. Table 2 band.
    t2 = res.summaries["table2"]
    mse2 = [t2[f]["mse"].mean for f in TABLE2.inertia_scales]
    mae2 = [t2[f]["mae"].mean for f in TABLE2.inertia_scales]
    r_mse, r_mae = max(mse2) / min(mse2), max(mae2) / min(mae2)
    out.append(
        Claim(
            "3",
            "Table 2: MSE and MAE stay in a narrow band for J in {0.8, 1.0, 1.2} J0",
            "MSE 0.0523/0.0479/0.0446 (max/min 1.17); MAE 0.0942/0.0873/0.0784 (1.20)",
            f"MSE {'/'.join(fmt(v) for v in mse2)} (max/min {r_mse:.2f}); "
            f"MAE {'/'.join(fmt(v) for v in mae2)} ({r_mae:.2f})",
            f"{horizon}; initial-error scenario; whole-run window; {len(res.seeds)} seeds",
            f"max/min of the mean MSE and of the mean MAE over the three inertias <= "
            f"{CLAIM3_MAX_RATIO:g}",
            _verdict(max(r_mse, r_mae) <= CLAIM3_MAX_RATIO),
            "Our MSE/MAE trend with inertia is "
            + ("decreasing" if mse2[0] > mse2[-1] else "increasing")
            + " (paper: decreasing).",
        )
    )

    # 4. disturbances.
    dist = res.summaries["disturbances"]
    for tag, scen in (("4a", STEP_SCALED), ("4b", SINE), ("4c", GAUSSIAN)):
        row = dist[scen]
        ok = (
            not row["diverged"]
            and row["rms_error_rad"] <= CLAIM4_MAX_RMS_ERROR
            and row["observer_relative_error"] <= CLAIM4_MAX_OBSERVER_ERROR
        )
        out.append(
            Claim(
                tag,
                f"Observer tracks the disturbance and the error stays small: {scen.label}",
                "qualitative (Figs. 8-10)",
                f"rms e {fmt(row['rms_error_rad'])} rad, max |e| "
                f"{fmt(row['max_abs_error_rad'])} rad, observer rel. error "
                f"{fmt(row['observer_relative_error'])}",
                f"{horizon}; NDO-NFTSM; window t >= {STEADY_START_S:g} s; seed {s.seed}",
                f"not diverged, rms e <= {CLAIM4_MAX_RMS_ERROR:g} rad and observer relative "
                f"error (50 ms moving averages) <= {CLAIM4_MAX_OBSERVER_ERROR:g}",
                _verdict(ok),
                (
                    "The step is scaled to the plant by Jbar/J_liu: "
                    f"{fmt(float(np.max(step_value_for(res.plant))))} N m instead of -5 N m."
                    if scen.scale_to_plant
                    else "Disturbance as in the paper."
                ),
            )
        )
    raw = dist[STEP_UNSCALED]
    limit = float(np.max(np.asarray(res.plant.torque_limit)))
    out.append(
        Claim(
            "4a'",
            "Same, with the paper's literal -5 N m step",
            "qualitative (Fig. 8)",
            (
                f"diverged at t = {fmt(raw['t_diverged_s'])} s"
                if raw["diverged"]
                else f"rms e {fmt(raw['rms_error_rad'])} rad"
            ),
            f"{horizon}; NDO-NFTSM; torque limit {fmt(limit)} N m",
            "not comparable when |-5 N m| exceeds the actuator's torque limit",
            "not comparable" if 5.0 > limit else _verdict(not raw["diverged"]),
            f"-5 N m is {5.0 / limit:.1f}x this plant's torque limit: no controller can "
            "reject it; the rollout is flagged as diverged (a finding, not hidden).",
        )
    )

    # 5. PSO.
    rule5 = (
        f"over the last {PSO_PLATEAU_ITERATIONS} of at most {PSO_PAPER_ITERATIONS} iterations the "
        f"best fitness improves by <= {PSO_PLATEAU_TOL:.1%} (a plateau: 'found the optimum and "
        "maintained it')"
    )
    claim5 = "PSO (20 particles, 30 iterations) converges; optimum beta 0.010, k1 15, K 40.205"
    if pso is None:
        out.append(
            Claim(
                "5",
                claim5,
                "converged by iteration 30; fitness 3.988",
                "—",
                "—",
                rule5,
                "not run",
                f"PSO experiment: {pso_status or 'not run'}.",
            )
        )
    else:
        ok5, improvement = pso_plateau(pso.best_fitness_history)
        hist = np.asarray(pso.best_fitness_history, dtype=float)
        out.append(
            Claim(
                "5",
                claim5,
                "converged by iteration 30; fitness 3.988",
                "best "
                + ", ".join(f"{k_}={fmt(v)}" for k_, v in pso.best_gains.items())
                + f"; fitness {fmt(pso.best_fitness)} after {hist.size} iterations (Table 1 "
                f"gains: {fmt(pso.table1_fitness)}); improvement over the plateau window "
                f"{improvement:.2%}; " + tuned_table3_words(res),
                pso.description,
                rule5,
                _verdict(ok5),
                "Convergence only: the optimum depends on the plant (ours is a finger, so other "
                "gains than the paper's are expected).",
            )
        )
    cost = t3[NFTSM]["paper_cost"]
    out.append(
        Claim(
            "5b",
            "Optimal fitness value 3.988",
            "3.988",
            f"eq. (38) of the Table 1 NFTSM gains here: {pm(cost)}",
            f"{horizon}; Table 3 scenario; w1 = 0.999, w2 = 0.001 (ASSUMPTION)",
            "—",
            "not comparable",
            "The paper states neither w1, w2, the horizon nor the units of |u| in eq. (38), and "
            "its plant differs; 3.988 cannot be recomputed, so no number can be compared with it.",
        )
    )

    # 6. chattering and peak torque.
    chat = {k: v["chattering_index_Nm"] for k, v in tr.items()}
    peak = {k: v["peak_torque_Nm"] for k, v in tr.items()}
    other_chat = max(v for k, v in chat.items() if k != "ndo_nftsm")
    out.append(
        Claim(
            "6a",
            "NDO-NFTSM torque shows no obvious chattering (Fig. 11)",
            "qualitative",
            "chattering index (N m): " + ", ".join(f"{k} {fmt(v)}" for k, v in chat.items()),
            f"{horizon}; Fig. 7 runs (initial error, seed {s.seed}); whole run",
            "the NDO-NFTSM chattering index is not above the largest of the other three",
            _verdict(chat["ndo_nftsm"] <= other_chat),
            "With phi = 0 the reaching term k2 |s|^p sign(s) switches every period: the "
            "paper's tanh acts on the surface (eq. 16), not on this term; see the variants "
            "table for the tanh surface.",
        )
    )
    out.append(
        Claim(
            "6b",
            "NDO-PID has the largest torque amplitude (Fig. 11)",
            "qualitative",
            "peak |tau| (N m): " + ", ".join(f"{k} {fmt(v)}" for k, v in peak.items()),
            f"{horizon}; Fig. 7 runs (initial error, seed {s.seed}); whole run",
            "peak |tau| of NDO-PID >= that of each other controller",
            _verdict(peak["ndo_pid"] >= max(peak.values())),
            f"Largest peak: {max(peak, key=peak.get)}.",
        )
    )
    return out


def claims_markdown(cl: Sequence[Claim], res: Results, pso_status: str) -> str:
    """`claims.md`: the settings, the step-disturbance scaling, the PSO status, one row a claim."""
    s = res.settings
    head = [
        "# Claims of Pei & Cheng (2025) checked on jaxfinger",
        "",
        f"Plant `{s.plant}`, horizon {s.t_final:g} s, control period {s.dt * 1e3:g} ms, "
        f"{s.integrator} with {res.config.substeps} substep(s), {len(res.seeds)} noise seed(s) "
        f"{list(res.seeds)}, Table 1 gains, dtype "
        f"{jnp.result_type(res.plant.jbar)}{' (quick run)' if s.quick else ''}.",
        "Each verdict is computed from the results by the rule in its row (the rules are "
        "constants in `jaxfinger/paper/rules.py`; none was changed after seeing the verdict it "
        "decides). The plant is never tuned to make a claim hold.",
        "",
        f"**Step disturbance.** The paper's -5 N m exceeds this plant's "
        f"{fmt(float(np.max(np.asarray(res.plant.torque_limit))))} N m torque limit; Fig. 8 uses "
        f"-5 Jbar/J_liu = {fmt(float(np.max(step_value_for(res.plant))))} N m (the same "
        "disturbance acceleration as on the paper's J = 1/133 kg m^2 plant). The unscaled "
        "-5 N m run is reported in row 4a'.",
        "",
        f"**PSO experiment:** {pso_status}.",
        "",
    ]
    header = ["#", "claim", "paper", "ours", "settings", "rule", "verdict", "why"]
    rows = [
        [c.number, c.claim, c.paper, c.ours, c.settings, c.rule, f"**{c.verdict}**", c.explanation]
        for c in cl
    ]
    return "\n".join(head) + "\n" + markdown_table(header, rows) + "\n"


def variants_verdict(res: Results) -> str:
    """One sentence per pair of the variants table: which reading is better (lower MSE)."""
    st = res.summaries["variants"]
    out = []
    for a, b, what in ((NASMC, NASMC_MULTIPLY, "NA-SMC"), (NFTSM, NFTSM_TANH, "NDO-NFTSM")):
        ma, mb = st[a]["mse"].mean, st[b]["mse"].mean
        aa, ab = st[a]["mae"].mean, st[b]["mae"].mean
        better = a if ma <= mb else b
        agree = (ma <= mb) == (aa <= ab)
        out.append(
            f"- {what}: **{better.label}** is better (mean MSE {fmt(min(ma, mb))} vs "
            f"{fmt(max(ma, mb))}; MAE {'agrees' if agree else 'disagrees'})."
        )
    return "\n".join(out)
