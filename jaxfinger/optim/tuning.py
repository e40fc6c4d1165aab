"""Gain tuning: a `Problem`, stages run in order (PSO, then refinement), seeds, run control.

    problem = jf.Problem(plant, "ndo_nftsm", jf.scenarios.gaussian_noise())
    res = jf.tune(problem, key=jax.random.PRNGKey(0))                 # PSO, then Refine
    res = jf.tune(problem, (jf.PSO(n_particles=40),), jf.Seeds.single(), key=key,
                  run=jf.RunControl(checkpoint_dir="ckpt", resume=True))

Robust by default (docs/tuning.md): a single noisy scenario is tuned over 8 noise seeds
(common random numbers: every particle sees the same ones), PSO's result is chosen among its
finalists re-evaluated alone in float64, refinement accepts its iterate on validation seeds
above the paired noise floor, and the result is reported on 16 held-out seeds from a disjoint
key stream (`jf.optim.holdout`). `jf.Seeds.single()` is the paper's single-seed tuning.

Fair comparison of controllers (`tune_all`): the same stages, seeds and key for every problem.
The keyword form of the 0.1 series, `tune(plant, controller, scenario, key=..., n_particles=...)`,
still works and warns (`DeprecationWarning`) with the new form.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import time
from collections.abc import Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from .. import controllers as controllers_lib
from ..controllers.base import Controller
from ..sim.batch import batch_size
from .aggregates import CVaR, Mean, Worst
from .fitness import Evaluator, Fitness, TuningData, make_objective
from .legacy import legacy_parts
from .problem import Problem
from .result import Costs, TuneResult
from .robust import (
    AGGREGATES,
    DISTURBANCE_KINDS,
    aggregate_costs,
    cvar_weights,
    describe_batch,
    robust_batch,
)
from .run_control import RunControl
from .run_fingerprint import run_fingerprint
from .seeds import DEFAULT_HOLDOUT, DEFAULT_TRAIN, DEFAULT_VALIDATION, Seeds
from .selection import finish
from .space import (
    SearchSpace,
    as_float_gains,
    from_gains,
    on_faces,
    search_space,
    to_gains,
)
from .stages import (
    DEFAULT_FINALISTS,
    DEFAULT_LEARNING_RATE,
    DEFAULT_PSO_PARAMS,
    PSO,
    Refine,
    StageContext,
    StageReport,
    run_stage,
)

__all__ = [
    "AGGREGATES",
    "CVaR",
    "Costs",
    "DEFAULT_FINALISTS",
    "DEFAULT_HOLDOUT_SEEDS",
    "DEFAULT_LEARNING_RATE",
    "DEFAULT_NOISE_SEEDS",
    "DEFAULT_PSO_PARAMS",
    "DEFAULT_VALIDATION_SEEDS",
    "DISTURBANCE_KINDS",
    "Evaluator",
    "Fitness",
    "Mean",
    "NFTSM_BOUNDARY_LAYER",
    "Problem",
    "RunControl",
    "SearchSpace",
    "Seeds",
    "TuneResult",
    "TuningData",
    "Worst",
    "aggregate_costs",
    "as_float_gains",
    "boundary_layer_gains",
    "cvar_weights",
    "describe_batch",
    "from_gains",
    "make_objective",
    "on_faces",
    "robust_batch",
    "run_fingerprint",
    "search_space",
    "to_gains",
    "tune",
    "tune_all",
]

DEFAULT_NOISE_SEEDS = DEFAULT_TRAIN
DEFAULT_HOLDOUT_SEEDS = DEFAULT_HOLDOUT
DEFAULT_VALIDATION_SEEDS = DEFAULT_VALIDATION
#: Boundary layer of the NDO-NFTSM reaching term for the "boundary-layer" preset (s units of the
#: sliding variable; `sgn` -> `tanh(s / phi)`). Source: docs/tuning.md "NFTSM boundary layer"
#: (eq. 38 cost 33 % lower than the paper's `phi = 0`, held-out -34 to -35 %). The paper's law
#: (`phi = 0`) stays the default everywhere.
NFTSM_BOUNDARY_LAYER = 0.01
#: The stages `tune` runs by default.
DEFAULT_STAGES = (PSO(), Refine())


def boundary_layer_gains(controller: Controller | str = "ndo_nftsm", phi: float | None = None):
    """The controller's Table 1 gains with the reaching boundary layer `phi` (a preset).

    `jf.Problem(plant, "ndo_nftsm", scen, base_gains=boundary_layer_gains())` tunes `beta, k1,
    K` of the boundary-layer variant (less chattering) instead of the paper's exact sign.

    Args:
      controller: a controller with a `phi` gain (NDO-NFTSM, NA-SMC).
      phi: the boundary layer (>= 0); default `NFTSM_BOUNDARY_LAYER` = 0.01.
    """
    ctrl = controllers_lib.get(controller) if isinstance(controller, str) else controller
    if "phi" not in ctrl.default_gains._fields:
        raise ValueError(f"controller {ctrl.name} has no boundary-layer gain phi")
    phi = NFTSM_BOUNDARY_LAYER if phi is None else float(phi)
    if not (np.isfinite(phi) and phi >= 0):
        raise ValueError(f"phi must be a finite number >= 0, got {phi!r}")
    gains = ctrl.default_gains._replace(phi=phi)
    ctrl.validate(gains)
    return gains


@functools.cache
def _sharded_swarm(fitness: Fitness, n_devices: int) -> Callable:
    """`evaluate(x, data)` of a swarm split over the first `n_devices` devices (one wrapper per
    fitness and count). One device goes through the same evaluator, so a run gives the same
    bits for any device count (`jaxfinger.scale.sharding.LANES`)."""
    from ..scale import sharding

    mesh = sharding.particle_mesh(jax.devices()[:n_devices])
    return sharding.shard_evaluate(jax.vmap(fitness, in_axes=(0, None)), mesh=mesh)


def _check_key(key) -> None:
    arr = key if isinstance(key, jax.Array) else None
    ok = arr is not None and (
        (jnp.issubdtype(arr.dtype, jax.dtypes.prng_key) and arr.shape == ())
        or (arr.dtype == jnp.uint32 and arr.shape == (2,))
    )
    if not ok:
        raise TypeError(
            "key must be one PRNG key, jax.random.PRNGKey(seed) or jax.random.key(seed), got "
            f"{type(key).__name__}" + ("" if arr is None else f" {arr.dtype}{list(arr.shape)}")
        )


def _check_stages(stages) -> tuple:
    if not isinstance(stages, tuple | list) or not stages:
        raise TypeError(
            "stages must be a non-empty tuple of stages, e.g. (jf.PSO(), jf.Refine()), "
            f"got {type(stages).__name__}"
        )
    names = [getattr(s, "name", None) for s in stages]
    if any(not isinstance(n, str) or not n for n in names):
        raise TypeError("every stage needs a name (a non-empty str attribute `name`)")
    if len(set(names)) != len(names):
        raise ValueError(f"stage names must be distinct, got {names}")
    return tuple(stages)


def _checked(key, stages, seeds, run) -> tuple:
    """`(stages, seeds, run)` with the defaults filled in, each checked (TypeError/ValueError)."""
    _check_key(key)
    stages = _check_stages(stages)
    seeds = Seeds() if seeds is None else seeds
    run = RunControl() if run is None else run
    if not isinstance(seeds, Seeds):
        raise TypeError(f"seeds must be a jf.Seeds, got {type(seeds).__name__}")
    if not isinstance(run, RunControl):
        raise TypeError(f"run must be a jf.RunControl, got {type(run).__name__}")
    return stages, seeds, run


def tune(
    problem: Problem,
    stages=DEFAULT_STAGES,
    seeds: Seeds | None = None,
    *,
    key,
    run: RunControl | None = None,
    **legacy,
) -> TuneResult:
    """Tune a problem's gains: run the stages in order, then report on held-out seeds.

    Each stage starts from the gains the previous one chose (the first from the problem's base
    gains); the result is never worse than the start on the training batch in float64 (a
    RuntimeWarning says when the start comes back).

    Args:
      problem: a `jf.Problem` (the keyword form of the 0.1 series, `tune(plant, controller,
        scenario, key=..., **options)`, is deprecated and maps onto this one).
      stages: stages run in order (default `(jf.PSO(), jf.Refine())`); see `jf.optim.stages`
        for the protocol of a user's own stage.
      seeds: `jf.Seeds` (default `Seeds()`: 8 training, 8 validation when refining, 16 held out).
      key: PRNG key of the stochastic stages (`jax.random.PRNGKey(seed)`).
      run: `jf.RunControl` (checkpoints, resume, progress, callback, devices).

    Returns:
      `TuneResult`: the gains, `cost` (`Costs`), per-stage reports in `stages`, `save(out)`.
    """
    if not isinstance(problem, Problem):  # the 0.1 keyword form: map it onto the parts
        problem, stages, seeds, run = legacy_parts(problem, stages, seeds, **legacy)
        legacy = {}
    if legacy:
        raise TypeError(
            f"tune(problem, ...) takes stages, seeds, key and run; got {sorted(legacy)} (options "
            "belong to jf.Problem, jf.PSO, jf.Refine, jf.Seeds or jf.RunControl)"
        )
    t0 = time.perf_counter()
    stages, seeds, run = _checked(key, stages, seeds, run)
    refining = any(isinstance(s, Refine) for s in stages)
    train_b, val_b, hold_b = seeds.batches(problem.plant, problem.scenario, refining=refining)
    training = problem.evaluator(train_b)
    # The other streams: same fitness (one compiled program), other data.
    validation = None if val_b is None else problem.evaluator(val_b, config=training.config)
    run.phase(_describe(problem, stages, train_b, val_b, hold_b))
    if run.checkpoint_dir is not None:
        os.makedirs(run.checkpoint_dir, exist_ok=True)
    n_devices = len(jax.devices()) if run.sharded or run.sharded is None else 1
    settings = _stage_settings(stages, problem, training, val_b, key)
    names = [s.name for s in stages]
    ctx = StageContext(
        problem=problem,
        training=training,
        validation=validation,
        key=key,
        run=run,
        swarm=_sharded_swarm(training.fitness, n_devices),
        fingerprint=lambda name: run_fingerprint(
            training, {n: settings[n] for n in names[: names.index(name) + 1]}
        ),
        reports={},
    )
    reports: dict[str, StageReport] = ctx.reports
    gains = problem.base_gains
    for stage in stages:
        reports[stage.name] = run_stage(stage, ctx, gains)
        gains = reports[stage.name].gains
        run.phase(f"tune: {stage.name}: {reports[stage.name].message}")
    return finish(
        problem, stages, reports, training, hold_b, settings, seeds, key, n_devices, run, t0
    )


def _describe(problem, stages, *batches) -> str:
    sizes = ", ".join(
        f"{0 if b is None else batch_size(b)} {what}"
        for b, what in zip(batches, ("training", "validation", "held-out"), strict=True)
    )
    return (
        f"tune: {problem.describe()}; {sizes} scenario(s); stages "
        f"{' -> '.join(s.name for s in stages)} (the first iteration compiles)"
    )


def _stage_settings(stages, problem, training, val_b, key) -> dict:
    out = {}
    for s in stages:
        if isinstance(s, PSO):
            out[s.name] = s.settings(training.space, problem.base_gains, key)
        elif isinstance(s, Refine):
            out[s.name] = s.settings(training.space, 0 if val_b is None else batch_size(val_b))
        else:
            out[s.name] = dict(s.settings()) if hasattr(s, "settings") else {"stage": repr(s)}
    return out


def tune_all(
    problems: Mapping[str, Problem],
    stages=DEFAULT_STAGES,
    seeds: Seeds | None = None,
    *,
    key,
    run: RunControl | None = None,
) -> dict[str, TuneResult]:
    """Tune several problems with equal effort: the same stages, seeds and key for each.

    Each problem gets the same stages (the same swarm size, iterations, PSO hyperparameters,
    finalists, refinement steps), the same seeds (common random numbers: the same noise keys
    for the same scenario) and the same key, so the rollouts per controller are the same
    (`tune` has no early stopping). `jaxfinger.paper.equal_effort` builds the "tuned with
    equal effort" table of `jaxfinger reproduce` on it.

    Args:
      problems: `{name: Problem}` (e.g. one per controller, same plant and scenario).
      stages, seeds, key: as `tune`, shared by all.
      run: as `tune`; the checkpoints of problem `name` go to `checkpoint_dir/name`.

    Returns:
      `{name: TuneResult}` in the order of `problems`.
    """
    if not isinstance(problems, Mapping) or not problems:
        raise TypeError("problems must be a non-empty mapping {name: jf.Problem}")
    for name, p in problems.items():
        if not isinstance(p, Problem):
            raise TypeError(f"problems[{name!r}] must be a jf.Problem, got {type(p).__name__}")
    run = RunControl() if run is None else run
    out = {}
    for name, p in problems.items():
        ckpt = None if run.checkpoint_dir is None else os.path.join(run.checkpoint_dir, name)
        out[name] = tune(
            p, stages, seeds, key=key, run=dataclasses.replace(run, checkpoint_dir=ckpt)
        )
    return out
