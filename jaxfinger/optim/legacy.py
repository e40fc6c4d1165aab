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

__all__ = ["tune_keywords"]

_GRADIENTS = {"auto": Auto, "autodiff": Autodiff, "smoothed": Smoothed}


def tune_keywords(
    plant,
    controller,
    scenario_or_batch,
    *,
    key,
    space=None,
    config=None,
    objective="paper",
    aggregate="mean",
    alpha=0.2,
    base_gains=None,
    n_particles=20,
    n_iterations=30,
    params=None,
    bounds="reflect",
    refine_steps=0,
    learning_rate=None,
    optimizer=None,
    smoothing=None,
    progress=False,
    checkpoint_dir=None,
    checkpoint_every=5,
    resume=False,
    sharded=None,
    callback=None,
    start_candidate=True,
    noise_seeds=None,
    holdout_seeds=DEFAULT_HOLDOUT,
    validation_seeds=None,
    finalists=DEFAULT_FINALISTS,
    gradient="auto",
    parametrization="box",
    smoothing_scale=None,
    n_pairs=None,
    per_joint=None,
    **settings,
):
    """`tune` in the 0.1 keyword form (see `problem_and_parts` for the mapping); warns."""
    warnings.warn(
        "tune(plant, controller, scenario, key=..., **options) is deprecated; use "
        "tune(jf.Problem(plant, controller, scenario, config=..., aggregate=...), "
        "(jf.PSO(n_particles, n_iterations), jf.Refine(n_steps=...)), jf.Seeds(train, "
        "validation, holdout), key=key, run=jf.RunControl(...))",
        DeprecationWarning,
        stacklevel=3,
    )
    if not (isinstance(refine_steps, int) and refine_steps >= 0):
        raise ValueError(f"refine_steps must be an integer >= 0, got {refine_steps!r}")
    if gradient not in _GRADIENTS:
        raise ValueError(f"gradient must be one of {list(_GRADIENTS)}, got {gradient!r}")
    problem = Problem(
        plant,
        controller,
        scenario_or_batch,
        config=config_of(config, settings),
        objective=objective,
        aggregate=as_aggregate(aggregate, alpha),
        space=space,
        per_joint=per_joint,
        base_gains=base_gains,
    )
    stages = [PSO(n_particles, n_iterations, params, bounds, start_candidate, finalists)]
    if refine_steps > 0:
        stages.append(
            Refine(
                optimizer="adam" if optimizer is None else optimizer,
                n_steps=refine_steps,
                gradient=_GRADIENTS[gradient](scale=smoothing_scale, n_pairs=n_pairs),
                box=parametrization,
                learning_rate=learning_rate,
                smoothing=smoothing,
                when="always",  # the 0.1 series refined whenever asked
            )
        )
    seeds = Seeds(train=noise_seeds, validation=validation_seeds, holdout=holdout_seeds)
    run = RunControl(
        checkpoint_dir=checkpoint_dir,
        every=checkpoint_every,
        resume=resume,
        progress=bool(progress),
        callback=callback,
        sharded=sharded,
    )
    from .tuning import tune

    return tune(problem, tuple(stages), seeds, key=key, run=run)
