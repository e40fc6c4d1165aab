"""The gradient estimates of refinement, as options: `Autodiff`, `Smoothed`, `Auto`.

    refine.refine(cost, gains0, space, gradient=jf.Smoothed(scale=0.05, n_pairs=8, key=key))
    jf.Refine(gradient=jf.Auto())

Shared by `refine.refine` and the `jf.Refine` stage; `scale` and `n_pairs` None mean
`jf.optim.smoothing`'s defaults, `key` None means `PRNGKey(0)` (step `k` of a run draws with
`fold_in(key, k)`, so a resumed run draws the same perturbations).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any

__all__ = ["GRADIENTS", "Auto", "Autodiff", "Smoothed", "as_gradient"]

_KEY = dataclasses.field(default=None, compare=False)  # an array: left out of == and hash


def _check(g) -> None:
    name = type(g).__name__
    if g.scale is not None and not (
        isinstance(g.scale, int | float) and math.isfinite(g.scale) and g.scale > 0
    ):
        raise ValueError(f"{name}: scale must be a number > 0, got {g.scale!r}")
    n = g.n_pairs
    if n is not None and (isinstance(n, bool) or not (isinstance(n, numbers.Integral) and n >= 1)):
        raise ValueError(f"{name}: n_pairs must be an integer >= 1, got {n!r}")


@dataclasses.dataclass(frozen=True)
class Autodiff:
    """The exact gradient through the rollout (`jf.value_and_grad`); `scale`, `n_pairs` and
    `key` are unused (kept so every estimate has the same fields)."""

    kind = "autodiff"
    scale: float | None = None
    n_pairs: int | None = None
    key: Any = _KEY

    def __post_init__(self):
        _check(self)


@dataclasses.dataclass(frozen=True)
class Smoothed:
    """A Gaussian-smoothed, antithetic zeroth-order estimate (`jf.optim.smoothing`).

    Attributes:
      scale: Gaussian scale in decades of each log-scaled gain (box fraction for linear ones).
      n_pairs: antithetic pairs per step, one vmapped batch.
      key: PRNG key of the perturbations (None: `PRNGKey(0)`).
    """

    scale: float | None = None
    n_pairs: int | None = None
    key: Any = _KEY
    kind = "smoothed"

    def __post_init__(self):
        _check(self)


@dataclasses.dataclass(frozen=True)
class Auto:
    """Autodiff where it agrees with the smoothed estimate at the start (cosine >= 0.5), else
    the smoothed one (`scale`, `n_pairs`, `key` as in `Smoothed`); the choice and the cosine
    are reported."""

    scale: float | None = None
    n_pairs: int | None = None
    key: Any = _KEY
    kind = "auto"

    def __post_init__(self):
        _check(self)


GRADIENTS = {"auto": Auto, "autodiff": Autodiff, "smoothed": Smoothed}


def as_gradient(gradient, owner: str) -> Autodiff | Smoothed | Auto:
    """`gradient` as an estimate object: one already, or its name (`GRADIENTS`)."""
    if isinstance(gradient, str):
        if gradient not in GRADIENTS:
            raise ValueError(
                f"{owner}: gradient must be jf.Auto(), jf.Autodiff(), jf.Smoothed() or one of "
                f"{list(GRADIENTS)}, got {gradient!r}"
            )
        return GRADIENTS[gradient]()
    if not isinstance(gradient, Auto | Autodiff | Smoothed):
        raise TypeError(
            f"{owner}: gradient must be jf.Auto(), jf.Autodiff() or jf.Smoothed(scale, n_pairs)"
        )
    return gradient
