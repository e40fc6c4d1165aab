"""`Objective`: the scalar a rollout is scored by, and its value from accumulated integrals.

    objective = jf.Objective("paper")                         # eq. (38), the default
    objective = jf.Objective("mse", window=(1.0, None))       # MSE after the first second

The cost path (`jf.make_cost`) accumulates `CostTerms` in the scan carry instead of storing the
trajectory; `Objective.value` turns them into the scalar. Each kind equals the trajectory metric
of the same name over the same window (`jf.metrics`), which the tests check.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import metrics

__all__ = ["KINDS", "CostTerms", "Objective"]

KINDS = ("paper", "mse", "mae", "iae", "ise", "itae")


class CostTerms(NamedTuple):
    """Integrals accumulated over the objective's window (sums over joints, rectangle rule)."""

    iae: jax.Array  # rad s, integral |e|
    ise: jax.Array  # rad^2 s, integral e^2
    itae: jax.Array  # rad s^2, integral t |e|
    effort_abs: jax.Array  # N m s, integral |tau|
    duration: jax.Array  # s, window length covered
    diverged: jax.Array  # () bool

    @staticmethod
    def zeros(dtype) -> CostTerms:
        """Nothing accumulated yet."""
        zero = jnp.zeros((), dtype)
        return CostTerms(zero, zero, zero, zero, zero, jnp.asarray(False))

    def add(self, t, e, tau, w, diverged) -> CostTerms:
        """The integrals after the control instant `t` (s) of weight `w` (s: `dt` or 0).

        Args:
          t: () s; e: (n,) rad, tracking error `q_r - q`; tau: (n,) N m, applied torque.
          w: () s, the rectangle-rule weight (`dt` inside the window, 0 outside).
          diverged: () bool, the rollout's divergence flag after this step.
        """
        abs_e = jnp.sum(jnp.abs(e))
        return CostTerms(
            iae=self.iae + w * abs_e,
            ise=self.ise + w * jnp.sum(e**2),
            itae=self.itae + w * t * abs_e,
            effort_abs=self.effort_abs + w * jnp.sum(jnp.abs(tau)),
            duration=self.duration + w,
            diverged=diverged,
        )


@dataclasses.dataclass(frozen=True)
class Objective:
    """What a rollout is scored by (static: hashable, compared by value).

    Attributes:
      kind: `"paper"`: eq. (38) `J = integral(w1 |e| + w2 |u|) dt`; `"mse"`, `"mae"`: means
        over the window and the joints (rad^2, rad); `"iae"`, `"ise"`, `"itae"`: integrals.
      weights: `(w1, w2)` of `"paper"`; default `(0.999, 0.001)`, ASSUMPTION: the usual weights
        of Liu-style PSO tuning (the paper does not state them; docs/paper_corrections.md sec. 2).
      window: `(t_start, t_end)` in s, inclusive; `t_end=None` is the end of the run.
    """

    kind: str = "paper"
    weights: tuple[float, float] = (0.999, 0.001)
    window: tuple[float, float | None] = (0.0, None)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown objective {self.kind!r}; valid: {list(KINDS)}")
        try:
            w1, w2 = (float(w) for w in self.weights)
        except (TypeError, ValueError):
            raise ValueError(
                f"weights must be two numbers (w1, w2), got {self.weights!r}"
            ) from None
        if not (math.isfinite(w1) and math.isfinite(w2)):
            raise ValueError(f"weights must be finite, got {self.weights!r}")
        try:
            t0, t1 = self.window
            t0 = float(t0)
            t1 = None if t1 is None else float(t1)
        except (TypeError, ValueError):
            raise ValueError(
                f"window must be (t_start, t_end or None) in s, got {self.window!r}"
            ) from None
        metrics.check_window(t0, t1)
        object.__setattr__(self, "weights", (w1, w2))
        object.__setattr__(self, "window", (t0, t1))

    def value(self, terms: CostTerms, n_joints: int):
        """The scalar objective of accumulated `terms`; `inf` for a diverged rollout."""
        w1, w2 = self.weights
        if self.kind == "paper":
            value = w1 * terms.iae + w2 * terms.effort_abs
        elif self.kind == "mse":
            value = terms.ise / (terms.duration * n_joints)
        elif self.kind == "mae":
            value = terms.iae / (terms.duration * n_joints)
        else:
            value = getattr(terms, self.kind)
        return jnp.where(terms.diverged, jnp.inf, value)

    def as_dict(self) -> dict:
        """The fields as a JSON-ready dict (provenance)."""
        return {"kind": self.kind, "weights": list(self.weights), "window": list(self.window)}
