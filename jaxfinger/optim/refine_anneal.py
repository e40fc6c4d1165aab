"""Annealing one untuned gain during refinement (`Smoothing`): its schedule, and its checks.

The smoothed gain (by default the reaching boundary layer `phi`) moves from a width down to the
gain's true value over the early steps; the last steps optimise the true cost itself.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from .space import SearchSpace


class Smoothing(NamedTuple):
    """Anneal one gain from `start` to its true value (the value in `gains0`) over the steps.

    Step `k` of `n_steps` uses, with `n_a = max(1, round(fraction n_steps))` and `u = k / n_a`:
    `"linear"`: `start + (true - start) u`; `"geometric"`: `start (floor/start)^u`, with
    `floor = max(true, 1e-3 start)`; and the true value for `k >= n_a`.
    """

    gain: str = "phi"  # name of the gain (NFTSM, NA-SMC: the reaching boundary layer, rad)
    start: float = 0.01  # initial value (for phi: a boundary-layer width in units of s)
    fraction: float = 0.7  # fraction of the steps spent annealing
    kind: str = "geometric"  # "linear" or "geometric"


def smoothing_value(smoothing: Smoothing, true_value: float, step: int, n_steps: int) -> float:
    """The smoothed gain's value at `step` (host-side; passed to the jitted step as data)."""
    n_anneal = max(1, int(round(smoothing.fraction * n_steps)))
    if step >= n_anneal:
        return float(true_value)
    u = step / n_anneal
    if smoothing.kind == "linear":
        return float(smoothing.start + (true_value - smoothing.start) * u)
    floor = max(float(true_value), 1e-3 * smoothing.start)
    return float(smoothing.start * (floor / smoothing.start) ** u)


def schedule_fn(smoothing: Smoothing | None, true_value, n_steps: int, dtype):
    """The schedule `k -> ` value of the smoothed gain at step `k`, a `dtype` scalar (data of
    the jitted step); NaN at every step without smoothing (unused; a fixed abstract signature).
    """

    def schedule(k):
        if smoothing is None:
            return jnp.asarray(np.nan, dtype)  # unused by the step; fixed abstract signature
        return jnp.asarray(smoothing_value(smoothing, true_value, k, n_steps), dtype)

    return schedule


def check_smoothing(smoothing: Smoothing | None, gains0, space: SearchSpace) -> str | None:
    """The smoothed gain's name (None without smoothing), after checking the schedule.

    Raises:
      ValueError: a gain that is unknown or tuned, an unknown kind, a fraction outside (0, 1],
        a start <= 0.
    """
    smooth_gain = None
    if smoothing is not None:
        smooth_gain = smoothing.gain
        if smooth_gain not in gains0._fields:
            raise ValueError(
                f"smoothing gain {smooth_gain!r} is not a gain of {type(gains0).__name__} "
                f"({list(gains0._fields)})"
            )
        if smooth_gain in space.gain_names:
            raise ValueError(f"smoothing gain {smooth_gain!r} is also tuned; pick an untuned gain")
        if smoothing.kind not in ("linear", "geometric"):
            raise ValueError(
                f"smoothing.kind must be 'linear' or 'geometric', got {smoothing.kind!r}"
            )
        if not (0.0 < smoothing.fraction <= 1.0):
            raise ValueError(f"smoothing.fraction must be in (0, 1], got {smoothing.fraction}")
        if not smoothing.start > 0:
            raise ValueError(f"smoothing.start must be > 0, got {smoothing.start}")
    return smooth_gain
