"""The keyword form of `tune` of the 0.1 series, mapped onto the parts (deprecated).

tune(plant, controller, scenario, key=key, n_particles=20, refine_steps=30, ...)
# is
tune(Problem(plant, controller, scenario, ...), (PSO(...), Refine(...)), Seeds(...),
     key=key, run=RunControl(...))
"""

from __future__ import annotations

import warnings

from ..sim.rollout import config_of
from .aggregates import as_aggregate
from .problem import Problem
from .run_control import RunControl
from .seeds import DEFAULT_HOLDOUT, Seeds
from .stages import DEFAULT_FINALISTS, PSO, Auto, Autodiff, Refine, Smoothed

__all__ = ["OPTIONS", "legacy_parts"]

_GRADIENTS = {"auto": Auto, "autodiff": Autodiff, "smoothed": Smoothed}


#: The options of the keyword form and their 0.1 defaults; any other keyword is a SimConfig
#: field (`t_final=2.0`, ...).
OPTIONS = dict(
    space=None, config=None, objective="paper", aggregate="mean", alpha=0.2, base_gains=None,
    n_particles=20, n_iterations=30, params=None, bounds="reflect", refine_steps=0,
    learning_rate=None, optimizer=None, smoothing=None, progress=False, checkpoint_dir=None,
    checkpoint_every=5, resume=False, sharded=None, callback=None, start_candidate=True,
    noise_seeds=None, holdout_seeds=DEFAULT_HOLDOUT, validation_seeds=None,
    finalists=DEFAULT_FINALISTS, gradient="auto", parametrization="box", smoothing_scale=None,
    n_pairs=None, per_joint=None,
)  # fmt: skip


def legacy_parts(plant, controller, scenario_or_batch, **options) -> tuple:
    """`(problem, stages, seeds, run)` of `tune`'s 0.1 keyword form (module docstring); warns."""
    warnings.warn(
        "tune(plant, controller, scenario, key=..., **options) is deprecated; use "
        "tune(jf.Problem(plant, controller, scenario, config=..., aggregate=...), "
        "(jf.PSO(n_particles, n_iterations), jf.Refine(n_steps=...)), jf.Seeds(train, "
        "validation, holdout), key=key, run=jf.RunControl(...))",
        DeprecationWarning,
        stacklevel=3,
    )
    o = {**OPTIONS, **{k: v for k, v in options.items() if k in OPTIONS}}
    settings = {k: v for k, v in options.items() if k not in OPTIONS}
    steps = o["refine_steps"]
    if not (isinstance(steps, int) and steps >= 0):
        raise ValueError(f"refine_steps must be an integer >= 0, got {steps!r}")
    if o["gradient"] not in _GRADIENTS:
        raise ValueError(f"gradient must be one of {list(_GRADIENTS)}, got {o['gradient']!r}")
    problem = Problem(
        plant,
        controller,
        scenario_or_batch,
        config=config_of(o["config"], settings),
        objective=o["objective"],
        aggregate=as_aggregate(o["aggregate"], o["alpha"]),
        space=o["space"],
        per_joint=o["per_joint"],
        base_gains=o["base_gains"],
    )
    pso_args = ("n_particles", "n_iterations", "params", "bounds", "start_candidate", "finalists")
    stages = [PSO(*(o[k] for k in pso_args))]
    if steps > 0:
        gradient = _GRADIENTS[o["gradient"]](scale=o["smoothing_scale"], n_pairs=o["n_pairs"])
        stages.append(
            Refine(
                optimizer="adam" if o["optimizer"] is None else o["optimizer"],
                n_steps=steps,
                gradient=gradient,
                box=o["parametrization"],
                learning_rate=o["learning_rate"],
                smoothing=o["smoothing"],
                when="always",  # the 0.1 series refined whenever asked
            )
        )
    seeds = Seeds(o["noise_seeds"], o["validation_seeds"], o["holdout_seeds"])
    run = RunControl(
        checkpoint_dir=o["checkpoint_dir"],
        every=o["checkpoint_every"],
        resume=o["resume"],
        progress=bool(o["progress"]),
        callback=o["callback"],
        sharded=o["sharded"],
    )
    return problem, tuple(stages), seeds, run
