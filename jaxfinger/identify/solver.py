"""How `identify` solves its least-squares fit: the Jacobian, the LM rules, a progress callback.

jf.identify(plant, recs, free=free, solver=jf.identify.Solver(lm=jf.identify.Options(
    max_iterations=100), progress=print))
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from .lm import Options

__all__ = ["JACOBIANS", "Solver"]

#: How the Jacobian is computed.
JACOBIANS = ("autodiff", "finite_differences")


@dataclasses.dataclass(frozen=True)
class Solver:
    """The Levenberg–Marquardt solver of `identify` (checked when built).

    Attributes:
      jacobian: "autodiff" (`jax.jacfwd`, default) or "finite_differences" (forward
        differences, one rollout per unknown per Jacobian: MuJoCo sysid's method, kept for
        comparison).
      lm: LM stopping rules and damping (`jf.identify.Options`; None: its defaults).
      progress: `progress(iteration, cost, lambda)` after each LM iteration, or None.
    """

    jacobian: str = "autodiff"
    lm: Options | None = None
    progress: Callable[[int, float, float], object] | None = None

    def __post_init__(self):
        if self.jacobian not in JACOBIANS:
            raise ValueError(
                f"Solver: jacobian must be 'autodiff' or 'finite_differences', got "
                f"{self.jacobian!r}"
            )
        if self.lm is not None and not isinstance(self.lm, Options):
            raise TypeError(f"Solver: lm must be a jf.identify.Options, got {self.lm!r}")
        if self.progress is not None and not callable(self.progress):
            raise TypeError("Solver: progress must be callable: progress(iteration, cost, lambda)")
