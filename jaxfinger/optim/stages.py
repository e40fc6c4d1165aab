"""Tuning stages: PSO, gradient refinement, and the protocol a user's own stage follows.

    stages = (jf.PSO(n_particles=20, n_iterations=30), jf.Refine(n_steps=30))
    jf.tune(problem, stages, key=key)

`jf.tune` hands each stage the gains the previous one chose (the first gets the problem's base
gains) and the stage returns a `StageReport`: the gains it hands on, what it did and why, and
its raw result. A stage is either

- an object with `name` and `run(context, start) -> StageReport` (PSO and Refine: each drives
  its own checkpointed loop through `jf.optim.driver.run_loop`), or
- an iterative stage with `name`, `max_steps` and four methods, which `run_stage` drives (the
  progress line, the callback, Ctrl-C), keeping the result only where it beats the start in
  float64 (`tests/test_stages.py` adds a random search in about 40 lines):

      init(context, x_start) -> state       # x_start: (dim,) tuned coordinates, user units
      step(context, state, k) -> state      # k = 0, 1, ...
      done(context, state, k) -> bool       # checked before step k
      best(context, state) -> x             # (dim,) the stage's best position

`context.evaluate(xs)` gives the (n,) training costs of positions (n, dim) in one compiled
program, split over the devices; `context.fitness(x, context.training.data)` is one position's
cost (pure, traceable: for a stage's own jitted code).
"""

from .pso_stage import DEFAULT_FINALISTS, DEFAULT_PSO_PARAMS, PSO
from .refine_stage import (
    DEFAULT_LEARNING_RATE,
    GRADIENTS,
    LBFGS,
    Auto,
    Autodiff,
    Refine,
    Smoothed,
    converged,
)
from .stage_base import StageContext, StageReport, run_stage

__all__ = [
    "Auto",
    "Autodiff",
    "DEFAULT_FINALISTS",
    "DEFAULT_LEARNING_RATE",
    "DEFAULT_PSO_PARAMS",
    "GRADIENTS",
    "LBFGS",
    "PSO",
    "Refine",
    "Smoothed",
    "StageContext",
    "StageReport",
    "converged",
    "run_stage",
]
