"""The `reproduce` runner: every experiment, then figures, tables, claims and provenance.

`reproduce` plans and simulates the experiments of `specs` (`run`), analyses them (`analysis`),
runs the PSO experiment and its tuned rows (`pso`, `tuned`) and our equal-effort comparison of
the four controllers (`equal_effort`), draws the figures
(`jaxfinger.plotting`) and writes `tables.md`, one CSV per table, `claims.md` and
`provenance.json`, each file atomically.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any, NamedTuple, TextIO

import jax.numpy as jnp
import numpy as np

from ..controllers.base import gains_to_dict
from ..dynamics import models, plants
from ..dynamics.plants import Plant
from ..io import files, provenance
from ..sim import rollout
from .analysis import Results, analyse, smoothed_disturbance
from .claims import Claim, claims, claims_markdown
from .equal_effort import EqualEffort, run_equal_effort
from .equal_effort import markdown as equal_effort_markdown
from .formatting import table_csv
from .pso import run_pso
from .rules import claim_rules
from .run import execute, plan
from .specs import (
    EXPERIMENTS,
    FIG08,
    FIG09,
    FIG10,
    GAUSSIAN,
    INITIAL_ERROR,
    J_LIU,
    NFTSM,
    NFTSM_PSO,
    PAPER_OPTIMUM,
    PAPER_SPECS,
    SINE,
    STEP_SCALED,
    STEP_UNSCALED,
    TABLE2,
    TUNED_EXPERIMENTS,
    ControllerSpec,
    Run,
    ScenarioSpec,
    Settings,
    seeds_of,
    settings,
    step_value_for,
)
from .tables import pso_table, tables_markdown
from .tendon_behaviour import tendon_claims_note, tendon_markdown, tendon_table
from .tuned import add_tuned_rows, tuned_status

# The figures every reproduction draws (Figs. 5-6 only when the PSO experiment ran).
FIGURES = (
    "fig07_tracking.png",
    "fig08_step_disturbance.png",
    "fig09_sine_disturbance.png",
    "fig10_gaussian_disturbance.png",
    "fig11_torque.png",
)

# Fig. 6 axis labels of the tuned NDO-NFTSM gains, with units.
PSO_AXIS_LABELS = {"beta": r"$\beta$", "k1": r"$k_1$ (1/s)", "K": r"$K$ (1/s)"}


class Reproduction(NamedTuple):
    """What `reproduce` returns: results, claims, the paths written and the provenance."""

    results: Results
    claims: list[Claim]
    files: list[str]
    provenance: dict[str, Any]
    equal_effort: EqualEffort | None = None  # ours: the controllers tuned with equal effort


def _controller_record(spec: ControllerSpec) -> dict[str, Any]:
    ctrl = spec.build()
    return {
        "label": spec.label,
        "name": spec.name,
        "registry_name": ctrl.name,
        "options": dict(spec.options),
        "gains": gains_to_dict(ctrl.default_gains),
    }


def _scenario_record(spec: ScenarioSpec, plant: Plant, seed: int) -> dict[str, Any]:
    return {
        "label": spec.label,
        "preset": spec.preset,
        "kwargs": dict(spec.kwargs),
        "scale_to_plant": spec.scale_to_plant,
        "resolved_first_seed": spec.build(plant, seed=seed),
    }


def reproduce(
    out_dir: str | os.PathLike,
    s: Settings | None = None,
    *,
    stream: TextIO | None = None,
    command: list[str] | None = None,
    pso: bool | None = None,
    written: list[str] | None = None,
    equal_effort: bool | None = None,
) -> Reproduction:
    """Run every experiment and write figures, tables (md + csv), claims and provenance.

    Args:
      out_dir: output folder (created).
      s: settings (default `settings()`); `settings(quick=True)` for a short run.
      stream: where the progress lines go (default `sys.stderr`).
      command: command line recorded in the provenance.
      pso: run the PSO experiment (Figs. 5-6, `pso.run_pso`), then its best gains on the
        Table 2 and Table 3 scenarios (`tuned.add_tuned_rows`); default: yes except for quick
        runs (PSO takes longer than the whole quick reproduction).
      written: optional list that receives the path of every file as soon as it is written
        (so a caller can list the files of an interrupted run in its manifest).
      equal_effort: tune the four controllers with equal effort and compare them on held-out
        seeds (`equal_effort.run_equal_effort`, ours, not the paper's; `table_equal_effort.csv`
        and a `tables.md` section); default: yes except for quick runs.

    Returns:
      A `Reproduction` with the results, the claims, the written paths and the provenance.
    """
    from .. import plotting  # matplotlib only when figures are drawn

    s = settings() if s is None else s
    stream = sys.stderr if stream is None else stream
    t_start = time.perf_counter()

    def log(msg):
        print(f"reproduce: {msg}", file=stream, flush=True)

    out_dir = files.check_writable_dir(out_dir)
    plant = plants.get(s.plant)
    seeds = seeds_of(s)
    cfg = rollout.simulation_config(
        plant,
        t_final=s.t_final,
        dt=s.dt,
        integrator=s.integrator,
        inertia_scales=TABLE2.inertia_scales,
    )
    log(
        f"plant {s.plant}, {s.t_final:g} s, dt {s.dt:g} s, {s.integrator} x {cfg.substeps}, "
        f"seeds {list(seeds)}, dtype {jnp.result_type(plant.jbar)}"
    )
    groups = plan(EXPERIMENTS, seeds)
    trajectories, wall = execute(plant, groups, cfg, log=log)
    res = analyse(trajectories, s, plant, cfg, log=log)

    written = [] if written is None else written

    def write_text(name, text):
        path = os.path.join(out_dir, name)
        files.atomic_write_text(path, text)
        written.append(path)

    colors = {spec.label: plotting.controller_color(spec.build().name) for spec in PAPER_SPECS}
    joint_note = "" if plants.n_joints(plant) == 1 else " (joint 1)"
    step = float(np.max(step_value_for(plant)))

    def figure(name, make):
        t0 = time.perf_counter()
        path = os.path.join(out_dir, name)
        plotting.save_figure(make(), path)
        written.append(path)
        wall[name] = time.perf_counter() - t0
        log(f"{name[:-4]}: {wall[name]:.1f} s")

    first = s.seed
    fig7 = {spec.label: trajectories[Run(spec, INITIAL_ERROR, 1.0, first)] for spec in PAPER_SPECS}
    figure(
        "fig07_tracking.png",
        lambda: plotting.tracking_figure(
            fig7,
            colors=colors,
            title=f"Fig. 7: sin(t) tracking from a 1 rad initial error, {s.plant}{joint_note}, "
            f"Gaussian noise (seed {first})",
            inset_window=(0.0, 0.5),
            inset_loc="upper right" if s.t_final > 3.5 else "lower right",
        ),
    )
    for exp, scen, what in (
        (FIG08, STEP_SCALED, f"step {step:.3g} N m = -5 N m x Jbar/J_liu (scaled to the plant)"),
        (FIG09, SINE, "0.05 sin(t) N m"),
        (FIG10, GAUSSIAN, f"Gaussian noise, var 0.01 N^2 m^2, 0.1 s hold (seed {first})"),
    ):
        traj = trajectories[Run(NFTSM, scen, 1.0, first)]
        d_s, dh_s = smoothed_disturbance(traj)
        caption = None
        if exp is FIG08:
            raw = res.summaries["disturbances"][STEP_UNSCALED]
            caption = (
                "The paper's -5 N m is "
                f"{5.0 / float(np.max(np.asarray(plant.torque_limit))):.1f}x this plant's torque "
                "limit: unscaled, the rollout "
                + (f"diverges (t = {raw['t_diverged_s']:.2f} s)." if raw["diverged"] else "holds.")
            )
        figure(
            f"{exp.name}.png",
            lambda traj=traj, exp=exp, what=what, d_s=d_s, dh_s=dh_s, caption=caption: (
                plotting.disturbance_figure(
                    traj,
                    title=f"{exp.paper}: NDO-NFTSM under {what}, {s.plant}{joint_note}",
                    color=colors[NFTSM.label],
                    smoothed={"$d$, 50 ms\naverage": d_s, r"$\hat d$, 50 ms" "\naverage": dh_s},
                    caption=caption,
                )
            ),
        )
    chat = {
        spec.label: res.summaries["transient"][spec.name]["chattering_index_Nm"]
        for spec in PAPER_SPECS
    }
    figure(
        "fig11_torque.png",
        lambda: plotting.torque_figure(
            fig7,
            colors=colors,
            legend_suffix={k: f"chattering index {v:.3g} N m" for k, v in chat.items()},
            limit=float(np.max(np.asarray(plant.torque_limit))),
            title=f"Fig. 11: joint torque, Fig. 7 runs, {s.plant}{joint_note}",
        ),
    )

    if models.is_tendon(plant):  # ours: what the tendons and stops did in the Fig. 7 runs
        tendon_runs = {
            **fig7,
            "NDO-NFTSM, -5 N m step": trajectories[Run(NFTSM, STEP_UNSCALED, 1.0, first)],
        }
        figure(
            "fig_tendons.png",
            lambda: plotting.tension_figure(
                tendon_runs,
                f_min=float(np.min(np.asarray(plant.f_min))),
                f_max=float(np.max(np.asarray(plant.f_max))),
                q_min=float(np.asarray(plant.q_min)[0]),
                q_max=float(np.asarray(plant.q_max)[0]),
                colors={**colors, "NDO-NFTSM, -5 N m step": colors[NFTSM.label]},
                title=f"Ours: tendons of {s.plant}{joint_note}, Fig. 7 runs and a -5 N m step",
            ),
        )

    t0 = time.perf_counter()
    pso_on = (not s.quick) if pso is None else bool(pso)
    pso, pso_status = run_pso(plant, s, pso_on)
    if pso is not None:
        figure(
            "fig05_pso_fitness.png",
            lambda: plotting.fitness_figure(
                pso.best_fitness_history,
                pso.mean_fitness_history,
                title=f"Fig. 5: PSO fitness of NDO-NFTSM on {s.plant}",
                ylabel="eq. (38) cost J (w1 = 0.999, w2 = 0.001)",
            ),
        )
        figure(
            "fig06_pso_parameters.png",
            lambda: plotting.parameters_figure(
                pso.names,
                pso.position_history,
                title=f"Fig. 6: PSO best parameters on {s.plant}",
                labels=PSO_AXIS_LABELS,
                reference={k: v for k, v in PAPER_OPTIMUM.items() if k in pso.names},
                reference_label="paper's optimum (its plant)",
            ),
        )
    wall["pso"] = time.perf_counter() - t0
    log(f"pso: {pso_status}")
    t0 = time.perf_counter()
    res, tuned_wall = add_tuned_rows(res, pso, pso_status, log=log)
    wall.update(tuned_wall)
    wall["pso-tuned rows"] = time.perf_counter() - t0
    log(f"pso-tuned rows: {tuned_status(res)}")
    t0 = time.perf_counter()
    ee_on = (not s.quick) if equal_effort is None else bool(equal_effort)
    ee, ee_status = run_equal_effort(plant, s, ee_on, log=log)
    if ee is not None:
        wall.update({f"equal effort: {k}": v for k, v in ee.wall.items()})
    wall["equal effort"] = time.perf_counter() - t0
    log(f"equal effort: {ee_status}")

    t0 = time.perf_counter()
    cl = claims(res, pso, pso_status)
    tendon_tb = tendon_table(trajectories)  # None unless the plant is a tendon-level finger
    extra = [*([pso_table(pso)] if pso is not None else []), *([ee.table] if ee else [])]
    extra += [tendon_tb] if tendon_tb is not None else []
    for tb in [*res.tables.values(), *extra]:
        write_text(f"{tb.name}.csv", table_csv(tb))
    write_text(
        "tables.md",
        tables_markdown(res, pso_status, pso, equal_effort_markdown(ee, ee_status))
        + tendon_markdown(tendon_tb),
    )
    write_text("claims.md", claims_markdown(cl, res, pso_status) + tendon_claims_note(tendon_tb))
    wall["tables and claims"] = time.perf_counter() - t0
    log(f"tables and claims: {wall['tables and claims']:.1f} s")
    wall["total"] = time.perf_counter() - t_start

    record = provenance.collect(
        {
            "settings": s,
            "plant_name": s.plant,
            "plant": plant,
            "dtype": str(jnp.result_type(plant.jbar)),
            "config": cfg,
            "model": "rigid" if cfg.rigid else "flexible",
            "step_disturbance_scaled_Nm": step_value_for(plant),
            "J_liu": J_LIU,
            "controllers": [_controller_record(c) for c in groups],
            "scenarios": [
                _scenario_record(sc, plant, s.seed)
                for sc in dict.fromkeys(sc for e in EXPERIMENTS for sc in e.scenarios)
            ],
            "experiments": {e.name: e for e in EXPERIMENTS},
            "claim_rules": claim_rules(),
            "equal_effort": {"status": ee_status, **(ee.provenance if ee else {})},
            "pso": {
                "status": pso_status,
                "provenance": None if pso is None else pso.provenance,
                "tuned_rows": {
                    "status": tuned_status(res),
                    "controller": NFTSM_PSO.label,
                    "gains": res.summaries.get("tuned", {}).get("all_gains"),
                    "experiments": {e.name: e for e in TUNED_EXPERIMENTS},
                },
            },
        },
        seeds=list(seeds),
        wall_times=wall,
        command=command,
        files=[os.path.basename(f) for f in written],
        verdicts={c.number: c.verdict for c in cl},
    )
    path = os.path.join(out_dir, "provenance.json")
    provenance.atomic_write_json(path, record)
    written.append(path)
    log(f"done in {wall['total']:.1f} s -> {out_dir}")
    return Reproduction(res, cl, written, record, ee)
