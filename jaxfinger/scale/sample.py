"""Which points of the axes a sweep runs: the grid, or `n` random or Sobol points.

jf.sweep(axes, sample=jf.Sample("sobol", n=256))
"""

from __future__ import annotations

import dataclasses
import numbers

from ..io import numbers as io_numbers
from .axes import SAMPLES

__all__ = ["Sample"]


@dataclasses.dataclass(frozen=True)
class Sample:
    """How `jf.sweep` samples its axes (checked when built).

    Attributes:
      method: "grid" (every combination of the axes' values, the first axis slowest),
        "random" (uniform; log-uniform on a `log:` axis) or "sobol" (a scrambled-free Sobol
        sequence over the axes' ranges); see `jaxfinger.scale.axes.points`.
      n: number of points of "random" and "sobol" (>= 1); unused by "grid".
      seed: the seed of "random".
    """

    method: str = "grid"
    n: int | None = None
    seed: int = 0

    def __post_init__(self):
        if self.method not in SAMPLES:
            raise ValueError(f"Sample: method must be one of {list(SAMPLES)}, got {self.method!r}")
        n = self.n
        if self.method == "grid" and n is not None:
            raise ValueError("Sample: n is only for 'random' or 'sobol' (a grid has every point)")
        if self.method != "grid" and (
            n is None or isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1
        ):
            raise ValueError(
                f"Sample: n must be an integer >= 1 (points of a {self.method!r} sample), got {n!r}"
            )
        try:
            io_numbers.check_seed(self.seed, "seed")
        except ValueError as err:
            raise ValueError(f"Sample: {err}") from None
