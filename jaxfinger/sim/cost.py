"""Costs as pure functions of data: `cost(gains, plant, scenario) -> ()`.

    cost = jf.make_cost(ctrl, jf.SimConfig(t_final=2.0).resolve(plant), jf.Objective("paper"))
    cost(gains, plant, scenario)                          # pure: jit-, vmap- and grad-able
    jax.vmap(cost, (0, None, None))(swarm, plant, scen)   # a swarm of gains
    jax.vmap(cost, (None, 0, 0))(gains, plants, scens)    # a batch of plants and scenarios

    bound = jf.make_cost(plant, ctrl, scenario, t_final=2.0)   # convenience: gains -> ()
    bound(gains); bound.cost(gains, bound.plant, bound.scenario)   # the same number

The cost path accumulates the objective's integrals in the scan carry (`CostTerms`) instead of
storing the trajectory, and `jax.checkpoint` on the scan body bounds reverse-mode memory to one
carry per step. The pure cost is cached per (controller, config, objective, checkpoint), so
every caller that asks for the same cost gets the same function object and one compiled program
serves every gains, plant and scenario of the same shapes.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import jax

from ..controllers import as_controller
from ..controllers.base import Controller
from ..dynamics import models, plants
from ..dynamics.plants import Plant
from . import scenarios
from .config import SimConfig, is_concrete
from .loop import chunked_scan
from .metrics import window_mask
from .objective import CostTerms, Objective
from .rollout import config_of
from .scan import closed_loop
from .scenarios import Scenario

__all__ = ["BoundCost", "cost_terms", "make_cost"]


def cost_terms(
    plant: Plant,
    controller: Controller,
    gains,
    scenario: Scenario,
    config: SimConfig,
    window=(0.0, None),
    checkpoint: bool = True,
) -> CostTerms:
    """Accumulate the cost integrals over `window` without storing the trajectory (pure).

    Rectangle rule with weight `dt` at the control instants, as `jf.metrics`. `config` must be
    resolved; `checkpoint` wraps the scan body in `jax.checkpoint`.

    Gains outside their range (`controller.valid`, traceable) count as diverged, so every
    objective is `inf` for them, as for NaN gains: under `jit`/`vmap` (a PSO swarm, a batch)
    no check can raise. The rollout then runs on the default gains instead (the double where),
    so values and gradients stay finite; valid gains give bitwise the same terms.
    """
    gains, valid = controller.guard(gains)
    carry0, body, dtype = closed_loop(plant, controller, gains, scenario, config)

    def cost_body(carry, k):
        sim_carry, terms = carry
        sim_carry, rec = body(sim_carry, k)
        w = window_mask(rec.t, *window) * config.dt
        terms = terms.add(rec.t, rec.ref[0] - rec.state.q, rec.tau, w, sim_carry.diverged)
        return (sim_carry, terms), None

    if checkpoint:
        cost_body = jax.checkpoint(cost_body)
    # int32 step counters (int64 ones slow XLA:CPU under x64), nested loops (`chunked_scan`)
    (_, terms), _ = chunked_scan(cost_body, (carry0, CostTerms.zeros(dtype)), config.n_steps)
    return terms._replace(diverged=terms.diverged | ~valid)


@functools.cache
def _pure_cost(controller: Controller, config: SimConfig, objective: Objective, checkpoint: bool):
    def cost(gains, plant: Plant, scenario: Scenario):
        # Type and shapes; ranges for concrete values (tracers pass: `cost_terms` masks them).
        controller.validate(gains, n_joints=plants.n_joints(plant))
        if is_concrete(plant):  # called eagerly: the same checked entry as simulate
            models.check(plant)
        if is_concrete(scenario):
            scenarios.check(scenario, config.dt)
        terms = cost_terms(plant, controller, gains, scenario, config, objective.window, checkpoint)
        return objective.value(terms, plants.n_joints(plant))

    cost.__doc__ = (
        f"cost(gains, plant, scenario) -> (): {objective.kind} of {controller.name} over "
        f"{config.t_final:g} s (inf when the rollout diverges)."
    )
    cost.controller = controller  # static; lets `jf.evaluate` check the gains' type up front
    return cost


@dataclasses.dataclass(frozen=True, eq=False)
class BoundCost:
    """`gains -> ()`: a pure cost with its plant and scenario bound as data.

    `cost` is the pure `cost(gains, plant, scenario)`; optimisers take it with
    `data=(plant, scenario)`, so the plant and scenario stay arguments of the compiled program.
    """

    cost: Callable[[Any, Plant, Scenario], jax.Array]
    plant: Plant
    scenario: Scenario
    config: SimConfig
    objective: Objective

    def __call__(self, gains):
        return self.cost(gains, self.plant, self.scenario)

    @property
    def data(self) -> tuple[Plant, Scenario]:
        """The `(plant, scenario)` the cost is evaluated on."""
        return self.plant, self.scenario


def make_cost(*args, objective: Objective | str | None = None, checkpoint: bool = True, **settings):
    """A cost of the gains: pure `cost(gains, plant, scenario)`, or one bound to its data.

    `make_cost(controller, config, objective="paper")`: the pure cost of a resolved `SimConfig`
    (`config.resolve(plant)`); the same function object for the same arguments.

    `make_cost(plant, controller, scenario=None, config=None, objective="paper", **settings)`:
    a `BoundCost`, `gains -> ()`, with `config` (or its fields as keywords: `t_final`, `dt`,
    `substeps`, `integrator`, `model`) resolved against `plant` and the scenario's true plant
    (`SimConfig.resolve_for`).

    Default objective: the paper's eq. (38) with `w1 = 0.999`, `w2 = 0.001` (`jf.Objective`).
    A diverged rollout costs `inf`. `checkpoint`: `jax.checkpoint` the scan body (bounded
    reverse-mode memory).
    """
    if len(args) >= 2 and isinstance(args[0], str) and isinstance(args[1], SimConfig):
        args = (as_controller(args[0]), *args[1:])  # make_cost("ndo_nftsm", config)
    if args and isinstance(args[0], Controller):
        controller, config, *rest = args
        if len(rest) > 1 or settings or (rest and objective is not None):
            raise TypeError("make_cost(controller, config, objective) takes no other arguments")
        objective = _objective(rest[0] if rest else objective)
        if not (isinstance(config, SimConfig) and config.resolved):
            raise ValueError("make_cost(controller, config): config must be a resolved SimConfig")
        _check_window_inside(objective, config)
        return _pure_cost(controller, config, objective, bool(checkpoint))
    objective = _objective(objective)
    if len(args) < 2:
        raise TypeError("make_cost takes (plant, controller, ...) or (controller, config, ...)")
    plant, controller, *rest = args
    plant, controller = models.as_plant(plant), as_controller(controller)  # or their names
    scenario = rest.pop(0) if rest else settings.pop("scenario", None)
    config = rest.pop(0) if rest else settings.pop("config", None)
    if rest:
        raise TypeError("make_cost(plant, controller, scenario, config) takes 4 positional args")
    scenario = scenarios.nominal() if scenario is None else scenario
    cfg = config_of(config, settings).resolve_for(plant, scenario)
    if is_concrete(scenario):
        scenarios.check(scenario, cfg.dt)
    _check_window_inside(objective, cfg)
    cost = _pure_cost(controller, cfg, objective, bool(checkpoint))
    return BoundCost(cost, plant, scenario, cfg, objective)


def _objective(objective) -> Objective:
    objective = Objective() if objective is None else objective
    objective = Objective(objective) if isinstance(objective, str) else objective
    if not isinstance(objective, Objective):
        raise TypeError(f"objective must be an Objective or a kind name, got {objective!r}")
    return objective


def _check_window_inside(objective: Objective, config: SimConfig) -> None:
    t0 = objective.window[0]
    if t0 > (config.n_steps - 1) * config.dt + 1e-12:
        raise ValueError(
            f"objective window starts at {t0} s, after the last control instant "
            f"{(config.n_steps - 1) * config.dt:g} s of the {config.t_final:g} s horizon"
        )
