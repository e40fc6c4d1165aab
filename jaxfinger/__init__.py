"""jaxfinger: differentiable simulation and tuning of tendon-driven finger controllers.

import jaxfinger as jf
plant = jf.plants.finger()
ctrl = jf.controllers.get("ndo_nftsm")
traj = jf.simulate(plant, ctrl, ctrl.default_gains, jf.scenarios.gaussian_noise())
jf.metrics.mse(traj)
"""

from importlib import import_module as _import_module

from . import controllers, integrators, metrics, observer, plants, rollout, scenarios
from .controllers import Controller
from .plants import Plant, PlantState
from .rollout import Trajectory, make_cost, rollout_cost_terms, simulate
from .scenarios import Scenario

__version__ = "0.1.0"

# Optional modules that land separately; import them when present.
for _name in (
    "pso",
    "checkpoint",
    "progress",
    "sharding",
    "tuning",
    "refine",
    "experiments",
    "plotting",
    "provenance",
):
    try:
        globals()[_name] = _import_module(f".{_name}", __name__)
    except ModuleNotFoundError as _err:  # pragma: no cover - only while a module is absent
        if _err.name != f"{__name__}.{_name}":
            raise

if "tuning" in globals():
    tune = tuning.tune  # noqa: F821  (the design contract's `jf.tune`)

__all__ = [
    "Controller",
    "Plant",
    "PlantState",
    "Scenario",
    "Trajectory",
    "controllers",
    "integrators",
    "make_cost",
    "metrics",
    "observer",
    "plants",
    "rollout",
    "rollout_cost_terms",
    "scenarios",
    "simulate",
    "tune",
]
