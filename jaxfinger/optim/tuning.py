"""Gain tuning: `tune` = PSO over a search space, then optional gradient refinement.

The pieces, in the order data flows through them:

    space = tuning.search_space(ctrl)                        # which gains, which box, log flags
    batch = tuning.robust_batch(plant, n_noise_seeds=4)      # B (plant, scenario) pairs
    problem = tuning.make_objective(plant, ctrl, batch, space, aggregate="cvar")
    problem.fitness(x, problem.data)   # x: (dim,) gains -> () aggregate cost over B scenarios
    res = tuning.tune(plant, ctrl, batch, key=jax.random.PRNGKey(0), refine_steps=50)

Robust tuning (paper Sec. 4 tunes on one scenario; Table 2 then sweeps the inertia): the cost of
one gains vector is the aggregate of its costs over a batch of scenarios (`jf.tuning.robust`),
so a PSO iteration costs particles x scenarios rollouts in one XLA program. The batch is data of
the fitness, the same for every particle and iteration (common random numbers); to check that
tuned gains do not overfit the noise, evaluate them on a batch with other seeds
(`robust_batch(..., seed=100)`).

Fair comparison of controllers (`tune_all`): same plant, same batch (same seeds), same budget
(particles x iterations, refinement steps) and the same PSO key for every controller.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import controllers as controllers_lib
from ..controllers.base import Controller
from ..dynamics import plants as plants_lib
from ..dynamics.plants import Plant
from ..io import fingerprint as fingerprint_lib
from ..sim.config import SimConfig
from ..sim.objective import Objective
from . import pso
from .fitness import Fitness, Problem, TuningData, make_objective
from .robust import (
    AGGREGATES,
    DISTURBANCE_KINDS,
    aggregate_costs,
    cvar_weights,
    describe_batch,
    robust_batch,
)
from .space import SearchSpace, as_float_gains, from_gains, search_space, to_gains

__all__ = [
    "AGGREGATES",
    "DISTURBANCE_KINDS",
    "Fitness",
    "Problem",
    "SearchSpace",
    "TuneResult",
    "TuningData",
    "aggregate_costs",
    "as_float_gains",
    "cvar_weights",
    "describe_batch",
    "from_gains",
    "make_objective",
    "robust_batch",
    "search_space",
    "to_gains",
    "tune",
    "tune_all",
]


class TuneResult(NamedTuple):
    """Result of `tune`. Costs are the true (unsmoothed) aggregate objective, floats."""

    gains: Any  # the controller's gains NamedTuple (best found)
    cost: float  # aggregate cost of `gains` (<= cost_pso)
    pso_result: pso.PSOResult
    refine_result: Any  # refine.RefineResult, or None when refine_steps == 0
    cost_default_gains: float  # aggregate cost of controller.default_gains (Table 1)
    cost_pso: float  # aggregate cost of the PSO optimum (before refinement)
    per_scenario_cost: np.ndarray  # (B,) costs of `gains`
    space: SearchSpace
    problem: Problem  # the fitness, its data (base gains, batch) and the nominal plant
    settings: dict  # everything needed to replay the run (JSON-ready)
    cost_start: float = float("nan")  # aggregate cost of the starting (base) gains
    fingerprint: dict | None = None  # {component: digest} stored in the checkpoints


def _optimizer_id(optimizer, dim: int) -> Any:
    """What identifies an optax optimizer: its functions' names and its initial state."""
    if optimizer is None:
        return "default"
    state = optimizer.init(jnp.zeros((dim,)))
    names = [getattr(fn, "__qualname__", repr(fn)) for fn in (optimizer.init, optimizer.update)]
    return {"functions": names, "state": fingerprint_lib.digest(state)}


def run_fingerprint(problem: Problem, pso_settings: dict, refine_settings: dict | None):
    """`{component: digest}` of what defines a tuning run (see `jf.io.fingerprint`).

    Components: `plant` (nominal), `batch` (true plants and scenarios), `objective` (kind,
    weights, window, aggregate, alpha), `config` (the resolved SimConfig), `controller` (name,
    which encodes its options, default gains, bounds), `space`, `base_gains`, `pso` (swarm size,
    iterations, params, bounds mode, key, start), `version` (jaxfinger), and, when given,
    `refine` (steps, learning rate, optimizer, smoothing).
    """
    from .. import __version__

    fit, data = problem.fitness, problem.data
    ctrl = fit.controller
    parts = dict(
        plant=problem.plant,
        batch=data.batch,
        objective={**fit.objective.as_dict(), "aggregate": fit.aggregate, "alpha": fit.alpha},
        config=fit.config.as_dict(),
        controller={
            "name": ctrl.name,
            "default_gains": controllers_lib.gains_to_dict(ctrl.default_gains),
            "bounds": {k: list(b) for k, b in ctrl.bounds.items()},
        },
        space=problem.space.as_dict(),
        base_gains=data.base_gains,
        pso=pso_settings,
        version=__version__,
    )
    if refine_settings is not None:
        parts["refine"] = refine_settings
    return fingerprint_lib.of(**parts)


def _key_list(key) -> list[int]:
    if jnp.issubdtype(jnp.asarray(key).dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    return [int(v) for v in np.asarray(key).ravel()]


@functools.cache
def _gains_cost(fitness: Fitness) -> Callable:
    """`fitness.gains_cost`, one bound method per fitness value (a static argument of refine).

    Bound methods compare their instance by identity; the cache hands equal fitnesses the same
    method object, so refine's compiled step is reused across `tune` calls.
    """
    return fitness.gains_cost


@functools.cache
def _sharded_swarm(fitness: Fitness) -> Callable:
    """`evaluate(x, data)` of a swarm split over all devices (one wrapper per fitness)."""
    from ..scale import sharding

    return sharding.shard_evaluate(jax.vmap(fitness, in_axes=(0, None)))


def tune(
    plant: Plant | str,
    controller: Controller | str,
    scenario_or_batch,
    *,
    key,
    space: SearchSpace | None = None,
    config: SimConfig | None = None,
    objective: Objective | str = "paper",
    aggregate: str = "mean",
    alpha: float = 0.2,
    base_gains=None,
    n_particles: int = 20,
    n_iterations: int = 30,
    params: pso.PSOParams | None = None,
    bounds: str = "reflect",
    refine_steps: int = 0,
    learning_rate: float | None = None,
    optimizer=None,
    smoothing=None,
    progress: bool = False,
    checkpoint_dir: str | os.PathLike | None = None,
    checkpoint_every: int | None = 5,
    resume: bool = False,
    sharded: bool = False,
    callback: Callable[[str, int], Any] | None = None,
    start_candidate: bool = True,
    **settings,
) -> TuneResult:
    """Tune a controller: PSO over the search space, then optional gradient refinement.

    PSO (`jf.pso.minimize`, paper Sec. 4: by default 20 particles, 30 iterations, inertia 0.9 ->
    0.4, c1 = 0.8, c2 = 0.5, log10 search on log-flagged gains) minimises the problem's
    aggregate cost; `refine_steps > 0` then runs `jf.refine.refine` from the PSO optimum, which
    never returns anything worse than its start.

    Args:
      plant: nominal plant or preset name.
      controller: controller or registry name.
      scenario_or_batch: a `Scenario`, a list, or a `ScenarioBatch` (robust tuning).
      key: PRNG key of the PSO (the refinement is deterministic).
      space: search space (default `search_space(controller)`).
      config: a `SimConfig`, or its fields as keywords (`t_final=2.0`, ...).
      objective: a `jf.Objective` or a kind name; `aggregate`, `alpha`, `base_gains`: see
        `make_objective`.
      n_particles, n_iterations, params, bounds: the PSO budget and settings.
      refine_steps: gradient steps after PSO (0: none); `learning_rate`, `optimizer`,
        `smoothing`: see `jf.refine.refine`.
      progress: per-iteration progress lines on stderr.
      checkpoint_dir: directory for `pso.npz` and `refine.npz` checkpoints (written every
        `checkpoint_every` iterations/steps, at the end of each stage, and on Ctrl-C).
      checkpoint_every: checkpoint period (None: only at stage ends and on interrupt).
      resume: continue from the checkpoints in `checkpoint_dir` (fresh start if absent); the
        result equals the uninterrupted run's.
      sharded: evaluate the swarm with `jf.sharding.shard_evaluate` (particles split over all
        devices, each device running its particles x scenarios).
      callback: `callback(stage, count)` after every PSO iteration (`stage="pso"`) and every
        refinement step (`"refine"`); raising `KeyboardInterrupt` in it acts like Ctrl-C.
      start_candidate: particle 0 starts at the base gains (their tuned coordinates clipped into
        the box), so the result is never worse than the start; False: all particles random
        (as before this option existed: reproduces results recorded without it).

    Failure is reported, not hidden: when nothing finite was found, `pso.minimize` warns
    (RuntimeWarning) and `cost` is inf; when the result is worse than the starting gains (only
    possible with `start_candidate=False`, or by rounding), a RuntimeWarning says so and the
    starting gains are returned. Resuming checks the checkpoints' fingerprint
    (`run_fingerprint`): any other problem is a ValueError naming the component that differs.

    Returns:
      `TuneResult`.
    """
    from . import refine as refine_lib  # optax: loaded only when tuning

    plant = plants_lib.get(plant) if isinstance(plant, str) else plant
    controller = controllers_lib.get(controller) if isinstance(controller, str) else controller
    space = search_space(controller) if space is None else space
    controller.validate(
        controller.default_gains if base_gains is None else base_gains,
        n_joints=plants_lib.n_joints(plant),
    )
    if not (isinstance(refine_steps, int) and refine_steps >= 0):
        raise ValueError(f"refine_steps must be an integer >= 0, got {refine_steps!r}")
    if resume and checkpoint_dir is None:
        raise ValueError("resume=True requires checkpoint_dir")
    if checkpoint_dir is not None and os.path.exists(checkpoint_dir):
        if not os.path.isdir(checkpoint_dir):
            raise ValueError(
                f"checkpoint_dir {os.fspath(checkpoint_dir)!r} is a file, not a folder; remove "
                "it or pass another folder (--out)"
            )
    problem = make_objective(
        plant,
        controller,
        scenario_or_batch,
        space,
        config=config,
        objective=objective,
        aggregate=aggregate,
        alpha=alpha,
        base_gains=base_gains,
        **settings,
    )
    fitness, data = problem.fitness, problem.data
    if checkpoint_dir is not None:
        os.makedirs(checkpoint_dir, exist_ok=True)
    pso_path = None if checkpoint_dir is None else os.path.join(checkpoint_dir, "pso.npz")
    refine_path = None if checkpoint_dir is None else os.path.join(checkpoint_dir, "refine.npz")
    pso_callback = None if callback is None else (lambda it, state, row: callback("pso", it))
    # The start is always a candidate: particle 0 begins at the base gains (clipped into the box).
    x_start = (
        None
        if not start_candidate
        else np.clip(
            np.asarray(from_gains(space, data.base_gains), dtype=float),
            np.asarray(space.lower, dtype=float),
            np.asarray(space.upper, dtype=float),
        )
    )
    pso_settings = {
        "n_particles": n_particles,
        "n_iterations": n_iterations,
        "params": {k: float(v) for k, v in (params or pso.PSOParams())._asdict().items()},
        "bounds": bounds,
        "key": _key_list(key),
        "x0": None if x_start is None else x_start.tolist(),
    }
    refine_settings = {
        "refine_steps": refine_steps,
        "learning_rate": learning_rate,
        "optimizer": _optimizer_id(optimizer, space.dim),
        "smoothing": None if smoothing is None else dict(smoothing._asdict()),
    }
    fp_pso = run_fingerprint(problem, pso_settings, None)
    fp_all = run_fingerprint(problem, pso_settings, refine_settings)
    pso_res = pso.minimize(
        None if sharded else fitness,
        np.asarray(space.lower),
        np.asarray(space.upper),
        key=key,
        data=(data,),
        n_particles=n_particles,
        n_iterations=n_iterations,
        params=params,
        scale=np.asarray(space.log, dtype=bool),
        bounds=bounds,
        progress=progress,
        checkpoint_path=pso_path,
        checkpoint_every=checkpoint_every if pso_path is not None else None,
        resume=resume,
        evaluate=_sharded_swarm(fitness) if sharded else None,
        callback=pso_callback,
        x0=x_start,
        fingerprint=fp_pso,
    )
    x_pso = np.asarray(pso_res.best_position)
    gains_pso = to_gains(space, jnp.asarray(x_pso), data.base_gains)
    refine_res = None
    gains = gains_pso
    if refine_steps > 0:
        refine_callback = None if callback is None else (lambda k, info: callback("refine", k))
        refine_res = refine_lib.refine(
            _gains_cost(fitness),
            gains_pso,
            space,
            data=(data.batch,),
            optimizer=optimizer,
            learning_rate=learning_rate,
            n_steps=refine_steps,
            smoothing=smoothing,
            progress=progress,
            checkpoint_path=refine_path,
            checkpoint_every=checkpoint_every if refine_path is not None else None,
            resume=resume,
            callback=refine_callback,
            fingerprint=fp_all,
        )
        gains = refine_res.gains
    # Every reported cost comes from one compiled program (`problem.evaluate`), so they compare
    # to the last bit; PSO's own fitness (a vmapped program) and refine's may differ by rounding.
    per_scenario = problem.evaluate(gains)
    cost = float(aggregate_costs(per_scenario, aggregate, alpha))
    cost_pso = problem.cost_of(gains_pso)
    if refine_res is not None and not cost <= cost_pso:
        gains, per_scenario, cost = gains_pso, problem.evaluate(gains_pso), cost_pso
    cost_start = problem.cost_of(data.base_gains)
    if not cost <= cost_start and np.isfinite(cost_start):
        warnings.warn(
            f"tune: the tuned gains (cost {cost:.6g}) are no better than the starting gains "
            f"(cost {cost_start:.6g}); returning the starting gains",
            RuntimeWarning,
            stacklevel=2,
        )
        gains, per_scenario, cost = data.base_gains, problem.evaluate(data.base_gains), cost_start
    run_settings = {
        "plant_nominal_jbar": np.asarray(plant.jbar).tolist(),
        "controller": controller.name,
        "space": space.as_dict(),
        "n_particles": n_particles,
        "n_iterations": n_iterations,
        "pso_params": {k: float(v) for k, v in (params or pso.PSOParams())._asdict().items()},
        "bounds": bounds,
        "key": _key_list(key),
        "refine_steps": refine_steps,
        "learning_rate": learning_rate,
        "smoothing": None if smoothing is None else dict(smoothing._asdict()),
        "sharded": sharded,
        "n_devices": len(jax.devices()) if sharded else 1,
        "base_gains": controllers_lib.gains_to_dict(data.base_gains),
        "jax_enable_x64": bool(jax.config.jax_enable_x64),
        **problem.settings(),
    }
    return TuneResult(
        gains=gains,
        cost=cost,
        pso_result=pso_res,
        refine_result=refine_res,
        cost_default_gains=problem.cost_of(controller.default_gains),
        cost_pso=cost_pso,
        per_scenario_cost=per_scenario,
        space=space,
        problem=problem,
        settings=run_settings,
        cost_start=cost_start,
        fingerprint=fp_all,
    )


def tune_all(
    plant: Plant,
    controller_names: Sequence[str],
    scenario_or_batch,
    *,
    key,
    **kwargs,
) -> dict[str, TuneResult]:
    """Tune several controllers fairly: same plant, batch (seeds), budget and PSO key.

    Args:
      plant: nominal plant.
      controller_names: registry names (e.g. `jf.controllers.PAPER_CONTROLLERS`).
      scenario_or_batch: shared by all.
      key: the same PSO key for every controller.
      **kwargs: passed to `tune` (budget, objective, ...); `space` is per-controller default.

    Returns:
      `{name: TuneResult}`.
    """
    if "space" in kwargs:
        raise ValueError("tune_all uses each controller's default search space; drop `space`")
    return {
        name: tune(plant, name, scenario_or_batch, key=key, **kwargs) for name in controller_names
    }
