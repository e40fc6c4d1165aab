"""Trajectories -> the paper's tables and the numbers its claims use.

The metric helpers (settling, observer error, per-run metrics, statistics over seeds) and one
`analyse_*` function per table or figure group; `analyse` runs them all into `Results`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from ..dynamics.plants import Plant
from ..sim import metrics, rollout
from ..sim.rollout import Trajectory
from .formatting import Table, fmt
from .rules import SETTLING_BAND, SMOOTHING_WINDOW_S, STEADY_START_S
from .specs import (
    FIG07,
    FIG08,
    FIG09,
    FIG10,
    GAUSSIAN,
    INITIAL_ERROR,
    INITIAL_ERROR_CLEAN,
    NFTSM,
    PAPER_TABLE2,
    PAPER_TABLE3,
    TABLE2,
    TABLE3,
    VARIANTS,
    ControllerSpec,
    Experiment,
    Run,
    Settings,
    seeds_of,
    step_value_for,
)

# --- metrics -----------------------------------------------------------------------------------


class Stats(NamedTuple):
    """A metric over noise seeds."""

    mean: float
    std: float  # sample std (ddof = 1); 0 for a single seed
    values: tuple[float, ...]


def stats(values: Sequence[float]) -> Stats:
    """Mean and sample std of a metric over seeds."""
    arr = np.asarray(values, dtype=float)
    std = float(np.std(arr, ddof=1)) if arr.size > 1 else 0.0
    return Stats(float(np.mean(arr)), std, tuple(float(v) for v in arr))


def pm(s: Stats) -> str:
    """`mean ± std` of a `Stats`."""
    return f"{fmt(s.mean)} ± {fmt(s.std, 2)}"


def first_entry_time(traj: Trajectory, band: float = SETTLING_BAND, joint: int = 0) -> float:
    """First control instant at which `|e| <= band * max|q_r|`, s (`inf` if never)."""
    scale = float(np.max(np.abs(traj.q_ref[:, joint])))
    inside = np.abs(np.asarray(traj.e)[:, joint]) <= band * scale
    idx = np.flatnonzero(inside)
    return float(traj.t[idx[0]]) if idx.size else math.inf


def moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average over `width` samples along axis 0 (shrinking at the edges)."""
    x = np.asarray(x, dtype=float)
    if width <= 1:
        return x
    kernel = np.ones(width)
    num = np.apply_along_axis(lambda c: np.convolve(c, kernel, mode="same"), 0, x)
    den = np.convolve(np.ones(x.shape[0]), kernel, mode="same")
    return num / den.reshape((-1,) + (1,) * (x.ndim - 1))


def smoothed_disturbance(traj: Trajectory, window_s: float = SMOOTHING_WINDOW_S):
    """`(d, d_hat)` smoothed by the claim-4 moving average, each (N, n) N m."""
    width = max(1, int(round(window_s / float(traj.dt))))
    return moving_average(traj.d, width), moving_average(traj.d_hat, width)


def observer_relative_error(traj: Trajectory, t_start: float = STEADY_START_S) -> float:
    """Claim 4: `rms(MA(d) - MA(d_hat)) / rms(MA(d))` over `t >= t_start` (MA: 50 ms)."""
    d_s, dh_s = smoothed_disturbance(traj)
    mask = np.asarray(traj.t) >= t_start - 1e-12
    err = np.sqrt(np.mean((d_s[mask] - dh_s[mask]) ** 2))
    ref = np.sqrt(np.mean(d_s[mask] ** 2))
    return float(err / ref) if ref > 0 else math.inf


def run_metrics(traj: Trajectory, window=(0.0, None)) -> dict[str, float]:
    """The metrics the tables use, over a window (s)."""
    t0, t1 = window
    return {
        "mse": float(metrics.mse(traj, t0, t1)),
        "mae": float(metrics.mae(traj, t0, t1)),
        "rms_error": float(np.sqrt(metrics.mse(traj, t0, t1))),
        "max_abs_error": float(_masked_max(np.abs(np.asarray(traj.e)), traj, t0, t1)),
        "chattering_index": float(metrics.chattering_index(traj, t0, t1)),
        "peak_torque": float(jnp.max(metrics.peak_torque(traj, t0, t1))),
        "paper_cost": float(metrics.paper_cost(traj, t_start=t0, t_end=t1)),
        "diverged": bool(traj.diverged),
        "t_diverged": float(traj.t_diverged),
    }


def _masked_max(x, traj, t0, t1):
    t = np.asarray(traj.t)
    mask = (t >= t0 - 1e-12) & (True if t1 is None else t <= t1 + 1e-12)
    return np.max(x[mask]) if np.any(mask) else math.nan


# --- analysis ----------------------------------------------------------------------------------


class Results(NamedTuple):
    """Everything a reproduction computed (figures are drawn from these)."""

    settings: Settings
    plant: Plant
    config: rollout.SimConfig
    seeds: tuple[int, ...]
    trajectories: dict[Run, Trajectory]
    tables: dict[str, Table]
    summaries: dict[str, Any]  # per-experiment numbers the claims use


def analyse_transient(res_traj, s: Settings, seed: int) -> tuple[Table, dict]:
    """Fig. 7 / Fig. 11 numbers: settling, first entry, errors, chattering, peak torque."""
    rows, summary = [], {}
    for spec in FIG07.controllers:
        noisy = res_traj[Run(spec, INITIAL_ERROR, 1.0, seed)]
        clean = res_traj[Run(spec, INITIAL_ERROR_CLEAN, 1.0, seed)]
        m = run_metrics(noisy)
        row = {
            "controller": spec.label,
            "settling_time_noise_free_s": float(jnp.max(metrics.settling_time(clean))),
            "first_entry_noisy_s": first_entry_time(noisy),
            "settling_time_noisy_s": float(jnp.max(metrics.settling_time(noisy))),
            "mse": m["mse"],
            "mae": m["mae"],
            "chattering_index_Nm": m["chattering_index"],
            "peak_torque_Nm": m["peak_torque"],
            "diverged": m["diverged"],
        }
        rows.append(row)
        summary[spec.name] = row
    table = Table.from_rows(
        "table_transient",
        "Fig. 7 / Fig. 11: transient from a 1 rad initial error (first seed, whole run)",
        rows,
        notes=(
            f"Settling time: last exit from the {SETTLING_BAND:.0%} band of the reference "
            "amplitude (python-control's definition), on the same run with the noise switched "
            "off; on the noisy run the noise keeps pushing |e| out of a 0.02 rad band, so its "
            "first entry into the band is also given. Chattering index: total variation of the "
            f"torque, sum |tau_k+1 - tau_k| (N m), over the whole run ({s.t_final:g} s)."
        ),
    )
    return table, summary


def analyse_table2_rows(res_traj, seeds, spec: ControllerSpec = NFTSM) -> tuple[list, dict]:
    """Table 2 rows (one per inertia scale) and their `Stats` for one controller spec."""
    rows, summary = [], {}
    for f in TABLE2.inertia_scales:
        ms = [run_metrics(res_traj[Run(spec, INITIAL_ERROR, f, k)]) for k in seeds]
        mse, mae = stats([m["mse"] for m in ms]), stats([m["mae"] for m in ms])
        paper = PAPER_TABLE2.get(f, {})
        row = {
            "inertia_scale": f,
            "mse_mean": mse.mean,
            "mse_std": mse.std,
            "mae_mean": mae.mean,
            "mae_std": mae.std,
            "paper_mse": paper.get("mse", math.nan),
            "paper_mae": paper.get("mae", math.nan),
            "n_seeds": len(seeds),
            "n_diverged": sum(m["diverged"] for m in ms),
        }
        rows.append(row)
        summary[f] = {"mse": mse, "mae": mae, "n_diverged": row["n_diverged"]}
    return rows, summary


def analyse_table2(res_traj, seeds) -> tuple[Table, dict]:
    """Table 2 of the Table 1 NDO-NFTSM gains: the table and its `Stats` by inertia scale."""
    rows, summary = analyse_table2_rows(res_traj, seeds)
    table = Table.from_rows(
        TABLE2.name,
        "Table 2: NDO-NFTSM at 0.8, 1.0, 1.2 J0 (initial-error scenario)",
        rows,
        notes=(
            "True inertia (links, load, motor; masses too) scaled, the controller's Jbar "
            "unchanged. Metric window: the whole run, from t = 0 (the start-up transient from "
            "the 1 rad initial error dominates, as MSE/MAE^2 of about 6.3 in the paper "
            "suggests, docs/paper_corrections.md sec. 3). Mean ± sample std over the noise seeds."
        ),
    )
    return table, summary


def analyse_table3(res_traj, seeds, exp: Experiment = TABLE3, paper=PAPER_TABLE3):
    """Table 3 rows (one per controller of `exp`) and their `Stats` by spec.

    `paper`: the paper's MSE/MAE by registry name (a spec with options has none).
    """
    rows, summary = [], {}
    for spec in exp.controllers:
        ms = [run_metrics(res_traj[Run(spec, GAUSSIAN, 1.0, k)]) for k in seeds]
        st = {k: stats([m[k] for m in ms]) for k in ("mse", "mae", "chattering_index")}
        st["peak_torque"] = stats([m["peak_torque"] for m in ms])
        st["paper_cost"] = stats([m["paper_cost"] for m in ms])
        ref = paper.get(spec.name, {}) if not spec.options else {}
        row = {
            "controller": spec.label,
            "mse_mean": st["mse"].mean,
            "mse_std": st["mse"].std,
            "mae_mean": st["mae"].mean,
            "mae_std": st["mae"].std,
            "paper_mse": ref.get("mse", math.nan),
            "paper_mae": ref.get("mae", math.nan),
            "chattering_index_mean_Nm": st["chattering_index"].mean,
            "peak_torque_mean_Nm": st["peak_torque"].mean,
            "n_seeds": len(seeds),
            "n_diverged": sum(m["diverged"] for m in ms),
        }
        rows.append(row)
        summary[spec] = st | {"n_diverged": row["n_diverged"]}
    return rows, summary


def analyse_disturbances(res_traj, seed, plant: Plant) -> tuple[Table, dict]:
    """Figs. 8-10 numbers (first seed): errors after the transient, observer error, divergence."""
    limit = float(np.max(np.asarray(plant.torque_limit)))
    rows, summary = [], {}
    for exp in (FIG08, FIG09, FIG10):
        for scen in exp.scenarios:
            traj = res_traj[Run(NFTSM, scen, 1.0, seed)]
            m = run_metrics(traj, exp.window)
            obs = observer_relative_error(traj) if not m["diverged"] else math.inf
            row = {
                "figure": exp.paper,
                "disturbance": scen.label,
                "rms_error_rad": m["rms_error"] if not m["diverged"] else math.inf,
                "max_abs_error_rad": m["max_abs_error"] if not m["diverged"] else math.inf,
                "observer_relative_error": obs,
                "peak_torque_Nm": m["peak_torque"],
                "diverged": m["diverged"],
                "t_diverged_s": m["t_diverged"],
            }
            rows.append(row)
            summary[scen] = row
    table = Table.from_rows(
        "table_disturbances",
        "Figs. 8-10: NDO-NFTSM under step, sine and Gaussian disturbances (first seed)",
        rows,
        notes=(
            f"Window t >= {STEADY_START_S:g} s. Observer relative error: "
            "rms(MA(d) - MA(d_hat)) / rms(MA(d)), with d the true lumped disturbance of eq. (4) "
            f"and MA a centred {SMOOTHING_WINDOW_S * 1e3:.0f} ms moving average. The paper's "
            f"-5 N m step is {5.0 / limit:.2g}x this plant's {fmt(limit)} N m torque limit; the "
            f"scaled step is -5 Jbar / J_liu = {fmt(float(np.max(step_value_for(plant))))} N m "
            "(the same disturbance acceleration as on the paper's J = 1/133 kg m^2 plant)."
        ),
    )
    return table, summary


def analyse(
    trajectories: dict[Run, Trajectory],
    s: Settings,
    plant: Plant,
    cfg: rollout.SimConfig,
    *,
    log: Callable[[str], None] | None = None,
) -> Results:
    """All tables and the numbers the claims use, from the simulated runs."""
    seeds = seeds_of(s)
    tables, summaries = {}, {}
    clock = [time.perf_counter()]

    def done(name):
        now = time.perf_counter()
        if log is not None:
            log(f"{name}: analysed in {now - clock[0]:.1f} s")
        clock[0] = now

    tables["table_transient"], summaries["transient"] = analyse_transient(trajectories, s, s.seed)
    done("fig07/fig11 transient")
    tables[TABLE2.name], summaries["table2"] = analyse_table2(trajectories, seeds)
    done(TABLE2.name)
    tables["table_disturbances"], summaries["disturbances"] = analyse_disturbances(
        trajectories, s.seed, plant
    )
    done("fig08-10 disturbances")
    rows3, summaries["table3"] = analyse_table3(trajectories, seeds)
    tables[TABLE3.name] = Table.from_rows(
        TABLE3.name,
        "Table 3: four controllers under Gaussian noise (starting on the trajectory)",
        rows3,
        "Gaussian torque noise, mean 0, variance 0.01 N^2 m^2, each sample held 0.1 s "
        "(ASSUMPTION, docs/paper_corrections.md sec. 2). Metric window: the whole run. "
        "Mean ± sample std over the noise seeds; Table 1 gains.",
    )
    done(TABLE3.name)
    rows_v, summaries["variants"] = analyse_table3(trajectories, seeds, VARIANTS, {})
    tables[VARIANTS.name] = Table.from_rows(
        VARIANTS.name,
        "Variants on the Table 3 scenario: NA-SMC gamma1 reading, NFTSM surface form",
        rows_v,
        "NA-SMC: W' = -(1/gamma1) s h ('divide', default) vs W' = -gamma1 s h ('multiply'). "
        "NDO-NFTSM: standard sig(e')^gamma surface (default) vs the paper's literal "
        "|e'|^gamma tanh(e') (eq. 16). 'Better' = lower mean MSE.",
    )
    done(VARIANTS.name)
    return Results(s, plant, cfg, seeds, trajectories, tables, summaries)
