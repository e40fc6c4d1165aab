"""Gain tuning: search spaces, (robust) objectives, and `tune` = PSO then gradient refinement.

The pieces, in the order data flows through them:

    space = tuning.search_space(ctrl)                        # which gains, which box, log flags
    batch = tuning.robust_batch(plant, n_noise_seeds=4)      # B (plant, scenario) pairs
    f = tuning.make_objective(plant, ctrl, batch, space, aggregate="cvar")
    f(x)                     # x: (dim,) flat gains -> () aggregate cost over the B scenarios
    res = tuning.tune(plant, ctrl, batch, key=jax.random.PRNGKey(0), refine_steps=50)

Robust tuning (paper Sec. 4 tunes on one scenario; Table 2 then sweeps the inertia): the cost of
one gains vector is the aggregate of its costs over a batch of scenarios, evaluated as a
`jax.vmap` over the batch inside `f`, so a PSO iteration (which vmaps `f` over the swarm) costs
particles x scenarios rollouts in one XLA program. Aggregates (`aggregate_costs`): the mean, the
worst case, or the conditional value at risk CVaR_alpha (mean of the worst alpha fraction).

Common random numbers: the batch (including every scenario's noise key) is fixed data of `f`, so
every particle of an iteration, and every iteration, sees exactly the same noise realisations.
Differences of fitness between particles are then differences of gains, not of noise, and a
personal best stays comparable with later evaluations (with fresh noise per iteration a lucky
draw would freeze a mediocre best). This is the only mode `tune` offers; to check that tuned
gains do not overfit the noise, evaluate them on a batch with other seeds
(`robust_batch(..., seed=100)`).

Fair comparison of controllers (`tune_all`): same plant, same batch (same seeds), same budget
(particles x iterations, refinement steps) and the same PSO key for every controller.
"""

from __future__ import annotations

import collections
import hashlib
import math
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import controllers as controllers_lib
from ..controllers.base import Controller
from ..dynamics import plants as plants_lib
from ..dynamics.plants import Plant
from ..sim import rollout, scenarios
from ..sim.batch import ScenarioBatch, as_batch, batch_size, index, stack_batch
from . import pso

__all__ = [
    "AGGREGATES",
    "DISTURBANCE_KINDS",
    "SearchSpace",
    "TuneResult",
    "aggregate_costs",
    "as_float_gains",
    "describe_batch",
    "from_gains",
    "make_objective",
    "robust_batch",
    "search_space",
    "to_gains",
    "tune",
    "tune_all",
]

AGGREGATES = ("mean", "worst", "cvar")

# --- search spaces -----------------------------------------------------------------------------


class SearchSpace(NamedTuple):
    """The tuned gains and their box (static configuration: plain Python tuples, hashable).

    Position `x` (dim,) holds the gains in `names` order, in their own (linear) units; `log[i]`
    says that coordinate `i` is searched in log10 space (PSO) and reparametrised on a log scale
    (refinement). Untuned gains come from a base gains pytree (`to_gains`).
    """

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    log: tuple[bool, ...]

    @property
    def dim(self) -> int:
        return len(self.names)

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """`{name: {"lower", "upper", "log"}}`, JSON-ready (provenance)."""
        return {
            n: {"lower": lo, "upper": hi, "log": lg}
            for n, lo, hi, lg in zip(self.names, self.lower, self.upper, self.log, strict=True)
        }


def search_space(
    controller: Controller | str,
    names: Sequence[str] | None = None,
    *,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    log: Mapping[str, bool] | None = None,
) -> SearchSpace:
    """The search space of a controller's gains, from its declared defaults plus overrides.

    Each controller declares its tuned gains and ranges (`controller.search_space`): for
    NDO-NFTSM the paper's `beta, k1, K` (Sec. 4), for the others the analogous three (surface
    slope, reaching or adaptation gain, observer gain). Ranges are an ASSUMPTION documented in
    the controller modules (a decade or more around Table 1).

    Args:
      controller: a `Controller` or a registry name.
      names: gains to tune, in this order; default: the controller's declared gains plus any
        other gain named in `bounds`.
      bounds: `{name: (lower, upper)}` overriding or adding ranges (the gains' own units).
      log: `{name: bool}` overriding the log10 flags (default: the declared flag, False for a
        gain without a declared range).

    Returns:
      A validated `SearchSpace`.

    Raises:
      ValueError: naming the parameter, for an unknown gain, a gain without a range, a
        non-finite bound, `lower >= upper`, a log-scaled bound `<= 0`, or a range leaving the
        gain's allowed set (e.g. `gamma` outside (1, 2)).
    """
    ctrl = controllers_lib.get(controller) if isinstance(controller, str) else controller
    fields = tuple(ctrl.default_gains._fields)
    bounds = {} if bounds is None else dict(bounds)
    log = {} if log is None else dict(log)
    if names is None:
        names = tuple(ctrl.search_space) + tuple(b for b in bounds if b not in ctrl.search_space)
    elif isinstance(names, str):
        names = (names,)
    names = tuple(names)
    if not names:
        raise ValueError("a search space needs at least one gain (names is empty)")
    for name in (*names, *bounds, *log):
        if name not in fields:
            raise ValueError(f"unknown gain {name!r} for {ctrl.name}; valid gains: {list(fields)}")
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate gain names in the search space: {list(names)}")
    for name in (*bounds, *log):
        if name not in names:
            raise ValueError(
                f"gain {name!r} has a bound/log override but is not in names={list(names)}"
            )
    lower, upper, flags = [], [], []
    for name in names:
        declared = ctrl.search_space.get(name)
        if name in bounds:
            pair = bounds[name]
            if not (isinstance(pair, Sequence) and len(pair) == 2):
                raise ValueError(f"bounds[{name!r}] must be a (lower, upper) pair, got {pair!r}")
            lo, hi = (float(v) for v in pair)
        elif declared is not None:
            lo, hi = float(declared.lower), float(declared.upper)
        else:
            raise ValueError(
                f"gain {name!r} of {ctrl.name} has no declared search range; pass "
                f"bounds={{{name!r}: (lower, upper)}}"
            )
        flag = bool(log.get(name, declared.log if declared is not None else False))
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"search range of {name!r} must be finite, got ({lo}, {hi})")
        if not lo < hi:
            raise ValueError(f"search range of {name!r}: lower={lo} must be < upper={hi}")
        if flag and lo <= 0:
            raise ValueError(
                f"search range of {name!r} is log-scaled, so its lower bound must be > 0, got {lo}"
            )
        allowed = ctrl.bounds[name]
        if not allowed.contains(np.asarray([lo, hi])):
            raise ValueError(
                f"search range [{lo}, {hi}] of {name!r} leaves the allowed range "
                f"{allowed.describe()} of that gain of {ctrl.name}"
            )
        lower.append(lo)
        upper.append(hi)
        flags.append(flag)
    return SearchSpace(names, tuple(lower), tuple(upper), tuple(flags))


def to_gains(space: SearchSpace, x, base_gains):
    """Gains pytree from a flat position: tuned gains from `x`, the others from `base_gains`.

    Args:
      space: the search space.
      x: (dim,) tuned gains in `space.names` order (traceable).
      base_gains: gains NamedTuple supplying every untuned gain.

    Returns:
      `base_gains` with the tuned fields replaced by the entries of `x` (0-d arrays).
    """
    x = jnp.asarray(x)
    if x.shape[-1:] != (space.dim,):
        raise ValueError(f"x must have shape ({space.dim},) for gains {space.names}, got {x.shape}")
    return base_gains._replace(**{n: x[..., i] for i, n in enumerate(space.names)})


def from_gains(space: SearchSpace, gains) -> jax.Array:
    """The flat position (dim,) of a gains pytree's tuned (scalar) gains."""
    values = []
    for name in space.names:
        v = jnp.asarray(getattr(gains, name))
        if v.ndim != 0:
            raise ValueError(f"gain {name!r} must be a scalar to be tuned, got shape {v.shape}")
        values.append(v)
    return jnp.stack(values)


def as_float_gains(gains):
    """Gains with every leaf a JAX array of the default float dtype (one jit signature)."""
    dtype = jnp.result_type(float)
    return jax.tree.map(lambda v: jnp.asarray(v, dtype=dtype), gains)


def _check_inside(space: SearchSpace, x: np.ndarray, what: str) -> None:
    for i, name in enumerate(space.names):
        lo, hi = space.lower[i], space.upper[i]
        if not (lo * (1 - 1e-9) - 1e-300 <= x[i] <= hi * (1 + 1e-9) + 1e-300):
            raise ValueError(f"{what} gain {name}={x[i]} is outside its search range [{lo}, {hi}]")


def _step_value_default(plant: Plant) -> float:
    # A step of 1/9 of the torque limit: the paper's -5 N m exceeds the finger's 0.9 N m limit
    # (ASSUMPTION: a finger-scale analogue of Fig. 8).
    return -float(np.min(np.asarray(plant.torque_limit))) / 9.0


DISTURBANCE_KINDS = ("noise", "step", "sine")


def robust_batch(
    plant: Plant,
    n_noise_seeds: int = 4,
    inertia: Sequence[float] = (0.8, 1.0, 1.2),
    *,
    tendon_stiffness: Sequence[float] = (1.0,),
    disturbances: Sequence[str] = ("noise",),
    seed: int = 0,
    variance: float = 0.01,
    hold: float = 0.1,
    step_value: float | None = None,
    sine_amplitude: float = 0.05,
    initial_error: float = 0.0,
) -> ScenarioBatch:
    """The standard robust-tuning batch: the product of inertias, stiffnesses, kinds and seeds.

    Every scenario tracks `sin(t)` under the Table 3 Gaussian torque noise (variance `variance`
    N^2 m^2 held `hold` s) plus, by kind: `"noise"` nothing else, `"step"` a constant
    `step_value` N m (default: -torque_limit / 9, a finger-scale analogue of Fig. 8's -5 N m,
    ASSUMPTION), `"sine"` `sine_amplitude sin(t)` N m (Fig. 9). Noise seed `i` uses key
    `PRNGKey(seed + i)` in every variant (common random numbers across variants as well).

    Args:
      plant: the nominal plant (its `jbar` stays the controllers' model).
      n_noise_seeds: noise realisations per variant (>= 1).
      inertia: true/nominal inertia scales (Table 2: 0.8, 1.0, 1.2).
      tendon_stiffness: scales of the true tendon stiffness Ks (a batch of plants).
      disturbances: kinds from `DISTURBANCE_KINDS`.
      seed: first noise seed.
      variance, hold: the Gaussian noise (N^2 m^2, s).
      step_value: N m, the `"step"` kind's constant.
      sine_amplitude: N m, the `"sine"` kind's amplitude.
      initial_error: rad, `e(0)` of every scenario (0: start on the reference, as Table 3).

    Returns:
      A `ScenarioBatch` of `len(inertia) * len(tendon_stiffness) * len(disturbances) *
      n_noise_seeds` scenarios, ordered with the seed varying fastest.
    """
    if not (isinstance(n_noise_seeds, int) and n_noise_seeds >= 1):
        raise ValueError(f"n_noise_seeds must be an integer >= 1, got {n_noise_seeds!r}")
    for name, values in (("inertia", inertia), ("tendon_stiffness", tendon_stiffness)):
        if len(values) == 0 or any(not (float(v) > 0 and math.isfinite(float(v))) for v in values):
            raise ValueError(f"{name} scales must be a non-empty list of numbers > 0, got {values}")
    unknown = [d for d in disturbances if d not in DISTURBANCE_KINDS]
    if unknown or not disturbances:
        raise ValueError(f"unknown disturbance kind(s) {unknown}; valid: {list(DISTURBANCE_KINDS)}")
    step_value = _step_value_default(plant) if step_value is None else float(step_value)
    noise = scenarios.gaussian(variance, hold=hold)
    extra = {
        "noise": scenarios.no_disturbance(),
        "step": scenarios.constant(step_value),
        "sine": scenarios.sinusoid(sine_amplitude),
    }
    plant_list, scenario_list = [], []
    for j_scale in inertia:
        for k_scale in tendon_stiffness:
            true_plant = plant._replace(tendon_stiffness=plant.tendon_stiffness * float(k_scale))
            for kind in disturbances:
                dist = scenarios.combine(noise, extra[kind])
                for i in range(n_noise_seeds):
                    plant_list.append(true_plant)
                    scenario_list.append(
                        scenarios.scenario(
                            scenarios.sine(),
                            dist,
                            initial_error=initial_error,
                            inertia_scale=float(j_scale),
                            seed=seed + i,
                        )
                    )
    return stack_batch(plant_list, scenario_list)


def describe_batch(plant: Plant, batch: ScenarioBatch) -> list[str]:
    """One human-readable label per scenario of a batch (from the data itself)."""
    labels = []
    ks0 = np.asarray(plant.tendon_stiffness)
    for i in range(batch_size(batch)):
        p, s = index(batch.plant, i), index(batch.scenario, i)
        d = s.disturbance
        parts = [f"J x{float(s.inertia_scale):g}"]
        ks = np.asarray(p.tendon_stiffness)
        if np.all(np.isfinite(ks0)) and not np.allclose(ks, ks0):
            parts.append(f"Ks x{float(np.mean(ks / ks0)):.3g}")
        if np.any(np.asarray(d.constant)):
            parts.append(f"step {float(np.max(d.constant)):.3g} N m")
        if np.any(np.asarray(d.sine_amplitude)):
            parts.append(f"sine {float(np.max(d.sine_amplitude)):.3g} N m")
        if np.any(np.asarray(d.noise_std)):
            key = np.asarray(s.key).ravel().tolist()
            parts.append(f"noise var {float(np.max(d.noise_std)) ** 2:.3g} key {key}")
        if np.any(np.asarray(s.initial_error)):
            parts.append(f"e0 {float(np.max(s.initial_error)):.3g} rad")
        labels.append(", ".join(parts))
    return labels


# --- objectives --------------------------------------------------------------------------------


def aggregate_costs(costs, aggregate: str = "mean", alpha: float = 0.2):
    """Aggregate per-scenario costs (..., B) over the last axis.

    `"mean"`; `"worst"` (max); `"cvar"`: CVaR_alpha, the mean of the worst `alpha` fraction of
    the B equally likely scenarios (Rockafellar & Uryasev 2000): with `m = alpha B`, the
    `floor(m)` largest costs get weight `1/m` and the next one the remaining `(m - floor(m))/m`.
    So `alpha = 1` is the mean and `alpha <= 1/B` the worst case. NaN costs count as `inf`
    (a failed rollout is never a good one).

    Args:
      costs: (..., B) per-scenario costs.
      aggregate: one of `AGGREGATES`.
      alpha: tail fraction in (0, 1] for `"cvar"`.

    Returns:
      (...) aggregate.
    """
    if aggregate not in AGGREGATES:
        raise ValueError(f"unknown aggregate {aggregate!r}; valid: {list(AGGREGATES)}")
    costs = jnp.asarray(costs)
    costs = jnp.where(jnp.isnan(costs), jnp.inf, costs)
    if aggregate == "mean":
        return jnp.mean(costs, axis=-1)
    if aggregate == "worst":
        return jnp.max(costs, axis=-1)
    weights = cvar_weights(costs.shape[-1], alpha)
    tail = -jnp.sort(-costs, axis=-1)[..., : weights.shape[0]]  # descending, worst first
    return jnp.sum(tail * jnp.asarray(weights, costs.dtype), axis=-1)


def cvar_weights(n: int, alpha: float) -> np.ndarray:
    """Weights (k,) of the k worst of `n` equally likely costs in CVaR_alpha (all > 0, sum 1)."""
    if not (isinstance(alpha, int | float) and 0 < alpha <= 1):
        raise ValueError(f"alpha must be a number in (0, 1], got {alpha!r}")
    m = max(alpha * n, 1.0)  # below one scenario CVaR is the worst case
    full = int(math.floor(m + 1e-9))
    frac = m - full
    weights = [1.0 / m] * full
    if frac > 1e-9:
        weights.append(frac / m)
    return np.asarray(weights)


def _resolve_batch_config(
    plant: Plant, batch: ScenarioBatch, *, t_final, dt, substeps, integrator, model
) -> rollout.SimConfig:
    """SimConfig valid for every plant of the batch (max of the recommended substeps)."""
    cfg = rollout.resolve_config(
        plant, t_final=t_final, dt=dt, substeps=substeps, integrator=integrator, model=model
    )
    chosen = cfg.substeps
    seen = set()
    for i in range(batch_size(batch)):
        scenarios.check(index(batch.scenario, i), cfg.dt)
        true_plant = plants_lib.scale_inertia(
            index(batch.plant, i), index(batch.scenario.inertia_scale, i)
        )
        true_plant = plants_lib.check(true_plant._replace(jbar=plant.jbar))
        fingerprint = tuple(np.asarray(x).tobytes() for x in true_plant)
        if fingerprint in seen:  # stability checks are costly (eigenvalues): once per plant
            continue
        seen.add(fingerprint)
        if plants_lib.is_rigid(true_plant) != cfg.rigid:
            raise ValueError(
                f"scenario {i} of the batch has a {'rigid' if cfg.rigid else 'flexible'} "
                "nominal plant but a different true transmission; all plants must agree"
            )
        if substeps is None:
            need = rollout.recommended_substeps(true_plant, cfg.dt, cfg.integrator, cfg.rigid)
            chosen = max(chosen, need)
        else:
            # Raises with the stable value if the user's substeps are unstable for this plant.
            rollout.resolve_config(
                true_plant,
                t_final=t_final,
                dt=dt,
                substeps=substeps,
                integrator=integrator,
                model="rigid" if cfg.rigid else "flexible",
            )
    return cfg._replace(substeps=int(chosen))


def per_scenario_costs(
    plant,
    controller,
    gains,
    batch: ScenarioBatch,
    cfg,
    *,
    objective="paper",
    weights=(0.999, 0.001),
    window=(0.0, None),
    checkpoint=True,
):
    """Cost of one gains pytree on every scenario of a batch, (B,) (a vmap over the batch).

    Pure in `gains` and `batch`; `plant` supplies the nominal model (`jbar`, torque limit) that
    the controllers use, the batch supplies the true plants.
    """
    n = plants_lib.n_joints(plant)

    def one(true_plant, scen):
        true_plant = true_plant._replace(jbar=plant.jbar)
        terms = rollout.rollout_cost_terms(
            true_plant, controller, gains, scen, cfg, window, checkpoint
        )
        return rollout.objective_value(terms, objective, weights, n)

    return jax.vmap(one)(batch.plant, batch.scenario)


_OBJECTIVE_CACHE: collections.OrderedDict = collections.OrderedDict()
_OBJECTIVE_CACHE_SIZE = 16


def _fingerprint(tree) -> tuple:
    """Hashable digest of a concrete pytree: structure, shapes, dtypes and bytes of every leaf."""
    leaves, treedef = jax.tree.flatten(tree)
    digest = hashlib.sha256()
    for leaf in leaves:
        arr = np.asarray(leaf)
        digest.update(f"{arr.dtype.str}{arr.shape}".encode())
        digest.update(np.ascontiguousarray(arr).tobytes())
    return (str(treedef), digest.hexdigest())


def make_objective(
    plant: Plant,
    controller: Controller,
    scenarios_or_batch,
    space: SearchSpace | None = None,
    *,
    aggregate: str = "mean",
    alpha: float = 0.2,
    objective: str = "paper",
    weights=(0.999, 0.001),
    window=(0.0, None),
    t_final: float = 6.0,
    dt: float = 1e-3,
    substeps: int | None = None,
    integrator: str = "rk4",
    model: str = "auto",
    base_gains=None,
    checkpoint: bool = True,
) -> Callable:
    """The PSO fitness `f(x) -> ()` of ONE position, aggregated over a batch of scenarios.

    `f(x) = aggregate_b cost(to_gains(space, x, base_gains), plant_b, scenario_b)`, the costs a
    `jax.vmap` over the batch. The batch is fixed data of `f` (common random numbers, see the
    module docstring). Costs are those of `jf.make_cost` (eq. 38 by default, `inf` when a
    rollout diverges).

    Args:
      plant: nominal plant (controllers' model; also the true plant of a single Scenario).
      controller: the controller.
      scenarios_or_batch: a `Scenario`, a list of them, or a `ScenarioBatch`.
      space: search space; default `search_space(controller)`.
      aggregate, alpha: see `aggregate_costs`.
      objective, weights, window: see `jf.make_cost` (window in s).
      t_final, dt, substeps, integrator, model: time stepping (see `jf.simulate`); `substeps=None`
        takes the largest recommended value over the batch's plants.
      base_gains: untuned gains; default `controller.default_gains` (Table 1).
      checkpoint: `jax.checkpoint` the scan body (bounded reverse-mode memory).

    Returns:
      `f(x)`, with attributes `gains_cost(gains) -> ()` (the same aggregate for a whole gains
      pytree, for `refine`), `per_scenario(gains) -> (B,)` (traceable), `evaluate(gains) ->
      np.ndarray (B,)` and `cost_of(gains) -> float` (compiled once, concrete gains), `config`
      (SimConfig), `space`, `batch`, `base_gains`, `plant`, `controller`, `settings` (dict,
      JSON-ready).
    """
    if isinstance(controller, str):
        controller = controllers_lib.get(controller)
    if objective not in rollout.OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; valid: {list(rollout.OBJECTIVES)}")
    if aggregate not in AGGREGATES:
        raise ValueError(f"unknown aggregate {aggregate!r}; valid: {list(AGGREGATES)}")
    if aggregate == "cvar":
        cvar_weights(1, alpha)  # validates alpha
    space = search_space(controller) if space is None else space
    base_gains = controller.default_gains if base_gains is None else base_gains
    controller.validate(base_gains)
    batch = as_batch(plant, scenarios_or_batch)
    cfg = _resolve_batch_config(
        plant, batch, t_final=t_final, dt=dt, substeps=substeps, integrator=integrator, model=model
    )
    weights = tuple(float(w) for w in weights)
    window = (float(window[0]), None if window[1] is None else float(window[1]))
    # Same data and settings -> the same function object, so that PSO's and refine's jit caches
    # (keyed on the function) hit across `tune` calls instead of recompiling.
    cache_key = (
        controller,
        space,
        cfg,
        aggregate,
        float(alpha),
        objective,
        weights,
        window,
        bool(checkpoint),
        _fingerprint((plant, batch, base_gains)),
    )
    cached = _OBJECTIVE_CACHE.get(cache_key)
    if cached is not None:
        _OBJECTIVE_CACHE.move_to_end(cache_key)
        return cached

    def per_scenario(gains):
        return per_scenario_costs(
            plant,
            controller,
            gains,
            batch,
            cfg,
            objective=objective,
            weights=weights,
            window=window,
            checkpoint=checkpoint,
        )

    def gains_cost(gains):
        return aggregate_costs(per_scenario(gains), aggregate, alpha)

    def f(x):
        return gains_cost(to_gains(space, x, base_gains))

    per_scenario_jit = jax.jit(per_scenario)

    def evaluate(gains) -> np.ndarray:
        # One compiled program for every gains pytree: leaves cast to arrays of one dtype (a
        # Python float is weakly typed, i.e. another signature and another compilation).
        return np.asarray(per_scenario_jit(as_float_gains(gains)))

    f.gains_cost = gains_cost
    f.evaluate = evaluate
    f.cost_of = lambda gains: float(aggregate_costs(evaluate(gains), aggregate, alpha))
    f.per_scenario = per_scenario
    f.config = cfg
    f.space = space
    f.batch = batch
    f.base_gains = base_gains
    f.plant = plant
    f.controller = controller
    f.settings = {
        "aggregate": aggregate,
        "alpha": alpha,
        "objective": objective,
        "weights": list(weights),
        "window": list(window),
        "t_final": cfg.n_steps * cfg.dt,
        "dt": cfg.dt,
        "substeps": cfg.substeps,
        "integrator": cfg.integrator,
        "rigid": cfg.rigid,
        "n_scenarios": batch_size(batch),
        "common_random_numbers": "fixed batch for all particles and iterations",
    }
    _OBJECTIVE_CACHE[cache_key] = f
    while len(_OBJECTIVE_CACHE) > _OBJECTIVE_CACHE_SIZE:
        _OBJECTIVE_CACHE.popitem(last=False)
    return f


# --- tune ----------------------------------------------------------------------------------------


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
    objective: Callable  # the fitness f(x) (with .gains_cost, .per_scenario, .config ...)
    settings: dict  # everything needed to replay the run (JSON-ready)


def _key_list(key) -> list[int]:
    if jnp.issubdtype(jnp.asarray(key).dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    return [int(v) for v in np.asarray(key).ravel()]


def tune(
    plant: Plant | str,
    controller: Controller | str,
    scenario_or_batch,
    *,
    key,
    space: SearchSpace | None = None,
    n_particles: int = 20,
    n_iterations: int = 30,
    refine_steps: int = 0,
    progress: bool = False,
    checkpoint_dir: str | os.PathLike | None = None,
    checkpoint_every: int | None = 5,
    resume: bool = False,
    sharded: bool = False,
    params: pso.PSOParams | None = None,
    bounds: str = "reflect",
    aggregate: str = "mean",
    alpha: float = 0.2,
    objective: str = "paper",
    weights=(0.999, 0.001),
    window=(0.0, None),
    t_final: float = 6.0,
    dt: float = 1e-3,
    substeps: int | None = None,
    integrator: str = "rk4",
    model: str = "auto",
    base_gains=None,
    optimizer=None,
    smoothing=None,
    callback: Callable[[str, int], Any] | None = None,
) -> TuneResult:
    """Tune a controller: PSO over the search space, then optional gradient refinement.

    PSO (`jf.pso.minimize`, paper Sec. 4: by default 20 particles, 30 iterations, inertia 0.9 ->
    0.4, c1 = 0.8, c2 = 0.5, log10 search on log-flagged gains) minimises `make_objective`'s
    aggregate cost; `refine_steps > 0` then runs `jf.refine.refine` from the PSO optimum, which
    never returns anything worse than its start.

    Args:
      plant: nominal plant or preset name.
      controller: controller or registry name.
      scenario_or_batch: a `Scenario`, a list, or a `ScenarioBatch` (robust tuning).
      key: PRNG key of the PSO (the refinement is deterministic).
      space: search space (default `search_space(controller)`).
      n_particles, n_iterations: PSO budget.
      refine_steps: gradient steps after PSO (0: none).
      progress: per-iteration progress lines on stderr.
      checkpoint_dir: directory for `pso.npz` and `refine.npz` checkpoints (written every
        `checkpoint_every` iterations/steps, at the end of each stage, and on Ctrl-C).
      checkpoint_every: checkpoint period (None: only at stage ends and on interrupt).
      resume: continue from the checkpoints in `checkpoint_dir` (fresh start if absent); the
        result equals the uninterrupted run's.
      sharded: evaluate the swarm with `jf.sharding.shard_evaluate` (particles split over all
        devices, each device running its particles x scenarios).
      params: `jf.pso.PSOParams` (default: the paper's).
      bounds: PSO bound handling.
      aggregate, alpha, objective, weights, window, t_final, dt, substeps, integrator, model,
        base_gains: see `make_objective`.
      optimizer, smoothing: see `jf.refine.refine`.
      callback: `callback(stage, count)` after every PSO iteration (`stage="pso"`) and every
        refinement step (`"refine"`); raising `KeyboardInterrupt` in it acts like Ctrl-C.

    Returns:
      `TuneResult`.
    """
    from . import refine as refine_lib  # refine imports this module

    plant = plants_lib.get(plant) if isinstance(plant, str) else plant
    controller = controllers_lib.get(controller) if isinstance(controller, str) else controller
    space = search_space(controller) if space is None else space
    if not (isinstance(refine_steps, int) and refine_steps >= 0):
        raise ValueError(f"refine_steps must be an integer >= 0, got {refine_steps!r}")
    if resume and checkpoint_dir is None:
        raise ValueError("resume=True requires checkpoint_dir")
    f = make_objective(
        plant,
        controller,
        scenario_or_batch,
        space,
        aggregate=aggregate,
        alpha=alpha,
        objective=objective,
        weights=weights,
        window=window,
        t_final=t_final,
        dt=dt,
        substeps=substeps,
        integrator=integrator,
        model=model,
        base_gains=base_gains,
    )
    if checkpoint_dir is not None:
        os.makedirs(checkpoint_dir, exist_ok=True)
    pso_path = None if checkpoint_dir is None else os.path.join(checkpoint_dir, "pso.npz")
    refine_path = None if checkpoint_dir is None else os.path.join(checkpoint_dir, "refine.npz")
    evaluate = None
    if sharded:
        from ..scale import sharding

        evaluate = sharding.shard_evaluate(jax.vmap(f))
    pso_callback = None if callback is None else (lambda it, state, row: callback("pso", it))
    pso_res = pso.minimize(
        None if sharded else f,
        np.asarray(space.lower),
        np.asarray(space.upper),
        key=key,
        n_particles=n_particles,
        n_iterations=n_iterations,
        params=params,
        scale=np.asarray(space.log, dtype=bool),
        bounds=bounds,
        progress=progress,
        checkpoint_path=pso_path,
        checkpoint_every=checkpoint_every if pso_path is not None else None,
        resume=resume,
        evaluate=evaluate,
        callback=pso_callback,
    )
    x_pso = np.asarray(pso_res.best_position)
    gains_pso = to_gains(space, jnp.asarray(x_pso), f.base_gains)
    refine_res = None
    gains = gains_pso
    if refine_steps > 0:
        refine_callback = None if callback is None else (lambda k, info: callback("refine", k))
        refine_res = refine_lib.refine(
            f.gains_cost,
            gains_pso,
            space,
            optimizer=optimizer,
            n_steps=refine_steps,
            smoothing=smoothing,
            progress=progress,
            checkpoint_path=refine_path,
            checkpoint_every=checkpoint_every if refine_path is not None else None,
            resume=resume,
            callback=refine_callback,
        )
        gains = refine_res.gains
    # Every reported cost comes from one compiled program (`f.evaluate`), so they compare to the
    # last bit; PSO's own fitness (a vmapped program) and refine's may differ by rounding.
    per_scenario = f.evaluate(gains)
    cost = float(aggregate_costs(per_scenario, aggregate, alpha))
    cost_pso = f.cost_of(gains_pso)
    if refine_res is not None and not cost <= cost_pso:
        gains, per_scenario, cost = gains_pso, f.evaluate(gains_pso), cost_pso
    settings = {
        "plant_nominal_jbar": np.asarray(plant.jbar).tolist(),
        "controller": controller.name,
        "space": space.as_dict(),
        "n_particles": n_particles,
        "n_iterations": n_iterations,
        "pso_params": dict((params or pso.PSOParams())._asdict()),
        "bounds": bounds,
        "key": _key_list(key),
        "refine_steps": refine_steps,
        "smoothing": None if smoothing is None else dict(smoothing._asdict()),
        "sharded": sharded,
        "n_devices": len(jax.devices()) if sharded else 1,
        "base_gains": controllers_lib.gains_to_dict(f.base_gains),
        "jax_enable_x64": bool(jax.config.jax_enable_x64),
        **f.settings,
    }
    settings["pso_params"] = {k: float(v) for k, v in settings["pso_params"].items()}
    return TuneResult(
        gains=gains,
        cost=cost,
        pso_result=pso_res,
        refine_result=refine_res,
        cost_default_gains=f.cost_of(controller.default_gains),
        cost_pso=cost_pso,
        per_scenario_cost=per_scenario,
        space=space,
        objective=f,
        settings=settings,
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
