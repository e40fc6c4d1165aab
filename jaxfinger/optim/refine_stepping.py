"""How refinement steps: the optimiser, Adam's learning rate, and the coordinates it steps in.

refine.refine(cost, gains0, space, stepping=refine.Stepping("lbfgs", parametrization="box"))
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from .refine_optimizers import check_optimizer
from .reparam import PARAMETRIZATIONS

__all__ = ["Stepping"]


@dataclasses.dataclass(frozen=True)
class Stepping:
    """The optimiser of `refine.refine` and the coordinates `y` it acts on (checked when built).

    Attributes:
      optimizer: "adam" (or None: `DEFAULT_OPTIMIZER`, Adam with its learning rate as data),
        "lbfgs" (`LBFGS`: L-BFGS with a zoom line search, one update with its line search per
        step, for smooth costs; where `jf.Auto()` chooses the smoothed gradient it falls back
        to Adam, reported), or any optax `GradientTransformation` acting on `y`.
      learning_rate: Adam's learning rate (None: `DEFAULT_LEARNING_RATE`, 1e-2; with "lbfgs":
        its Adam fallback's); not with an optax optimizer.
      parametrization: "logit" (`y = logit(u)`, saturates on a face of the box) or "box"
        (`y = u` in [0, 1], projected after each step: moves along a face; L-BFGS line-searches
        along the projected path `clip(y + t d, 0, 1)`).
    """

    optimizer: Any = None
    learning_rate: float | None = None
    parametrization: str = "logit"

    def __post_init__(self):
        lr = self.learning_rate
        if lr is not None and not (isinstance(lr, int | float) and 0 < lr < math.inf):
            raise ValueError(f"Stepping: learning_rate must be a finite number > 0, got {lr!r}")
        if self.parametrization not in PARAMETRIZATIONS:
            raise ValueError(
                f"Stepping: parametrization must be one of {list(PARAMETRIZATIONS)}, got "
                f"{self.parametrization!r}"
            )
        try:
            check_optimizer(self.optimizer, lr)
        except ValueError as err:
            raise ValueError(f"Stepping: {err}") from None
