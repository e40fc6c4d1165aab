"""Optimisation: search spaces, PSO, gradient refinement, the host-loop driver, and tuning.

`jaxfinger.optim.refine` and `jaxfinger.optim.tuning.tune` import optax; nothing else here does.
"""

from . import driver, fitness, pso, robust, space

__all__ = ["driver", "fitness", "pso", "robust", "space"]
