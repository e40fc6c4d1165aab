"""What a gains vector costs: the plant, the controller, the scenario, and how costs are judged.

    problem = jf.Problem(plant, ctrl, scen, config=jf.SimConfig(t_final=6.0),
                         aggregate=jf.CVaR(0.2))
    problem.space                      # the tuned gains and their box
    problem.evaluator(batch)           # costs of concrete gains on one batch of scenarios

Built and validated once; `jf.tune(problem, ...)` searches it. Names are accepted wherever an
object is (`"finger"`, `"ndo_nftsm"`, `"gaussian_noise"`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from .. import controllers as controllers_lib
from ..controllers.base import Controller
from ..dynamics import plants as plants_lib
from ..sim.config import SimConfig
from ..sim.objective import Objective
from .aggregates import CVaR, Mean, Worst, as_aggregate
from .fitness import Evaluator, make_objective
from .space import SearchSpace, check_joints, search_space

__all__ = ["Problem"]


def _scenario(scenario):
    from ..sim import scenarios

    if isinstance(scenario, str):
        if scenario not in scenarios.PRESETS:
            raise ValueError(
                f"Problem: unknown scenario {scenario!r}; valid: {sorted(scenarios.PRESETS)}"
            )
        return scenarios.get(scenario)
    return scenario


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """A tuning problem: the cost of a controller's tuned gains on a plant and scenario(s).

    Attributes:
      plant: the nominal plant (the controllers' model; also the true plant of a single
        scenario), or a preset name.
      controller: a `Controller` or a registry name.
      scenario: a `Scenario`, a list of them, a `ScenarioBatch` (robust tuning: each entry its
        own true plant), or a scenario preset name.
      config: the `SimConfig` (default `SimConfig()`: 6 s at dt = 1 ms).
      objective: a `jf.Objective` or a kind name (default "paper", eq. 38).
      aggregate: `jf.Mean()` (default), `jf.Worst()` or `jf.CVaR(alpha)` over the scenarios.
      space: the search space (default: the controller's declared one); exclusive with
        `per_joint`.
      per_joint: True tunes every default gain per joint on the plant's joints (an int or
        `{gain: n}`: see `jf.optim.space.search_space`); None: scalar gains.
      base_gains: gains supplying every untuned gain, and the start (default Table 1).
    """

    plant: Any
    controller: Any
    scenario: Any
    config: SimConfig | None = None
    objective: Objective | str = "paper"
    aggregate: Mean | Worst | CVaR | str = dataclasses.field(default_factory=Mean)
    space: SearchSpace | None = None
    per_joint: bool | int | dict | None = None
    base_gains: Any = None
    plant_name: str | None = dataclasses.field(default=None, init=False)  # a preset's name

    def __post_init__(self):
        set_ = object.__setattr__  # frozen: normalise once, here
        plant_name = self.plant if isinstance(self.plant, str) else None
        plant = plants_lib.get(self.plant) if isinstance(self.plant, str) else self.plant
        ctrl = self.controller
        if isinstance(ctrl, str):
            ctrl = controllers_lib.get(ctrl)
        if not isinstance(ctrl, Controller):
            raise TypeError(
                f"Problem: controller must be a jf.Controller or a registry name "
                f"({list(controllers_lib.NAMES)}), got {type(self.controller).__name__}"
            )
        if self.config is not None and not isinstance(self.config, SimConfig):
            raise TypeError(
                f"Problem: config must be a jf.SimConfig, got {type(self.config).__name__}"
            )
        objective = Objective(self.objective) if isinstance(self.objective, str) else self.objective
        if not isinstance(objective, Objective):
            raise TypeError("Problem: objective must be a jf.Objective or a kind name")
        n_joints = plants_lib.n_joints(plant)
        space = self.space
        if self.per_joint is not None and self.per_joint is not False:
            if space is not None:
                raise ValueError("Problem: pass either space or per_joint, not both")
            n = n_joints if self.per_joint is True else self.per_joint
            space = search_space(ctrl, per_joint=n)
        space = search_space(ctrl) if space is None else space
        check_joints(space, n_joints)
        base = ctrl.default_gains if self.base_gains is None else self.base_gains
        ctrl.validate(base, n_joints=n_joints)
        set_(self, "plant", plant)
        set_(self, "controller", ctrl)
        set_(self, "scenario", _scenario(self.scenario))
        set_(self, "config", SimConfig() if self.config is None else self.config)
        set_(self, "objective", objective)
        set_(self, "aggregate", as_aggregate(self.aggregate))
        set_(self, "space", space)
        set_(self, "base_gains", base)
        set_(self, "plant_name", plant_name)

    def evaluator(self, batch, config: SimConfig | None = None) -> Evaluator:
        """The fitness of this problem bound to `batch` (costs of concrete gains on it).

        Args:
          batch: a `ScenarioBatch` (e.g. a stream of `jf.Seeds.batches`).
          config: a resolved config to reuse (default: `self.config`, resolved for the batch).
        """
        return make_objective(
            self.plant,
            self.controller,
            batch,
            self.space,
            config=self.config if config is None else config,
            objective=self.objective,
            aggregate=self.aggregate.name,
            alpha=self.aggregate.alpha,
            base_gains=self.base_gains,
        )

    def describe(self) -> str:
        """One line: controller, plant, tuned gains and aggregate."""
        plant = self.plant_name or type(self.plant).__name__
        return (
            f"{self.controller.name} on {plant}: {self.space.dim} tuned number(s) "
            f"({', '.join(self.space.names)}), aggregate {self.aggregate.name}"
        )
