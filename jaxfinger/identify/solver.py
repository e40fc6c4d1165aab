"""How `identify` solves its least-squares fit: the Jacobian, the LM rules, a progress callback,
multiple shooting and several starts.

jf.identify(plant, recs, free=free, solver=jf.identify.Solver(lm=jf.identify.Options(
    max_iterations=100), progress=print))
jf.identify(plant, recs, free=free, solver=jf.identify.Solver(segment_length=200))  # shooting
jf.identify(plant, recs, free=free, solver=jf.identify.Solver(starts=8, key=jax.random.key(0)))
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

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
      segment_length: multiple shooting: samples per segment (>= 10; each recording cut into
        `max(1, N // segment_length)` segments with free initial states, `identify.shooting`);
        None (default): single shooting, one initial state per recording.
      continuity_weight: multiple shooting: weight `w` of the continuity residuals (> 0; a gap
        of `g` rad costs as much as a data residual of `w g`).
      starts: several starts, all LM runs in one vmapped program (`identify.multistart`): a
        count (the given start first, then `starts - 1` random ones), or a sequence of `start`
        dicts (`{field: value}`, the fields not named at the start's value); None: one run.
      key: `jax.random` key of the random starts (required when `starts` is a count > 1).
      spread: random starts without a box: `log(value)` drawn `N(log start, spread^2)`
        (signed fields: `start + spread max(|start|, 1) N(0, 1)`); with a box: uniform in it
        (log-uniform for positive fields).
    """

    jacobian: str = "autodiff"
    lm: Options | None = None
    progress: Callable[[int, float, float], object] | None = None
    segment_length: int | None = None
    continuity_weight: float = 1e3
    starts: int | Sequence[dict] | None = None
    key: object = None
    spread: float = 1.0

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
        if self.segment_length is not None and (
            isinstance(self.segment_length, bool)
            or not isinstance(self.segment_length, int)
            or self.segment_length < 10
        ):
            raise ValueError(
                f"Solver: segment_length must be an int >= 10 or None, got {self.segment_length!r}"
            )
        w = self.continuity_weight
        if not (isinstance(w, int | float) and math.isfinite(w) and w > 0):
            raise ValueError(f"Solver: continuity_weight must be finite and > 0, got {w!r}")
        if not (isinstance(self.spread, int | float) and 0 < self.spread < 10):
            raise ValueError(f"Solver: spread must be in (0, 10), got {self.spread!r}")
        st = self.starts
        if isinstance(st, int) and not isinstance(st, bool):
            if not 1 <= st <= 1024:
                raise ValueError(f"Solver: starts must be in [1, 1024], got {st}")
            if st > 1 and self.key is None:
                raise ValueError("Solver: random starts need an explicit key (jax.random.key)")
        elif st is not None:
            if isinstance(st, str | dict) or not all(isinstance(d, dict) for d in st) or not st:
                raise ValueError(
                    "Solver: starts must be a count in [1, 1024] or a non-empty sequence of "
                    f"start dicts, got {st!r}"
                )
