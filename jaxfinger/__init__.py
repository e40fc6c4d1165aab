"""jaxfinger: differentiable simulation and tuning of tendon-driven finger controllers.

    import jaxfinger as jf
    plant = jf.plants.finger()
    ctrl = jf.controllers.get("ndo_nftsm")
    traj = jf.simulate(plant, ctrl, ctrl.default_gains, jf.scenarios.gaussian_noise())
    jf.metrics.mse(traj)

The layers, bottom up (each imports only the ones below it):

    io/           atomic files, checkpoints, provenance, progress lines (imports no layer)
    dynamics/     plants, integrators, stability of the time stepping
    controllers/  the Controller interface, the observer, one file per control law, registry
    sim/          SimConfig, scenarios and batches, the rollout scan, metrics, objectives
    optim/        search spaces, PSO, gradient refinement, the host-loop driver, tuning
    identify/     recordings, fitting a plant to them (Levenberg-Marquardt), uncertainty
    scale/        device sharding
    plotting/     matplotlib figures (no computation)
    paper/        the paper's experiments, claims and report (the library knows nothing of it)
    cli/          the `jaxfinger` command

Every public name loads on first use (`jf.simulate` imports the simulator and JAX, `jf.tune`
optax, `jf.plotting` matplotlib), so `import jaxfinger` itself is instant and the command line
can install its Ctrl-C handling before anything heavy is imported. Importing it also applies
jaxfinger's XLA:CPU defaults (`jaxfinger.runtime`: multi-output fusion, the single-kernel loop
path, one host device per core) if JAX has not started yet; `JAXFINGER_XLA_DEFAULTS=0` turns
them off. It turns on JAX's persistent compilation cache in the folder the command line uses
(`jaxfinger.io.compile_cache`, `~/.cache/jaxfinger/jax`); `JAXFINGER_NO_CACHE=1` turns it off.
"""

from importlib import import_module as _import_module

from . import runtime
from .io import compile_cache as _compile_cache

__version__ = "0.1.0"

# The fast XLA:CPU defaults must be in the environment before JAX starts its backend
# (docs/performance.md; opt out with JAXFINGER_XLA_DEFAULTS=0).
runtime.apply_defaults()
# The persistent compilation cache, shared with the CLI (opt out with JAXFINGER_NO_CACHE=1).
_compile_cache.enable()

# Public names: name -> (module, attribute or None for the module itself), loaded on first use.
_LAZY = {
    "Controller": ("jaxfinger.controllers", "Controller"),
    "Objective": ("jaxfinger.sim.objective", "Objective"),
    "Plant": ("jaxfinger.dynamics.plants", "Plant"),
    "PlantState": ("jaxfinger.dynamics.plants", "PlantState"),
    "Scenario": ("jaxfinger.sim.scenarios", "Scenario"),
    "ScenarioBatch": ("jaxfinger.sim.batch", "ScenarioBatch"),
    "SimConfig": ("jaxfinger.sim.config", "SimConfig"),
    "Trajectory": ("jaxfinger.sim.trajectory", "Trajectory"),
    "make_cost": ("jaxfinger.sim.cost", "make_cost"),
    "Problem": ("jaxfinger.optim.problem", "Problem"),
    "Seeds": ("jaxfinger.optim.seeds", "Seeds"),
    "RunControl": ("jaxfinger.optim.run_control", "RunControl"),
    "LoopControl": ("jaxfinger.optim.loop_control", "LoopControl"),
    "PSO": ("jaxfinger.optim.stages", "PSO"),
    "Refine": ("jaxfinger.optim.stages", "Refine"),
    "LBFGS": ("jaxfinger.optim.stages", "LBFGS"),
    "Auto": ("jaxfinger.optim.stages", "Auto"),
    "Autodiff": ("jaxfinger.optim.stages", "Autodiff"),
    "Smoothed": ("jaxfinger.optim.stages", "Smoothed"),
    "Mean": ("jaxfinger.optim.aggregates", "Mean"),
    "Worst": ("jaxfinger.optim.aggregates", "Worst"),
    "CVaR": ("jaxfinger.optim.aggregates", "CVaR"),
    "TuneResult": ("jaxfinger.optim.result", "TuneResult"),
    "stages": ("jaxfinger.optim.stages", None),
    "simulate": ("jaxfinger.sim.rollout", "simulate"),
    "value_and_grad": ("jaxfinger.sim.gradients", "value_and_grad"),
    "linearize": ("jaxfinger.sim.linearize", "linearize"),
    "LinearModel": ("jaxfinger.sim.linearize", "LinearModel"),
    "controllers": ("jaxfinger.controllers", None),
    "dynamics": ("jaxfinger.dynamics", None),
    "integrators": ("jaxfinger.dynamics.integrators", None),
    "plants": ("jaxfinger.dynamics.plants", None),
    "stability": ("jaxfinger.dynamics.stability", None),
    "TendonPlant": ("jaxfinger.dynamics.tendons", "TendonPlant"),
    "tendons": ("jaxfinger.dynamics.tendons", None),
    "tendon_rollout": ("jaxfinger.sim.tendon_rollout", None),
    "sim": ("jaxfinger.sim", None),
    "metrics": ("jaxfinger.sim.metrics", None),
    "rollout": ("jaxfinger.sim.rollout", None),
    "scenarios": ("jaxfinger.sim.scenarios", None),
    "observer": ("jaxfinger.controllers.observer", None),
    "pso": ("jaxfinger.optim.pso", None),
    "refine": ("jaxfinger.optim.refine", None),
    "tuning": ("jaxfinger.optim.tuning", None),
    "tune": ("jaxfinger.optim.tuning", "tune"),
    "identify": ("jaxfinger.identify", None),
    "Recording": ("jaxfinger.identify.recording", "Recording"),
    "Identification": ("jaxfinger.identify.result", "Identification"),
    "sharding": ("jaxfinger.scale.sharding", None),
    "distributed": ("jaxfinger.scale.distributed", None),
    "sensitivity": ("jaxfinger.scale.sensitivity", "sensitivity"),
    "sweep": ("jaxfinger.scale.sweep", "sweep"),
    "evaluate": ("jaxfinger.scale.evaluate", "evaluate"),
    "Sample": ("jaxfinger.scale.sample", "Sample"),
    "SweepRun": ("jaxfinger.scale.sweep_run", "SweepRun"),
    "checkpoint": ("jaxfinger.io.checkpoint", None),
    "progress": ("jaxfinger.io.progress", None),
    "provenance": ("jaxfinger.io.provenance", None),
    "plotting": ("jaxfinger.plotting", None),
    "paper": ("jaxfinger.paper", None),
    "optim": ("jaxfinger.optim", None),
    "scale": ("jaxfinger.scale", None),
    "io": ("jaxfinger.io", None),
    "cli": ("jaxfinger.cli", None),
    "runtime": ("jaxfinger.runtime", None),
    "compile_cache": ("jaxfinger.io.compile_cache", None),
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


__all__ = ["__version__", *_LAZY]
