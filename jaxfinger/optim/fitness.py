"""The tuning objective: a pure fitness of one position and the data it is evaluated on.

    evaluator = tuning.make_objective(plant, ctrl, batch, space, aggregate="cvar")
    evaluator.fitness(x, evaluator.data)      # x: (dim,) tuned gains -> () aggregate cost
    pso.minimize(evaluator.fitness, lower, upper, key=key, data=(evaluator.data,))

`Fitness` is static (hashable, compared by value: controller, search space, resolved
`SimConfig`, `Objective`, aggregate): one compiled program serves every plant, batch and base
gains of the same shapes. `TuningData` is everything else, passed as an argument: the untuned
base gains and the batch of (true plant, scenario) pairs, whose plants carry the nominal `jbar`
the controllers know. The batch is the same for every particle and iteration (common random
numbers): differences of fitness between particles are differences of gains, not of noise.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..controllers.base import Controller
from ..dynamics import models
from ..dynamics.plants import Plant
from ..sim import scenarios
from ..sim.batch import ScenarioBatch, as_batch, batch_size, index
from ..sim.config import SimConfig
from ..sim.cost import cost_terms
from ..sim.objective import Objective
from ..sim.rollout import config_of
from .robust import AGGREGATES, aggregate_costs, cvar_weights
from .space import SearchSpace, as_float_gains, search_space, to_gains

__all__ = ["Fitness", "Evaluator", "TuningData", "make_objective"]


class TuningData(NamedTuple):
    """The data a fitness is evaluated on (a pytree: an argument, never closed over)."""

    base_gains: Any  # the controller's gains NamedTuple supplying every untuned gain
    batch: ScenarioBatch  # B (true plant, scenario) pairs; plants carry the nominal jbar


@dataclasses.dataclass(frozen=True)
class Fitness:
    """Aggregate cost of gains over a batch (static: hashable, compared by value).

    `fitness(x, data)`: one position (dim,) -> (); `gains_cost(gains, batch)`: the same for a
    whole gains pytree; `per_scenario(gains, batch)`: the (B,) costs. All pure and traceable.
    """

    controller: Controller
    space: SearchSpace
    config: SimConfig  # resolved for every plant of the batch
    objective: Objective
    aggregate: str = "mean"
    alpha: float = 0.2
    checkpoint: bool = True

    def per_scenario(self, gains, batch: ScenarioBatch):
        """(B,) costs of one gains pytree on every (true plant, scenario) of the batch."""

        def one(plant, scen):
            terms = cost_terms(
                plant,
                self.controller,
                gains,
                scen,
                self.config,
                self.objective.window,
                self.checkpoint,
            )
            return self.objective.value(terms, models.n_joints(plant))

        self.controller.validate(gains)
        return jax.vmap(one)(batch.plant, batch.scenario)

    def gains_cost(self, gains, batch: ScenarioBatch):
        """() aggregate of `per_scenario` (`aggregate_costs`)."""
        return aggregate_costs(self.per_scenario(gains, batch), self.aggregate, self.alpha)

    def __call__(self, x, data: TuningData):
        """() aggregate cost of the tuned gains `x` (dim,) with the others from the data."""
        return self.gains_cost(to_gains(self.space, x, data.base_gains), data.batch)

    def as_dict(self) -> dict:
        """The settings as a JSON-ready dict (provenance)."""
        return {
            "controller": self.controller.name,
            "aggregate": self.aggregate,
            "alpha": self.alpha,
            "objective": self.objective.kind,
            "weights": list(self.objective.weights),
            "window": list(self.objective.window),
            **self.config.as_dict(),
            "common_random_numbers": "fixed batch for all particles and iterations",
        }


_evaluate = jax.jit(Fitness.per_scenario, static_argnums=0)


def _to_float64(v):
    v = jnp.asarray(v)
    return v.astype(jnp.float64) if jnp.issubdtype(v.dtype, jnp.floating) else v


class Evaluator(NamedTuple):
    """A fitness bound to its data: the costs of concrete gains on one batch, and the plant."""

    fitness: Fitness
    data: TuningData
    plant: Plant  # the nominal plant (the controllers' model)

    @property
    def space(self) -> SearchSpace:
        return self.fitness.space

    @property
    def config(self) -> SimConfig:
        return self.fitness.config

    @property
    def batch(self) -> ScenarioBatch:
        return self.data.batch

    @property
    def base_gains(self):
        return self.data.base_gains

    def evaluate(self, gains) -> np.ndarray:
        """(B,) costs of concrete gains, from one compiled program for every gains pytree."""
        return np.asarray(_evaluate(self.fitness, as_float_gains(gains), self.data.batch))

    def cost_of(self, gains) -> float:
        """The aggregate cost of concrete gains, a float."""
        f = self.fitness
        return float(aggregate_costs(self.evaluate(gains), f.aggregate, f.alpha))

    def evaluate_x64(self, gains) -> np.ndarray:
        """(B,) costs of concrete gains evaluated alone in float64 (whatever the working dtype).

        Under float32 the swarm's batched evaluation of one gain set can differ from its lone
        evaluation by several percent (rounding amplified by chattering); float64 alone is the
        reference every finalist of `tune` is judged by. Runs inside `jax.enable_x64(True)` with
        every floating leaf of the data and gains cast to float64 (the noise is drawn in
        float32 and cast, so it is the same realisation); one more compiled program per shape.
        """
        if jax.config.jax_enable_x64:
            return self.evaluate(gains)
        with jax.enable_x64(True):
            batch = jax.tree.map(_to_float64, self.data.batch)
            g = jax.tree.map(lambda v: jnp.asarray(v, jnp.float64), gains)
            return np.asarray(_evaluate(self.fitness, g, batch), dtype=np.float64)

    def cost_of_x64(self, gains) -> float:
        """The aggregate cost of concrete gains evaluated alone in float64, a float."""
        f = self.fitness
        return float(aggregate_costs(self.evaluate_x64(gains), f.aggregate, f.alpha))

    def settings(self) -> dict:
        """JSON-ready description (provenance)."""
        return {**self.fitness.as_dict(), "n_scenarios": batch_size(self.data.batch)}


def make_objective(
    plant: Plant,
    controller: Controller,
    scenarios_or_batch,
    space: SearchSpace | None = None,
    *,
    config: SimConfig | None = None,
    objective: Objective | str = "paper",
    aggregate: str = "mean",
    alpha: float = 0.2,
    base_gains=None,
    checkpoint: bool = True,
    **settings,
) -> Evaluator:
    """The tuning problem of a controller on a plant and a batch of scenarios.

    `problem.fitness(x, problem.data) = aggregate_b cost(to_gains(space, x, base_gains),
    plant_b, scenario_b)`, the costs a `jax.vmap` over the batch; costs as `jf.make_cost`
    (eq. 38 by default, `inf` when a rollout diverges).

    Args:
      plant: nominal plant (controllers' model; also the true plant of a single Scenario).
      controller: the controller (or a registry name).
      scenarios_or_batch: a `Scenario`, a list of them, or a `ScenarioBatch`.
      space: search space; default `search_space(controller)`.
      config: a `SimConfig` (or its fields as keywords, e.g. `t_final=2.0`); `substeps=None`
        takes the largest recommended value over the batch's plants.
      objective: a `jf.Objective` or a kind name (`"paper"`, `"mse"`, ...).
      aggregate, alpha: see `aggregate_costs`.
      base_gains: untuned gains; default `controller.default_gains` (Table 1).
      checkpoint: `jax.checkpoint` the scan body (bounded reverse-mode memory).

    Returns:
      A `Evaluator` (fitness, data, nominal plant).
    """
    from .. import controllers as controllers_lib

    controller = controllers_lib.get(controller) if isinstance(controller, str) else controller
    objective = Objective(objective) if isinstance(objective, str) else objective
    if aggregate not in AGGREGATES:
        raise ValueError(f"unknown aggregate {aggregate!r}; valid: {list(AGGREGATES)}")
    if aggregate == "cvar":
        cvar_weights(1, alpha)  # validates alpha
    space = search_space(controller) if space is None else space
    base_gains = controller.default_gains if base_gains is None else base_gains
    controller.validate(base_gains)
    batch = as_batch(plant, scenarios_or_batch)
    n = batch_size(batch)
    # The controllers' model is the nominal plant's: every true plant carries its jbar.
    jbar = jnp.broadcast_to(jnp.asarray(plant.jbar), (n, *np.shape(plant.jbar)))
    batch = batch._replace(plant=models.with_nominal(batch.plant, jbar))
    cfg = _resolve_for_batch(plant, batch, config_of(config, settings))
    fitness = Fitness(controller, space, cfg, objective, aggregate, float(alpha), bool(checkpoint))
    return Evaluator(fitness, TuningData(base_gains, batch), plant)


def _resolve_for_batch(plant: Plant, batch: ScenarioBatch, config: SimConfig) -> SimConfig:
    """`config` resolved for the nominal plant and every distinct true plant of the batch."""
    cfg = config.resolve(plant)
    true_plants, seen = [], set()
    for i in range(batch_size(batch)):
        scenarios.check(index(batch.scenario, i), cfg.dt)
        true_plant = models.scale_inertia(
            index(batch.plant, i), index(batch.scenario.inertia_scale, i)
        )
        fingerprint = tuple(np.asarray(x).tobytes() for x in jax.tree.leaves(true_plant))
        if fingerprint in seen:  # stability checks are costly (eigenvalues): once per plant
            continue
        seen.add(fingerprint)
        if models.is_rigid(true_plant) != cfg.rigid:
            raise ValueError(
                f"scenario {i} of the batch has a {'rigid' if cfg.rigid else 'flexible'} "
                "nominal plant but a different true transmission; all plants must agree"
            )
        true_plants.append(true_plant)
    return config.replace(model=cfg.model).resolve(plant, *true_plants)
