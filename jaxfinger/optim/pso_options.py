"""`pso.minimize`'s option objects: the swarm (`Swarm`) and when its loop stops (`Stopping`).

pso.minimize(f, lower, upper, key=key, swarm=pso.Swarm(40, 100, params=pso.PAPER_PARAMS),
             stop=pso.Stopping(ftol=1e-9, stall_window=10))
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .pso_checks import _check_bounds_mode, _check_params, _check_positive_int
from .pso_types import PSOParams

__all__ = ["Stopping", "Swarm"]


@dataclasses.dataclass(frozen=True)
class Swarm:
    """The swarm: its size, its budget and how it moves (checked when built).

    Attributes:
      n_particles: swarm size (>= 1).
      n_iterations: total iterations (>= 1); also the horizon of the inertia schedule.
      params: hyperparameters (None: `DEFAULT_PARAMS`, the general-purpose values;
        `PAPER_PARAMS` for the paper's).
      bounds: bound handling, one of `BOUNDS_MODES` ("reflect", "clip", "random").
    """

    n_particles: int = 20
    n_iterations: int = 30
    params: PSOParams | None = None
    bounds: str = "reflect"

    def __post_init__(self):
        for name in ("n_particles", "n_iterations"):
            _named("Swarm", _check_positive_int, name, getattr(self, name))
            object.__setattr__(self, name, int(getattr(self, name)))
        _named("Swarm", _check_bounds_mode, self.bounds)
        if self.params is not None:
            _named("Swarm", _check_params, self.params)


@dataclasses.dataclass(frozen=True)
class Stopping:
    """When `pso.minimize` stops before `n_iterations` (checked when built).

    Attributes:
      ftol: stall stopping: stop when the global best improved by less than `ftol`
        (absolute) over the last `stall_window` iterations; None (default): never.
      stall_window: iterations over which the improvement is measured (>= 1).
      stop_after: stop once this many iterations (in total) have run, without changing the
        inertia schedule (which spans `n_iterations`); with a checkpoint a later
        `resume=True` call continues exactly. For time-sliced jobs.
    """

    ftol: float | None = None
    stall_window: int = 10
    stop_after: int | None = None

    def __post_init__(self):
        ftol = self.ftol
        if ftol is not None and not (
            isinstance(ftol, int | float | np.floating) and np.isfinite(ftol) and ftol >= 0
        ):
            raise ValueError(f"Stopping: ftol must be None or a finite number >= 0, got {ftol!r}")
        _named("Stopping", _check_positive_int, "stall_window", self.stall_window)
        if self.stop_after is not None:
            _named("Stopping", _check_positive_int, "stop_after", self.stop_after)


def _named(owner: str, check, *args) -> None:
    """`check(*args)`, its ValueError prefixed with the option object's name."""
    try:
        check(*args)
    except ValueError as err:
        raise ValueError(f"{owner}: {err}") from None
