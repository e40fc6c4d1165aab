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

Robust by default (issue 14): a single noisy `Scenario` is tuned over `noise_seeds=8` noise
seeds, the result is chosen among PSO finalists re-evaluated alone in float64, refinement
accepts its iterate on validation seeds above the noise floor, and the result is reported on 16
held-out seeds from a disjoint key stream (`jf.optim.holdout`); `noise_seeds=1` is the paper's
single-seed tuning.

Fair comparison of controllers (`tune_all`): same plant, same batch (same seeds), same budget
(particles x iterations, refinement steps) and the same PSO key for every controller.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import controllers as controllers_lib
from ..controllers.base import Controller
from ..dynamics import plants as plants_lib
from ..dynamics.plants import Plant
from ..io import fingerprint as fingerprint_lib
from ..sim.batch import batch_size
from ..sim.config import SimConfig
from ..sim.objective import Objective
from . import holdout as holdout_lib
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
from .space import (
    SearchSpace,
    as_float_gains,
    check_joints,
    from_gains,
    on_faces,
    search_space,
    to_gains,
    to_user,
)

__all__ = [
    "AGGREGATES",
    "DEFAULT_FINALISTS",
    "DEFAULT_HOLDOUT_SEEDS",
    "DEFAULT_PSO_PARAMS",
    "DEFAULT_LEARNING_RATE",
    "DEFAULT_NOISE_SEEDS",
    "DEFAULT_VALIDATION_SEEDS",
    "DISTURBANCE_KINDS",
    "Fitness",
    "Problem",
    "SearchSpace",
    "TuneResult",
    "TuningData",
    "aggregate_costs",
    "NFTSM_BOUNDARY_LAYER",
    "as_float_gains",
    "boundary_layer_gains",
    "cvar_weights",
    "describe_batch",
    "from_gains",
    "make_objective",
    "on_faces",
    "robust_batch",
    "search_space",
    "to_gains",
    "tune",
    "tune_all",
]


#: Noise seeds a single noisy Scenario is expanded to (training batch, common random numbers).
#: Measured (docs/tuning.md): 8 seeds cost about 3-4x the wall time of one on 2 CPU cores and
#: remove most of the single-seed overfitting.
DEFAULT_NOISE_SEEDS = 8
#: Held-out noise seeds (never used in tuning) on which every result is reported.
DEFAULT_HOLDOUT_SEEDS = 16
#: PSO hyperparameters of `tune` (`params=None`): the paper's (`jf.pso.PAPER_PARAMS`), not the
#: optimiser's general default. Measured (docs/tuning.md, "PSO as a general optimiser", 4
#: controllers x 8 seeds, 20 x 30, one noise seed): no significant difference (16 wins each,
#: Wilcoxon p = 0.7, medians within 1 %), so the paper's values stay.
DEFAULT_PSO_PARAMS = pso.PAPER_PARAMS
#: Validation seeds on which refinement accepts its steps (only when refining a noisy problem).
DEFAULT_VALIDATION_SEEDS = 8
#: PSO candidates re-evaluated alone in float64 to choose the result (0: trust PSO's own best).
DEFAULT_FINALISTS = 4
#: Refinement learning rate of `tune` (Adam, projected steps in the normalised box): measured on
#: all four controllers (docs/tuning.md, "Does refinement generalise?"): 5e-2 never did worse
#: held out than 1e-2 and was much better on NA-SMC (median -56 % vs -5 %) and on one NDO-PID
#: seed; `jf.refine.refine` keeps 1e-2 (its logit default, and the paper's).
DEFAULT_LEARNING_RATE = 5e-2
#: Boundary layer of the NDO-NFTSM reaching term for the "boundary-layer" preset (s units of the
#: sliding variable; `sgn` -> `tanh(s / phi)`). Source: issue 14's measurement (eq. 38 cost 33 %
#: lower than the paper's `phi = 0`, held-out -34 to -35 %) and docs/tuning.md "NFTSM boundary
#: layer" (re-measured there). The paper's law (`phi = 0`) stays the default everywhere.
NFTSM_BOUNDARY_LAYER = 0.01


def boundary_layer_gains(controller: Controller | str = "ndo_nftsm", phi: float | None = None):
    """The controller's Table 1 gains with the reaching boundary layer `phi` (a preset).

    `tune(plant, "ndo_nftsm", scen, key=key, base_gains=boundary_layer_gains())` tunes `beta,
    k1, K` of the boundary-layer variant (less chattering) instead of the paper's exact sign.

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


class TuneResult(NamedTuple):
    """Result of `tune`. Costs are the true (unsmoothed) aggregate objective, floats.

    Training costs (`cost`, `cost_pso`, ...) are on the training batch in the working dtype
    from one compiled program; `cost_x64` is the same cost of `gains` evaluated alone in
    float64; `cost_holdout` (with its standard error) is on held-out noise seeds never used in
    tuning (NaN when `holdout_seeds=0`).
    """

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
    cost_x64: float = float("nan")  # training cost of `gains` evaluated alone in float64
    cost_holdout: float = float("nan")  # cost of `gains` on the held-out seeds
    cost_holdout_se: float = float("nan")  # its standard error (NaN: fewer than 2 seeds)
    holdout: dict | None = None  # {"table1"|"start"|"pso"|"finalist"|"final": {"cost", "se"}}
    finalists: tuple = ()  # ({"label", "x", "cost_x64"}, ...) the candidates judged in float64
    selected: str = "pso"  # which candidate `gains` is ("pso", "particle i", "start", "refined")
    on_face: dict | None = None  # {gain: "lower"|"upper"} tuned gains on a face of the box
    n_training: int = 1  # scenarios in the training batch
    n_holdout: int = 0  # scenarios in the held-out batch


def _optimizer_id(optimizer, dim: int) -> Any:
    """What identifies an optax optimizer: its functions' names and its initial state."""
    if optimizer is None or optimizer == "adam":
        return "default"
    if isinstance(optimizer, str):
        return optimizer  # "lbfgs" (refine.check_optimizer validates the name)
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
def _sharded_swarm(fitness: Fitness, n_devices: int) -> Callable:
    """`evaluate(x, data)` of a swarm split over the first `n_devices` devices (one wrapper per
    fitness and count). One device goes through the same evaluator, so a run gives the same
    bits for any device count (`jaxfinger.scale.sharding.LANES`)."""
    from ..scale import sharding

    mesh = sharding.particle_mesh(jax.devices()[:n_devices])
    return sharding.shard_evaluate(jax.vmap(fitness, in_axes=(0, None)), mesh=mesh)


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
    sharded: bool | None = None,
    callback: Callable[[str, int], Any] | None = None,
    start_candidate: bool = True,
    noise_seeds: int | None = None,
    holdout_seeds: int = DEFAULT_HOLDOUT_SEEDS,
    validation_seeds: int | None = None,
    finalists: int = DEFAULT_FINALISTS,
    gradient: str = "auto",
    parametrization: str = "box",
    smoothing_scale: float | None = None,
    n_pairs: int | None = None,
    per_joint: bool | int | None = None,
    **settings,
) -> TuneResult:
    """Tune a controller: PSO over the search space, then optional gradient refinement.

    PSO (`jf.pso.minimize`, paper Sec. 4: by default 20 particles, 30 iterations, inertia 0.9 ->
    0.4, c1 = 0.8, c2 = 0.5 (`DEFAULT_PSO_PARAMS`, the paper's; `jf.pso.DEFAULT_PARAMS` is the
    optimiser's general default), log10 search on log-flagged gains) minimises the problem's
    aggregate cost; `refine_steps > 0` then runs `jf.refine.refine` from the PSO optimum, which
    never returns anything worse than its start.

    Args:
      plant: nominal plant or preset name.
      controller: controller or registry name.
      scenario_or_batch: a `Scenario`, a list, or a `ScenarioBatch` (robust tuning).
      key: PRNG key of the PSO (the refinement is deterministic).
      space: search space (default `search_space(controller)`, or with `per_joint`).
      per_joint: True tunes every default gain per joint on the plant's joints (coordinates
        `k1[0] .. k1[n-1]`, `gains.k1` of shape (n,)); an int or `{gain: n}`: see
        `search_space`; None/False: scalar gains. Exclusive with `space`.
      config: a `SimConfig`, or its fields as keywords (`t_final=2.0`, ...).
      objective: a `jf.Objective` or a kind name; `aggregate`, `alpha`, `base_gains`: see
        `make_objective`.
      n_particles, n_iterations, params, bounds: the PSO budget and settings.
      refine_steps: gradient steps after PSO (0: none); `learning_rate` (default
        `DEFAULT_LEARNING_RATE` = 5e-2 for the default optimizer), `optimizer` ("adam", the
        default; "lbfgs": L-BFGS with a line search, for smooth costs; or an optax
        transformation), `smoothing`: see `jf.refine.refine`.
      progress: per-iteration progress lines on stderr.
      checkpoint_dir: directory for `pso.npz` and `refine.npz` checkpoints (written every
        `checkpoint_every` iterations/steps, at the end of each stage, and on Ctrl-C).
      checkpoint_every: checkpoint period (None: only at stage ends and on interrupt).
      resume: continue from the checkpoints in `checkpoint_dir` (fresh start if absent); the
        result equals the uninterrupted run's.
      sharded: split the swarm's evaluations over all devices (`None`, the default: when
        there are several, e.g. one host device per core under jaxfinger's XLA defaults;
        `False`: one device). The result is bit-identical either way.
      callback: `callback(stage, count)` after every PSO iteration (`stage="pso"`) and every
        refinement step (`"refine"`); raising `KeyboardInterrupt` in it acts like Ctrl-C.
      start_candidate: particle 0 starts at the base gains (their tuned coordinates clipped into
        the box), so the result is never worse than the start; False: all particles random
        (as before this option existed: reproduces results recorded without it).
      noise_seeds: a single noisy `Scenario` is expanded to this many noise seeds (default
        `DEFAULT_NOISE_SEEDS` = 8; seed 0 is the scenario itself, the others come from the
        training key stream of `jf.optim.holdout`); 1: single-seed tuning (the paper's). A
        list or `ScenarioBatch` is used as given (then `noise_seeds` must be None).
      holdout_seeds: held-out noise seeds (a separate key stream, checked disjoint from the
        training and validation keys) on which the result is reported (`cost_holdout`, its
        standard error); 0: none.
      validation_seeds: seeds of a third stream on which refinement chooses its iterate
        (default 8 when refining a problem with noise, else 0: choose on the training batch).
      finalists: the PSO best and the next best personal bests, up to this many, plus the
        start, are re-evaluated alone in float64 and the cheapest is the result (and the start
        of refinement), so rounding luck in PSO's batched (float32) evaluation cannot choose
        it; 0: PSO's own best, as before this option existed.
      gradient, parametrization, smoothing_scale, n_pairs: refinement's gradient ("auto":
        autodiff where it agrees with a Gaussian-smoothed estimate at the start, else the
        smoothed one; "autodiff"; "smoothed") and box handling ("box": projected steps that
        move along a face; "logit": the saturating reparametrisation); see `jf.refine.refine`.

    Failure is reported, not hidden: when nothing finite was found, `pso.minimize` warns
    (RuntimeWarning) and `cost` is inf; when the result is worse than the starting gains (only
    possible with `start_candidate=False`, or by rounding), a RuntimeWarning says so and the
    starting gains are returned. Tuned gains on a face of the search box are listed in
    `on_face` (the box, not the cost, stopped the search). Resuming checks the checkpoints'
    fingerprint (`run_fingerprint`): any other problem is a ValueError naming the component that
    differs.

    Returns:
      `TuneResult`.
    """
    from . import refine as refine_lib  # optax: loaded only when tuning

    plant = plants_lib.get(plant) if isinstance(plant, str) else plant
    controller = controllers_lib.get(controller) if isinstance(controller, str) else controller
    n_plant_joints = plants_lib.n_joints(plant)
    if per_joint is not None and per_joint is not False:
        if space is not None:
            raise ValueError("pass either space or per_joint (a per-joint default space), not both")
        n = n_plant_joints if per_joint is True else per_joint
        space = search_space(controller, per_joint=n)
    space = search_space(controller) if space is None else space
    check_joints(space, n_plant_joints)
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
    for name, value in (("holdout_seeds", holdout_seeds), ("finalists", finalists)):
        if isinstance(value, bool) or not (isinstance(value, int | np.integer) and value >= 0):
            raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
    if validation_seeds is not None and (
        isinstance(validation_seeds, bool)
        or not (isinstance(validation_seeds, int | np.integer) and validation_seeds >= 0)
    ):
        raise ValueError(
            f"validation_seeds must be None or an integer >= 0, got {validation_seeds!r}"
        )
    from ..sim.scenarios import Scenario

    refine_lib.check_optimizer(optimizer, learning_rate, gradient)  # fails before the PSO
    if learning_rate is None and (optimizer is None or isinstance(optimizer, str)):
        learning_rate = DEFAULT_LEARNING_RATE  # Adam's rate (L-BFGS: its fallback's)
    if isinstance(scenario_or_batch, Scenario) and noise_seeds is None:
        noise_seeds = DEFAULT_NOISE_SEEDS
    train_batch = holdout_lib.training_batch(plant, scenario_or_batch, noise_seeds)
    noisy = bool(holdout_lib.has_noise(train_batch).any())
    if validation_seeds is None:
        validation_seeds = DEFAULT_VALIDATION_SEEDS if (refine_steps > 0 and noisy) else 0
    # Without noise every seed gives the same rollout: one copy is the whole held-out set.
    n_val = int(validation_seeds) if noisy else 1
    n_hold = int(holdout_seeds) if noisy else 1
    val_batch = (
        holdout_lib.stream_batch(plant, scenario_or_batch, n_val, "validation")
        if validation_seeds > 0 and refine_steps > 0
        else None
    )
    hold_batch = (
        holdout_lib.stream_batch(plant, scenario_or_batch, n_hold, "holdout")
        if holdout_seeds > 0
        else None
    )
    holdout_lib.check_disjoint(training=train_batch, validation=val_batch, holdout=hold_batch)
    problem = make_objective(
        plant,
        controller,
        train_batch,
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
        "params": {k: float(v) for k, v in (params or DEFAULT_PSO_PARAMS)._asdict().items()},
        "bounds": bounds,
        "key": _key_list(key),
        "x0": None if x_start is None else x_start.tolist(),
    }
    refine_settings = {
        "refine_steps": refine_steps,
        "learning_rate": learning_rate,
        "optimizer": _optimizer_id(optimizer, space.dim),
        "smoothing": None if smoothing is None else dict(smoothing._asdict()),
        "validation_seeds": int(validation_seeds) if val_batch is not None else 0,
        "finalists": int(finalists),
        "gradient": gradient,
        "parametrization": parametrization,
        "smoothing_scale": smoothing_scale,
        "n_pairs": n_pairs,
    }
    fp_pso = run_fingerprint(problem, pso_settings, None)
    fp_all = run_fingerprint(problem, pso_settings, refine_settings)
    n_devices = len(jax.devices()) if sharded or sharded is None else 1
    sharded = n_devices > 1
    pso_res = pso.minimize(
        None,
        np.asarray(space.lower),
        np.asarray(space.upper),
        key=key,
        data=(data,),
        n_particles=n_particles,
        n_iterations=n_iterations,
        params=DEFAULT_PSO_PARAMS if params is None else params,
        scale=np.asarray(space.log, dtype=bool),
        bounds=bounds,
        progress=progress,
        checkpoint_path=pso_path,
        checkpoint_every=checkpoint_every if pso_path is not None else None,
        resume=resume,
        evaluate=_sharded_swarm(fitness, n_devices),
        callback=pso_callback,
        x0=x_start,
        fingerprint=fp_pso,
    )
    x_pso = np.asarray(pso_res.best_position)
    gains_pso = to_gains(space, jnp.asarray(x_pso), data.base_gains)
    refine_res = None
    gains = gains_pso
    selected = "pso"
    candidates: list[dict] = []
    if finalists > 0:
        candidates = _finalists(problem, pso_res, gains_pso, int(finalists))
        best = min(range(len(candidates)), key=lambda i: _sort_key(candidates[i]["cost_x64"]))
        gains, selected = candidates[best]["gains"], candidates[best]["label"]
    gains_finalist = gains  # the result before refinement (what PSO alone returns)
    sub = {  # the other problems: same fitness (program), other data
        "config": problem.config,
        "objective": fitness.objective,
        "aggregate": fitness.aggregate,
        "alpha": fitness.alpha,
        "base_gains": data.base_gains,
        "checkpoint": fitness.checkpoint,
    }
    val_problem = (
        None if val_batch is None else make_objective(plant, controller, val_batch, space, **sub)
    )
    if refine_steps > 0:
        refine_callback = None if callback is None else (lambda k, info: callback("refine", k))
        judge = problem if val_problem is None else val_problem
        refine_res = refine_lib.refine(
            _gains_cost(fitness),
            gains,
            space,
            data=(data.batch,),
            validation=None if val_problem is None else (val_problem.batch,),
            # The iterate is the best of refine_steps + 1 on the judging batch: correct the z.
            noise_floor=functools.partial(
                _paired_floor, judge, z=holdout_lib.multiple_z(refine_steps + 1)
            ),
            gradient=gradient,
            parametrization=parametrization,
            **({} if smoothing_scale is None else {"smoothing_scale": smoothing_scale}),
            **({} if n_pairs is None else {"n_pairs": n_pairs}),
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
        if refine_res.improved:
            gains, selected = refine_res.gains, "refined"
    # Every reported cost comes from one compiled program (`problem.evaluate`), so they compare
    # to the last bit; PSO's own fitness (a vmapped program) and refine's may differ by rounding.
    per_scenario = problem.evaluate(gains)
    cost = float(aggregate_costs(per_scenario, aggregate, alpha))
    cost_pso = problem.cost_of(gains_pso)
    if finalists == 0 and refine_res is not None and not cost <= cost_pso:
        gains, per_scenario, cost = gains_pso, problem.evaluate(gains_pso), cost_pso
        selected = "pso"
    cost_start = problem.cost_of(data.base_gains)
    if finalists > 0:
        by_label = {c["label"]: c["cost_x64"] for c in candidates}
        if selected == "start" and _sort_key(by_label["pso"]) > _sort_key(by_label["start"]):
            warnings.warn(
                f"tune: the tuned gains (float64 cost {by_label['pso']:.6g}) are no better than "
                f"the starting gains (float64 cost {by_label['start']:.6g}); returning the "
                "starting gains",
                RuntimeWarning,
                stacklevel=2,
            )
    elif not cost <= cost_start and np.isfinite(cost_start):
        warnings.warn(
            f"tune: the tuned gains (cost {cost:.6g}) are no better than the starting gains "
            f"(cost {cost_start:.6g}); returning the starting gains",
            RuntimeWarning,
            stacklevel=2,
        )
        gains, per_scenario, cost = data.base_gains, problem.evaluate(data.base_gains), cost_start
        selected = "start"
    if selected == "refined":
        cost_x64 = problem.cost_of_x64(gains)
    elif finalists > 0:
        cost_x64 = next(c["cost_x64"] for c in candidates if c["label"] == selected)
    else:
        cost_x64 = problem.cost_of_x64(gains) if jax.config.jax_enable_x64 else float("nan")
    holdout = None
    if hold_batch is not None:
        hold_problem = make_objective(plant, controller, hold_batch, space, **sub)
        holdout = {}
        for label, g in (
            ("table1", controller.default_gains),
            ("start", data.base_gains),
            ("pso", gains_pso),
            ("finalist", gains_finalist),
            ("final", gains),
        ):
            c = hold_problem.evaluate(g)
            holdout[label] = {
                "cost": float(aggregate_costs(c, aggregate, alpha)),
                "se": holdout_lib.standard_error(c, aggregate, alpha),
            }
    run_settings = {
        "plant_nominal_jbar": np.asarray(plant.jbar).tolist(),
        "controller": controller.name,
        "space": space.as_dict(),
        "n_particles": n_particles,
        "n_iterations": n_iterations,
        "pso_params": {k: float(v) for k, v in (params or DEFAULT_PSO_PARAMS)._asdict().items()},
        "bounds": bounds,
        "key": _key_list(key),
        "refine_steps": refine_steps,
        "learning_rate": learning_rate,
        "smoothing": None if smoothing is None else dict(smoothing._asdict()),
        "sharded": sharded,
        "n_devices": n_devices,
        "base_gains": controllers_lib.gains_to_dict(data.base_gains),
        "jax_enable_x64": bool(jax.config.jax_enable_x64),
        **problem.settings(),
        "noise_seeds": None if noise_seeds is None else int(noise_seeds),
        "holdout_seeds": int(holdout_seeds),
        "validation_seeds": int(validation_seeds) if val_batch is not None else 0,
        "finalists": int(finalists),
        "gradient": gradient if refine_res is None else refine_res.gradient,
        "gradient_requested": gradient,
        "parametrization": parametrization,
        "optimizer": refine_res.optimizer
        if refine_res is not None
        else (optimizer if isinstance(optimizer, str) else "custom" if optimizer else "adam"),
        "seed_streams": "training/validation/holdout keys: jf.optim.holdout (disjoint, checked)",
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
        cost_x64=float(cost_x64),
        cost_holdout=float("nan") if holdout is None else holdout["final"]["cost"],
        cost_holdout_se=float("nan") if holdout is None else holdout["final"]["se"],
        holdout=holdout,
        finalists=tuple(
            {"label": c["label"], "x": c["x"], "cost_x64": c["cost_x64"]} for c in candidates
        ),
        selected=selected,
        on_face=on_faces(space, np.asarray(from_gains(space, gains))),
        n_training=int(batch_size(train_batch)),
        n_holdout=0 if hold_batch is None else int(batch_size(hold_batch)),
    )


def _sort_key(cost: float) -> float:
    """NaN sorts last (a failed rollout is never a good one)."""
    return float("inf") if not np.isfinite(cost) else float(cost)


def _finalists(problem: Problem, pso_res, gains_pso, n: int) -> list[dict]:
    """The PSO best, the next best distinct personal bests (up to `n` in all) and the start,
    each with its training cost evaluated alone in float64."""
    space, base = problem.space, problem.base_gains
    state = pso_res.state
    fit = np.asarray(state.best_fitness, dtype=float)
    log = np.asarray(space.log, dtype=bool)
    z = np.asarray(state.best_position, dtype=float)
    xs = np.asarray(to_user(jnp.asarray(z), log, np.asarray(space.lower), np.asarray(space.upper)))
    out = [{"label": "pso", "x": np.asarray(pso_res.best_position, dtype=float).tolist()}]
    out[0]["gains"] = gains_pso
    seen = [np.asarray(out[0]["x"])]
    for i in np.argsort(np.where(np.isfinite(fit), fit, np.inf), kind="stable"):
        if len(out) >= n or not np.isfinite(fit[i]):
            break
        x = xs[i]
        if any(np.allclose(x, other, rtol=1e-6, atol=0.0) for other in seen):
            continue  # the same point (e.g. the particle that holds the global best)
        seen.append(x)
        out.append(
            {
                "label": f"particle {int(i)}",
                "x": x.tolist(),
                "gains": to_gains(space, jnp.asarray(x), base),
            }
        )
    out.append({"label": "start", "x": None, "gains": base})
    for c in out:
        c["cost_x64"] = problem.cost_of_x64(c["gains"])
    return out


def _paired_floor(judge: Problem, gains_before, gains_after, z: float = holdout_lib.Z) -> float:
    """`jf.optim.holdout.improvement_floor` of two gain sets on `judge`'s batch."""
    f = judge.fitness
    before, after = judge.evaluate(gains_before), judge.evaluate(gains_after)
    independent = len(holdout_lib.noise_keys(judge.batch)) >= 2
    return holdout_lib.improvement_floor(
        before, after, f.aggregate, f.alpha, independent=independent, z=z
    )


def tune_all(
    plant: Plant | str,
    controller_names: Sequence[str],
    scenario_or_batch,
    *,
    key,
    spaces: Mapping[str, SearchSpace] | None = None,
    checkpoint_dir: str | os.PathLike | None = None,
    **kwargs,
) -> dict[str, TuneResult]:
    """Tune several controllers with equal effort: same plant, batch, budget and PSO key.

    Every controller gets the same `tune` call but for its search space: the same training
    batch (common random numbers: the same noise keys), the same held-out and validation
    streams, the same swarm size, iterations, PSO hyperparameters, finalists, refinement steps
    and the same PSO key, so the number of rollouts per controller is the same (`tune` has no
    early stopping). `jaxfinger.paper.equal_effort` builds the "tuned with equal effort" table
    of `jaxfinger reproduce` on it.

    Args:
      plant: nominal plant or preset name.
      controller_names: distinct registry names (e.g. `jf.controllers.PAPER_CONTROLLERS`).
      scenario_or_batch: shared by all (a single noisy `Scenario`: `tune`'s robust default
        expands it to `noise_seeds` training seeds).
      key: the same PSO key for every controller.
      spaces: `{name: SearchSpace}` to pin a controller's box (default: its declared space).
      checkpoint_dir: checkpoints of controller `name` go to `checkpoint_dir/name`.
      **kwargs: passed to every `tune` call (budget, objective, seeds, ...).

    Returns:
      `{name: TuneResult}` in the order of `controller_names`.
    """
    for bad in ("space", "base_gains"):
        if bad in kwargs:
            raise ValueError(
                f"tune_all: `{bad}` is per controller; pass spaces={{name: space}} or tune each "
                "controller with `tune`"
            )
    names = [controller_names] if isinstance(controller_names, str) else list(controller_names)
    if not names or len(set(names)) != len(names):
        raise ValueError(
            f"controller_names must be distinct registry names (at least one), got {names!r}"
        )
    spaces = {} if spaces is None else dict(spaces)
    unknown = sorted(set(spaces) - set(names))
    if unknown:
        raise ValueError(f"spaces names controllers that are not tuned: {unknown}")
    for name in names:
        controllers_lib.get(name)  # an unknown name fails before any controller is tuned
    return {
        name: tune(
            plant,
            name,
            scenario_or_batch,
            key=key,
            space=spaces.get(name),
            checkpoint_dir=None if checkpoint_dir is None else os.path.join(checkpoint_dir, name),
            **kwargs,
        )
        for name in names
    }
