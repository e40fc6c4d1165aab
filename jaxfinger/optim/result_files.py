"""The files of a tuning result: best gains, PSO and refinement histories, figures, summary,
provenance (what `TuneResult.save` and so `jaxfinger tune` write).

    best_gains.json        {gain: number or [per joint]}, loadable by `jaxfinger simulate --gains`
    history.csv / .npz     per PSO iteration: best and mean fitness, best position (npz: every
                           particle's position, the refinement history)
    refine_history.csv     per refinement step: cost, true cost, gradient norm, smoothing
    fig05_pso_fitness.png, fig06_pso_parameters.png, refinement.png
    summary.md             costs of Table 1, PSO and the result; gains; what each stage did
    tune_provenance.json   all parameters, seeds, costs, versions and wall times

Every file is written atomically (`jf.io.files`).
"""

from __future__ import annotations

import csv
import io
import os
import time

import jax
import numpy as np

from .. import controllers as controllers_lib
from ..dynamics import models
from ..sim import metrics, rollout
from .robust import describe_batch
from .space import as_float_gains, from_gains

__all__ = ["history_csv", "refine_csv", "save", "short_summary"]


def history_csv(names, hist) -> str:
    """PSO history as CSV text: iteration, best and mean fitness, best position."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["iteration", "best_fitness", "mean_fitness", *[f"best_{n}" for n in names]])
    best = np.asarray(hist.best_fitness, dtype=float)
    mean = np.asarray(hist.mean_fitness, dtype=float)
    pos = np.asarray(hist.best_position, dtype=float)
    for i in range(best.shape[0]):
        row = [best[i], mean[i], *pos[i]]
        writer.writerow([i + 1, *[repr(float(v)) for v in row]])
    return buf.getvalue()


def refine_csv(history) -> str:
    """Refinement history as CSV text: step, cost, true cost, gradient norm, smoothing."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["step", "cost", "true_cost", "grad_norm", "smoothing"])
    for k in range(np.asarray(history.cost).shape[0]):
        writer.writerow(
            [k, *[repr(float(np.asarray(getattr(history, f))[k])) for f in history._fields]]
        )
    return buf.getvalue()


def _fmt(x) -> str:
    return "diverged" if x is None or not np.isfinite(x) else f"{x:.4g}"


def cost_pm(entry) -> str:
    """`cost ± se` of a held-out entry (`{"cost", "se"}`), or "-" when absent."""
    if not entry or entry.get("cost") is None:
        return "-"
    se = entry.get("se")
    return _fmt(entry["cost"]) + ("" if se is None or not np.isfinite(se) else f" ± {se:.2g}")


def faces(res) -> str:
    """`"k1 at its upper bound 10, ..."` for the tuned gains on a face of the box."""
    parts = []
    for n, side in (res.on_face or {}).items():
        i = res.space.names.index(n)
        bound = res.space.lower[i] if side == "lower" else res.space.upper[i]
        parts.append(f"{n} at its {side} bound {bound:g}")
    return ", ".join(parts)


def _first_scenario_table(res):
    """Metrics of Table 1, PSO and the result on the first training scenario (Table 3 style)."""
    problem, training = res.problem, res.training
    ctrl, batch = problem.controller, training.batch
    first_plant = models.with_nominal(jax.tree.map(lambda x: x[0], batch.plant), problem.plant.jbar)
    first_scen = jax.tree.map(lambda x: x[0], batch.scenario)
    candidates = {"table1": ctrl.default_gains}
    if res.pso_result is not None:
        candidates["pso"] = res.stages["pso"].details["gains_pso"]
    if res.refine_result is not None or res.selected != "pso":
        candidates["final"] = res.gains
    hold = res.holdout or {}
    trajs, table = {}, {}
    for label, gains in candidates.items():
        gains = as_float_gains(gains)  # one compiled rollout for all
        traj = rollout.simulate(first_plant, ctrl, gains, first_scen, training.config)
        trajs[label] = traj
        entry = hold.get(label, {})
        table[label] = {
            "cost": training.cost_of(gains),
            "cost_x64": training.cost_of_x64(gains),
            "holdout": entry.get("cost"),
            "holdout_se": entry.get("se"),
            "mse": float(metrics.mse(traj)),
            "mae": float(metrics.mae(traj)),
            "chattering_index": float(metrics.chattering_index(traj)),
            "diverged": bool(traj.diverged),
        }
    return trajs, table


def short_summary(res) -> str:
    """Markdown: the costs, the tuned gains, one line per stage."""
    c = res.cost
    lines = [
        f"**{res.problem.describe()}**; result: {res.selected}",
        "",
        "| | Table 1 | start | result |",
        "|---|---|---|---|",
        f"| training cost | {_fmt(c.table1)} | {_fmt(c.start)} | {_fmt(c.train)} |",
    ]
    if res.holdout:
        h = res.holdout
        lines.append(
            f"| held-out cost | {cost_pm(h.get('table1'))} | {cost_pm(h.get('start'))} | "
            f"{cost_pm(h.get('final'))} |"
        )
    x = np.asarray(from_gains(res.space, res.gains), dtype=float)
    lines += [
        "",
        "Gains: " + ", ".join(f"{n} = {v:.6g}" for n, v in zip(res.space.names, x, strict=True)),
    ]
    lines += ["", *[f"- {name}: {r.message}" for name, r in res.stages.items()]]
    if res.on_face:
        lines += ["", f"On a face of the search box: {faces(res)}; widen the range."]
    return "\n".join(lines) + "\n"


def _summary(res, table, labels, wall) -> str:
    s = res.settings
    pso_r, rr = res.pso_result, res.refine_result
    plant = res.problem.plant_name or "a user's plant"
    budget = (
        "no PSO"
        if pso_r is None
        else f"PSO {s['n_particles']} particles x {s['n_iterations']} iterations (key {s['key']})"
    )
    lines = [
        f"# Tuning {s['controller']} on {plant}",
        "",
        f"{len(labels)} training scenario(s), aggregate `{s['aggregate']}`; objective "
        f"`{s['objective']}` over {s['t_final']:g} s at dt = {s['dt']:g} s. {budget}, then "
        f"{s['refine_steps']} gradient steps. Training: {res.n_training} scenario(s); held out: "
        f"{res.n_holdout} scenario(s) on noise seeds never used in tuning (a separate key "
        f"stream). Result: {res.selected}.",
        "",
        "| gains | training cost | training cost, float64 alone | held-out cost ± SE | "
        "MSE (rad^2) | MAE (rad) | chattering (N m) |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, row in table.items():
        held = {"cost": row["holdout"], "se": row["holdout_se"]}
        lines.append(
            f"| {label} | {_fmt(row['cost'])} | {_fmt(row['cost_x64'])} | {cost_pm(held)} | "
            f"{_fmt(row['mse'])} | {_fmt(row['mae'])} | {_fmt(row['chattering_index'])} |"
        )
    if res.on_face:
        lines += ["", f"On a face of the search box: {faces(res)}; widen the range and tune again."]
    lines += ["", "MSE, MAE and chattering on the first scenario: " + labels[0] + ".", ""]
    final_x = np.asarray(from_gains(res.space, res.gains), dtype=float)
    pso_x = final_x if pso_r is None else np.asarray(pso_r.best_position, dtype=float)
    lines += ["| gain | range | PSO | final |", "|---|---|---|---|"]
    for i, n in enumerate(res.space.names):
        lo, hi = res.space.lower[i], res.space.upper[i]
        scale = " (log)" if res.space.log[i] else ""
        lines.append(f"| {n} | [{lo:g}, {hi:g}]{scale} | {pso_x[i]:.6g} | {final_x[i]:.6g} |")
    lines += ["", "Stages:", "", *[f"- {n}: {r.message}" for n, r in res.stages.items()]]
    if rr is not None:
        lines += [
            "",
            f"Refinement gradient: {rr.gradient} ({rr.gradient_reason}); parametrization "
            f"{rr.parametrization}; optimizer {rr.optimizer}; steps accepted on the "
            f"{rr.criterion} batch.",
        ]
    if res.finalists:
        lines += [
            "",
            "Finalists (training cost evaluated alone in float64): "
            + ", ".join(f"{c['label']} {_fmt(c['cost_x64'])}" for c in res.finalists)
            + ".",
        ]
    wall_line = [f"total {wall['total']:.3g}"]
    if pso_r is not None:
        wall_line.insert(0, f"PSO compile {wall['pso_compile']:.3g}, run {wall['pso_run']:.3g}")
    if rr is not None:
        wall_line.insert(
            -1, f"refinement compile {wall['refine_compile']:.3g}, run {wall['refine_run']:.3g}"
        )
    lines += ["", "Wall times (s): " + "; ".join(wall_line) + ".", ""]
    return "\n".join(lines)


def _histories(res, trajs, path, reference) -> dict:
    """Write the PSO and refinement histories (CSV) and figures; the arrays of history.npz."""
    from ..io import files
    from ..plotting import tuning as tuning_plots

    names = list(res.space.names)
    pso_r, rr = res.pso_result, res.refine_result
    arrays = {"names": np.asarray(names)}
    if pso_r is not None:
        hist = pso_r.history
        files.atomic_write_text(path("history.csv"), history_csv(names, hist))
        fields = ("best_fitness", "mean_fitness", "best_position", "positions")
        arrays.update({f: np.asarray(getattr(hist, f)) for f in fields})
        tuning_plots.plot_fitness(
            hist.best_fitness, hist.mean_fitness, path("fig05_pso_fitness.png")
        )
        tuning_plots.plot_parameters(
            names, hist.best_position, path("fig06_pso_parameters.png"), reference=reference
        )
    if rr is not None:
        arrays.update(
            {f"refine_{f}": np.asarray(getattr(rr.history, f)) for f in rr.history._fields}
        )
        files.atomic_write_text(path("refine_history.csv"), refine_csv(rr.history))
        before = trajs.get("pso", trajs["table1"])
        tuning_plots.plot_refinement(
            rr.history,
            rr.true_cost_before,
            rr.true_cost_after,
            path("refinement.png"),
            t=np.asarray(before.t),
            error_before=np.asarray(before.e[:, 0]),
            error_after=np.asarray(trajs.get("final", before).e[:, 0]),
        )
    return arrays


def save(
    res, out, *, provenance: dict | None = None, t_start: float | None = None, reference=None
) -> list[str]:
    """Write `res`'s result set into `out` (see the module docstring); returns the names.

    Args:
      res: a `TuneResult`.
      out: the folder (created if absent).
      provenance: extra JSON-ready parameters of the record (e.g. the CLI's arguments); a
        `"seeds"` entry is merged into the record's seeds.
      t_start: `time.perf_counter()` of the caller's start (default: now minus `res.wall_s`).
      reference: `{gain: value}` drawn as a reference line in fig. 6 (e.g. the paper's optimum).
    """
    from ..io import files
    from ..io import provenance as provenance_lib

    os.makedirs(out, exist_ok=True)
    t0 = time.perf_counter() - res.wall_s if t_start is None else t_start
    written: list[str] = []

    def path(name):
        written.append(name)
        return os.path.join(out, name)

    labels = describe_batch(res.problem.plant, res.training.batch)
    trajs, table = _first_scenario_table(res)
    best = controllers_lib.gains_to_dict(res.gains)
    provenance_lib.atomic_write_json(  # per-joint gains: a list, one number per joint
        path("best_gains.json"),
        {k: [float(e) for e in v] if isinstance(v, list) else float(v) for k, v in best.items()},
    )
    arrays = _histories(res, trajs, path, reference)
    files.atomic_savez(path("history.npz"), **arrays)
    pso_r, rr = res.pso_result, res.refine_result
    wall = {
        "total": time.perf_counter() - t0,
        "tune": res.wall_s,
        "pso_compile": None if pso_r is None else pso_r.compile_time_s,
        "pso_run": None if pso_r is None else pso_r.run_time_s,
        "refine_compile": None if rr is None else rr.compile_time_s,
        "refine_run": None if rr is None else rr.run_time_s,
    }
    files.atomic_write_text(path("summary.md"), _summary(res, table, labels, wall))
    extra = dict(provenance or {})
    seeds = {"pso_key": res.settings["key"], **extra.pop("seeds", {})}
    gains_pso = None if pso_r is None else res.stages["pso"].details["gains_pso"]
    record = provenance_lib.collect(
        {
            **extra,
            "plant": res.problem.plant_name,
            "plant_parameters": res.problem.plant,
            "scenario_labels": labels,
            "tuning": res.settings,
        },
        seeds=seeds,
        wall_times=wall,
        results={
            "best_gains": best,
            "pso_gains": None if gains_pso is None else controllers_lib.gains_to_dict(gains_pso),
            "cost": res.cost.train,
            "cost_pso": res.cost.pso,
            "cost_default_gains": res.cost.table1,
            "cost_x64": res.cost.train_x64,
            "cost_holdout": res.cost.holdout,
            "cost_holdout_se": res.cost.holdout_se,
            "costs": res.cost._asdict(),
            "holdout": res.holdout,
            "selected": res.selected,
            "finalists": list(res.finalists),
            "on_face": res.on_face,
            "per_scenario_cost": res.per_scenario_cost,
            "metrics_first_scenario": table,
            "stages": {
                n: {"accepted": r.accepted, "message": r.message} for n, r in res.stages.items()
            },
            "refine_message": None if rr is None else rr.message,
            "files": sorted([*written, "tune_provenance.json"]),
        },
    )
    provenance_lib.atomic_write_json(path("tune_provenance.json"), record)
    return written
