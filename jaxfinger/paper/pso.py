"""The paper's PSO tuning of NDO-NFTSM (Sec. 4, Figs. 5-6) on our plant: data, figures, report.

`pso_experiment` runs it and returns a JSON-ready dict (also what `jaxfinger tune` builds on);
`run_pso` is the reproduction's step: `pso_for_reproduction` under a `Settings`, the dict
read into a `PSOOutcome` (Figs. 5-6, claim 5, the PSO-tuned table rows), and a status in words.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from typing import Any, NamedTuple

import jax
import numpy as np

from .. import controllers as controllers_lib
from ..dynamics import plants as plants_lib
from ..dynamics.plants import Plant
from ..io import provenance
from ..optim.problem import Problem
from ..optim.pso import PAPER_PARAMS
from ..optim.run_control import RunControl
from ..optim.seeds import Seeds
from ..optim.space import as_float_gains, to_gains
from ..optim.stages import PSO, Autodiff, Refine
from ..optim.tuning import search_space, tune
from ..sim import rollout, scenarios
from ..sim.config import SimConfig
from .specs import PAPER_OPTIMUM, Settings


@dataclasses.dataclass(frozen=True)
class _ExperimentSettings:
    n_particles: int
    n_iterations: int
    t_final: float
    refine_steps: int


def _experiment_settings(quick: bool) -> _ExperimentSettings:
    if quick:
        return _ExperimentSettings(n_particles=6, n_iterations=4, t_final=1.0, refine_steps=3)
    return _ExperimentSettings(n_particles=20, n_iterations=30, t_final=6.0, refine_steps=60)


def pso_experiment(
    plant: Plant | None = None,
    *,
    quick: bool = False,
    seed: int = 0,
    refine_steps: int | None = None,
    progress: bool = False,
) -> dict:
    """The paper's PSO tuning of NDO-NFTSM (Sec. 4, Figs. 5-6) on our plant, as data.

    Settings: 20 particles, 30 iterations, inertia 0.9 -> 0.4, c1 = 0.8, c2 = 0.5 (the paper's),
    tuning `beta, k1, K` on the Table 3 scenario (`gaussian_noise(seed)`, 6 s, 1 ms, RK4) with
    the eq. (38) cost (`w1 = 0.999`, `w2 = 0.001`, ASSUMPTION). Then gradient refinement
    (Adam 1e-2 in the logit reparametrisation, `refine_steps`, annealing the reaching boundary
    layer `phi` from 0.01 rad to its true value 0). `quick`: 6 particles, 4 iterations, 1 s,
    3 refinement steps (a smoke test of the pipeline, not a result).

    Args:
      plant: default `jf.plants.finger()`.
      quick: shrink the settings.
      seed: noise seed of the scenario and PSO key `PRNGKey(seed)`.
      refine_steps: override the refinement budget.
      progress: progress lines on stderr.

    Returns:
      JSON-ready dict: `settings`, `names`, `history` (`best_fitness`, `mean_fitness` per
      iteration, `best_position` per iteration), `best_gains`, `refined_gains`,
      `paper_optimum`, `cost_table1`, `cost_tuned`, `cost_refined`, `metrics` (MSE/MAE of the
      Table 1, tuned and refined gains), `compile_time_s`, `run_time_s` (PSO), `refine_*`
      times. Draw Figs. 5-6 with `plot_pso_experiment`.
    """
    from ..optim import refine as refine_lib
    from ..sim import metrics

    plant = plants_lib.finger() if plant is None else plant
    cfg = _experiment_settings(quick)
    steps = cfg.refine_steps if refine_steps is None else int(refine_steps)
    ctrl = controllers_lib.get("ndo_nftsm")
    scen = scenarios.gaussian_noise(seed=seed)
    smoothing = refine_lib.Smoothing(gain="phi", start=0.01, fraction=0.7)
    problem = Problem(
        plant,
        ctrl,
        scen,
        config=SimConfig(t_final=cfg.t_final),
        # The box the reproduction was made in (not the controller's default, widened
        # later): beta [1e-3, 1], k1 [1, 100], K [5, 500], log10.
        space=search_space(
            ctrl, bounds={"beta": (1e-3, 1.0), "k1": (1.0, 100.0), "K": (5.0, 500.0)}
        ),
    )
    # The paper's PSO: its c1, c2 and inertia, a uniformly random initial swarm, PSO's own best.
    stages = [
        PSO(cfg.n_particles, cfg.n_iterations, PAPER_PARAMS, start_candidate=False, finalists=0)
    ]
    if steps > 0:
        stages.append(
            Refine(
                n_steps=steps,
                gradient=Autodiff(),
                box="logit",
                learning_rate=1e-2,
                smoothing=smoothing,
                when="always",
            )
        )
    # The paper's single-seed tuning: one noise seed, no held-out or validation seeds.
    res = tune(
        problem,
        tuple(stages),
        Seeds(train=1, validation=0, holdout=0),
        key=jax.random.PRNGKey(seed),
        run=RunControl(progress=progress),
    )
    hist = res.pso_result.history
    names = list(res.space.names)

    def gains_dict(g):
        return {n: float(np.asarray(getattr(g, n))) for n in names}

    pso_gains = to_gains(res.space, res.pso_result.best_position, res.problem.base_gains)
    table = {}
    for label, g in (("table1", ctrl.default_gains), ("tuned", pso_gains), ("refined", res.gains)):
        traj = rollout.simulate(plant, ctrl, as_float_gains(g), scen, t_final=cfg.t_final)
        table[label] = {
            "mse": float(metrics.mse(traj)),
            "mae": float(metrics.mae(traj)),
            "paper_cost": float(metrics.paper_cost(traj)),
            "chattering_index": float(metrics.chattering_index(traj)),
            "diverged": bool(traj.diverged),
        }
    rr = res.refine_result
    return {
        "settings": {
            **res.settings,
            "quick": quick,
            "seed": seed,
            "scenario": "gaussian_noise",
            "smoothing": dict(smoothing._asdict()),
        },
        "names": names,
        "history": {
            "best_fitness": np.asarray(hist.best_fitness).tolist(),
            "mean_fitness": np.asarray(hist.mean_fitness).tolist(),
            "best_position": np.asarray(hist.best_position).tolist(),
        },
        "best_gains": gains_dict(pso_gains),
        "refined_gains": gains_dict(res.gains),
        "paper_optimum": dict(PAPER_OPTIMUM),
        "cost_table1": res.cost_default_gains,
        "cost_tuned": res.cost_pso,
        "cost_refined": res.cost.train,
        "metrics": table,
        "compile_time_s": res.pso_result.compile_time_s,
        "run_time_s": res.pso_result.run_time_s,
        "refine_compile_time_s": None if rr is None else rr.compile_time_s,
        "refine_run_time_s": None if rr is None else rr.run_time_s,
        "refine_message": None if rr is None else rr.message,
    }


def plot_pso_experiment(result: dict, directory: str | os.PathLike) -> list[str]:
    """Draw Fig. 5 (`fig05_pso_fitness.png`) and Fig. 6 (`fig06_pso_parameters.png`).

    Args:
      result: the dict of `pso_experiment`.
      directory: output directory (created if needed).

    Returns:
      The paths written.
    """
    from ..plotting import tuning as tuning_plots

    os.makedirs(directory, exist_ok=True)
    hist = result["history"]
    p5 = os.path.join(directory, "fig05_pso_fitness.png")
    p6 = os.path.join(directory, "fig06_pso_parameters.png")
    tuning_plots.plot_fitness(hist["best_fitness"], hist["mean_fitness"], p5)
    tuning_plots.plot_parameters(
        result["names"], hist["best_position"], p6, reference=result.get("paper_optimum")
    )
    return [p5, p6]


# --- the reproduction's PSO step ----------------------------------------------------------------


class PSOOutcome(NamedTuple):
    """What the PSO experiment hands back to the report (Figs. 5-6, claim 5)."""

    best_gains: dict[str, float]
    best_fitness: float
    best_fitness_history: np.ndarray  # (n_iterations,)
    mean_fitness_history: np.ndarray  # (n_iterations,)
    position_history: np.ndarray  # (n_iterations, n_params) best position per iteration
    names: tuple[str, ...]  # parameter names, the columns of position_history
    description: str  # settings in words (swarm, iterations, objective, seed)
    provenance: dict[str, Any]
    table1_fitness: float = math.nan  # the same objective at the Table 1 gains


def pso_outcome(result: Mapping[str, Any]) -> PSOOutcome:
    """A `PSOOutcome` from the JSON-ready dict of `pso_experiment`."""
    hist = result["history"]
    st = result.get("settings", {})
    words = ", ".join(
        f"{k} {st[k]}" for k in ("n_particles", "n_iterations", "t_final", "objective") if k in st
    )
    return PSOOutcome(
        best_gains={k: float(v) for k, v in result["best_gains"].items()},
        best_fitness=float(np.asarray(hist["best_fitness"], dtype=float)[-1]),
        best_fitness_history=np.asarray(hist["best_fitness"], dtype=float),
        mean_fitness_history=np.asarray(hist["mean_fitness"], dtype=float),
        position_history=np.asarray(hist["best_position"], dtype=float),
        names=tuple(result["names"]),
        description=f"NDO-NFTSM, Table 3 scenario; {words}" if words else "NDO-NFTSM",
        provenance=provenance.to_jsonable(dict(result)),
        table1_fitness=float(result.get("cost_table1", math.nan)),
    )


def pso_for_reproduction(plant: Plant, s: Settings) -> PSOOutcome:
    """Paper Figs. 5-6: PSO tuning of NDO-NFTSM's (beta, k1, K) under a reproduction's settings.

    PSO only (the paper's method): `refine_steps=0`, so the reproduction's wall time stays
    bounded; `jaxfinger tune` runs the refinement.
    """
    result = pso_experiment(plant, quick=s.quick, seed=s.seed, refine_steps=0)
    return pso_outcome(result)


def run_pso(plant: Plant, s: Settings, enabled: bool) -> tuple[PSOOutcome | None, str]:
    """`pso_for_reproduction` if `enabled`, and its status in words ("run (...)"/"not run (why)").

    A failure is reported in the status rather than raised, so the report still comes out.
    """
    if not enabled:
        return None, "not run (skipped: --quick without --pso, or --no-pso)"
    try:
        outcome = pso_for_reproduction(plant, s)
    except Exception as err:  # a failing optional step must not sink the whole report
        return None, f"not run (pso_experiment failed: {type(err).__name__}: {err})"
    n = outcome.best_fitness_history.size
    return outcome, f"run ({n} iterations, {outcome.description})"
