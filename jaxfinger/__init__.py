"""jaxfinger: differentiable simulation and tuning of tendon-driven finger controllers.

    import jaxfinger as jf
    plant = jf.plants.finger()
    ctrl = jf.controllers.get("ndo_nftsm")
    traj = jf.simulate(plant, ctrl, ctrl.default_gains, jf.scenarios.gaussian_noise())
    jf.metrics.mse(traj)

The layers, bottom up (each imports only the ones below it):

    dynamics/     plants, integrators, stability of the time stepping
    controllers/  the Controller interface, the observer, one file per control law, registry
    sim/          SimConfig, scenarios and batches, the rollout scan, metrics, objectives
    optim/        search spaces, PSO, gradient refinement, the host-loop driver, tuning
    scale/        device sharding
    io/           atomic files, checkpoints, provenance, progress lines
    plotting/     matplotlib figures (no computation)
    paper/        the paper's experiments, claims and report (the library knows nothing of it)
    cli/          the `jaxfinger` command

`import jaxfinger` loads the simulator only; the optimisers that need optax (`jf.refine`,
`jf.tune`), the figures (matplotlib), the paper and the command line load on first use.
"""

from importlib import import_module as _import_module

from . import controllers, dynamics, sim
from .controllers import Controller
from .dynamics import integrators, plants, stability
from .dynamics.plants import Plant, PlantState
from .sim import metrics, rollout, scenarios
from .sim.batch import ScenarioBatch
from .sim.config import SimConfig
from .sim.cost import make_cost
from .sim.objective import Objective
from .sim.rollout import Trajectory, simulate
from .sim.scenarios import Scenario

__version__ = "0.1.0"

# Public names that load on first use: name -> (module, attribute or None for the module).
_LAZY = {
    "observer": ("jaxfinger.controllers.observer", None),
    "pso": ("jaxfinger.optim.pso", None),
    "refine": ("jaxfinger.optim.refine", None),
    "tuning": ("jaxfinger.optim.tuning", None),
    "tune": ("jaxfinger.optim.tuning", "tune"),
    "sharding": ("jaxfinger.scale.sharding", None),
    "checkpoint": ("jaxfinger.io.checkpoint", None),
    "progress": ("jaxfinger.io.progress", None),
    "provenance": ("jaxfinger.io.provenance", None),
    "plotting": ("jaxfinger.plotting", None),
    "paper": ("jaxfinger.paper", None),
    "optim": ("jaxfinger.optim", None),
    "scale": ("jaxfinger.scale", None),
    "io": ("jaxfinger.io", None),
    "cli": ("jaxfinger.cli", None),
}


def __getattr__(name):
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'jaxfinger' has no attribute {name!r}") from None
    value = _import_module(module)
    if attr is not None:
        value = getattr(value, attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(__all__)


__all__ = [
    "Controller",
    "Objective",
    "Plant",
    "PlantState",
    "Scenario",
    "ScenarioBatch",
    "SimConfig",
    "Trajectory",
    "__version__",
    "controllers",
    "dynamics",
    "integrators",
    "make_cost",
    "metrics",
    "plants",
    "rollout",
    "scenarios",
    "sim",
    "simulate",
    "stability",
    *_LAZY,
]
