"""The end of a tuning run: choose the result, cost it, report it on the held-out seeds.

Every reported training cost comes from one compiled program (`Evaluator.evaluate`), so they
compare to the last bit; PSO's own fitness (a vmapped program) and refinement's may differ by
rounding. The result is never worse than the start: when it is (only possible without PSO's
start candidate and finalists, or by rounding), a RuntimeWarning says so and the start comes
back.
"""

from __future__ import annotations

import time
import warnings

import jax
import numpy as np

from .. import controllers as controllers_lib
from ..sim.batch import batch_size
from . import holdout as holdout_lib
from .result import Costs, TuneResult
from .robust import aggregate_costs
from .run_fingerprint import run_fingerprint
from .space import from_gains, on_faces
from .stage_base import key_list, sort_key
from .stages import PSO, Refine

__all__ = ["finish"]


def _selected(stages, reports) -> str:
    """The label of the result: the last stage that replaced its start."""
    label = "start"
    for stage in stages:
        r = reports[stage.name]
        if isinstance(stage, PSO):
            label = r.details["selected"]
        elif r.accepted:
            label = "refined" if isinstance(stage, Refine) else stage.name
    return label


def finish(problem, stages, reports, training, hold_b, settings, seeds, key, n_devices, run, t0):
    """The `TuneResult` of stages run (see the module docstring)."""
    last = stages[-1].name
    gains, selected = reports[last].gains, _selected(stages, reports)
    pso_stage = next((s for s in stages if isinstance(s, PSO)), None)
    n_final = 0 if pso_stage is None else pso_stage.finalists
    gains_pso = None if pso_stage is None else reports[pso_stage.name].details["gains_pso"]
    per_scenario = training.evaluate(gains)
    f = training.fitness
    cost = float(aggregate_costs(per_scenario, f.aggregate, f.alpha))
    cost_pso = float("nan") if gains_pso is None else training.cost_of(gains_pso)
    refined = any(isinstance(s, Refine) for s in stages)
    if gains_pso is not None and n_final == 0 and refined and not cost <= cost_pso:
        gains, per_scenario, cost, selected = (
            gains_pso,
            training.evaluate(gains_pso),
            cost_pso,
            "pso",
        )
    base = problem.base_gains
    cost_start = training.cost_of(base)
    candidates = () if pso_stage is None else reports[pso_stage.name].details["finalists"]
    if n_final > 0:
        by_label = {c["label"]: c["cost_x64"] for c in candidates}
        if selected == "start" and sort_key(by_label["pso"]) > sort_key(by_label["start"]):
            warnings.warn(
                f"tune: the tuned gains (float64 cost {by_label['pso']:.6g}) are no better than "
                f"the starting gains (float64 cost {by_label['start']:.6g}); returning the "
                "starting gains",
                RuntimeWarning,
                stacklevel=3,
            )
    elif not cost <= cost_start and np.isfinite(cost_start):
        warnings.warn(
            f"tune: the tuned gains (cost {cost:.6g}) are no better than the starting gains "
            f"(cost {cost_start:.6g}); returning the starting gains",
            RuntimeWarning,
            stacklevel=3,
        )
        gains, per_scenario, cost, selected = base, training.evaluate(base), cost_start, "start"
    if n_final > 0 and any(c["label"] == selected for c in candidates):
        cost_x64 = next(c["cost_x64"] for c in candidates if c["label"] == selected)
    elif n_final == 0 and selected in ("pso", "start"):
        cost_x64 = training.cost_of_x64(gains) if jax.config.jax_enable_x64 else float("nan")
    else:
        cost_x64 = training.cost_of_x64(gains)
    holdout = _holdout(problem, reports, training, hold_b, gains, run)
    res_settings = _run_settings(problem, stages, reports, training, settings, seeds, key)
    res_settings.update({"sharded": n_devices > 1, "n_devices": n_devices})
    fp_settings = {s.name: settings[s.name] for s in stages}
    res = TuneResult(
        gains=gains,
        cost=Costs(
            train=cost,
            train_x64=float(cost_x64),
            holdout=float("nan") if holdout is None else holdout["final"]["cost"],
            holdout_se=float("nan") if holdout is None else holdout["final"]["se"],
            start=cost_start,
            table1=training.cost_of(problem.controller.default_gains),
            pso=cost_pso,
        ),
        stages=reports,
        problem=problem,
        training=training,
        selected=selected,
        per_scenario_cost=per_scenario,
        holdout=holdout,
        on_face=on_faces(training.space, np.asarray(from_gains(training.space, gains))),
        settings=res_settings,
        fingerprint=run_fingerprint(training, fp_settings),
        n_training=int(batch_size(training.batch)),
        n_holdout=0 if hold_b is None else int(batch_size(hold_b)),
        wall_s=time.perf_counter() - t0,
    )
    run.phase(f"tune: done in {res.wall_s:.1f} s; result {selected}")
    return res


def _holdout(problem, reports, training, hold_b, gains, run) -> dict | None:
    """`{label: {"cost", "se"}}` of Table 1, the start, each stage's candidates and the result."""
    if hold_b is None:
        return None
    hold = problem.evaluator(hold_b, config=training.config)
    labelled = {"table1": problem.controller.default_gains, "start": problem.base_gains}
    for r in reports.values():
        labelled.update(r.candidates)
    labelled["final"] = gains
    run.phase(f"tune: {len(labelled)} gain sets on {batch_size(hold_b)} held-out scenario(s)")
    f = hold.fitness
    out = {}
    for label, g in labelled.items():
        c = hold.evaluate(g)
        out[label] = {
            "cost": float(aggregate_costs(c, f.aggregate, f.alpha)),
            "se": holdout_lib.standard_error(c, f.aggregate, f.alpha),
        }
    return out


def _run_settings(problem, stages, reports, training, settings, seeds, key) -> dict:
    """Everything needed to replay the run (JSON-ready)."""
    pso_s = next((settings[s.name] for s in stages if isinstance(s, PSO)), None)
    ref = next((s for s in stages if isinstance(s, Refine)), None)
    rr = None if ref is None else reports[ref.name].result
    out = {
        "plant_nominal_jbar": np.asarray(problem.plant.jbar).tolist(),
        "controller": problem.controller.name,
        "space": training.space.as_dict(),
        "stages": [s.name for s in stages],
        "key": key_list(key),
        "base_gains": controllers_lib.gains_to_dict(problem.base_gains),
        "jax_enable_x64": bool(jax.config.jax_enable_x64),
        **training.settings(),
        "seeds": seeds.as_dict(),
        "refine_steps": 0 if ref is None else ref.n_steps,
        "seed_streams": "training/validation/holdout keys: jf.optim.holdout (disjoint, checked)",
    }
    pso_stage = next((s for s in stages if isinstance(s, PSO)), None)
    val = next((settings[s.name]["validation_seeds"] for s in stages if isinstance(s, Refine)), 0)
    out.update(
        noise_seeds=seeds.train,
        holdout_seeds=seeds.holdout,
        validation_seeds=val,
        finalists=0 if pso_stage is None else pso_stage.finalists,
    )
    if pso_s is not None:
        out.update(
            n_particles=pso_s["n_particles"],
            n_iterations=pso_s["n_iterations"],
            pso_params=pso_s["params"],
            bounds=pso_s["bounds"],
        )
    for s in stages:
        out[f"stage_{s.name}"] = settings[s.name]
    if ref is not None:  # rr is None where the stage was skipped
        out.update(
            gradient="skipped" if rr is None else rr.gradient,
            gradient_requested=ref.gradient.kind,
            optimizer="skipped" if rr is None else rr.optimizer,
            parametrization=ref.box,
            learning_rate=settings[ref.name]["learning_rate"],
        )
    return out
