"""How the costs of one gains vector over a batch of scenarios become one number.

    jf.Mean()        # mean over the B scenarios
    jf.Worst()       # the largest cost
    jf.CVaR(0.2)     # mean of the worst 20 % (Rockafellar & Uryasev 2000)

Each is a small frozen object (hashable, compared by value) naming one of
`jf.optim.robust.AGGREGATES`; `aggregate_costs` computes it.
"""

from __future__ import annotations

import dataclasses

from .robust import AGGREGATES, cvar_weights

__all__ = ["CVaR", "Mean", "Worst", "as_aggregate"]


@dataclasses.dataclass(frozen=True)
class Mean:
    """The mean cost over the batch."""

    name = "mean"
    alpha = 0.2  # unused; the value `aggregate_costs` takes by default


@dataclasses.dataclass(frozen=True)
class Worst:
    """The worst (largest) cost over the batch."""

    name = "worst"
    alpha = 0.2


@dataclasses.dataclass(frozen=True)
class CVaR:
    """CVaR_alpha: the mean of the worst `alpha` fraction of the batch (alpha in (0, 1])."""

    alpha: float = 0.2
    name = "cvar"

    def __post_init__(self):
        cvar_weights(1, self.alpha)  # ValueError naming alpha and its range


def as_aggregate(aggregate, alpha: float = 0.2):
    """`Mean()`, `Worst()` or `CVaR(alpha)` from an aggregate object or its name."""
    if isinstance(aggregate, Mean | Worst | CVaR):
        return aggregate
    if aggregate == "mean":
        return Mean()
    if aggregate == "worst":
        return Worst()
    if aggregate == "cvar":
        return CVaR(alpha)
    raise ValueError(
        f"aggregate must be jf.Mean(), jf.Worst(), jf.CVaR(alpha) or one of {list(AGGREGATES)}, "
        f"got {aggregate!r}"
    )
