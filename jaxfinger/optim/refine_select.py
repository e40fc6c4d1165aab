"""The choice of what refinement returns: the best iterate, recomputed with the program that
gave the start's cost, if it beats the start by more than the noise floor; else the start.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from . import holdout as holdout_lib
from .refine_step import TrueCost
from .space import to_gains


class Selection(NamedTuple):
    """The returned gains, their costs, and how they were chosen."""

    gains: Any
    x: np.ndarray  # (dim,) their tuned coordinates
    after: float  # true cost of `gains`
    val_after: float  # validation cost of `gains` (NaN: no validation data)
    floor: float  # the decrease an improvement had to exceed
    rejected: float | None  # the best iterate's selection cost when the floor rejected it
    best_step: int  # -1: the start
    improved: bool


def select(
    ev: TrueCost,
    best_y,
    best_step: int,
    *,
    gains0,
    x0: np.ndarray,
    hist: np.ndarray,
    noise_floor,
    true_before: float,
    val_before: float,
    select_before: float,
    dtype,
) -> Selection:
    """The best iterate `best_y` (of step `best_step`, -1: none beat the start) or the start.

    The floor: `noise_floor(gains0, gains_best)`, a number, or (None) the rounding floor, with
    the disagreement of the two programs that evaluated the start (`hist[1, 0]`) measured.
    """
    # Recompute the winner with the program that gave `true_before`, so that both reported
    # numbers are comparable to the last bit, and fall back to the start if it is not better.
    floor = 0.0
    rejected = None  # the best iterate's selection cost when the floor rejected it
    val_after = val_before
    if best_step >= 0:
        x_best = ev.x_of(best_y)
        after = ev.training(x_best)
        if ev.validation is not None:
            val_after = ev.on_validation(x_best)
        select_after = after if ev.validation is None else val_after
        if callable(noise_floor):
            floor = float(noise_floor(gains0, to_gains(ev.space, x_best, ev.base)))
        elif noise_floor is not None:
            floor = float(noise_floor)
        else:
            # Two compiled programs (the step's value_and_grad and the forward pass) evaluated
            # the start: their disagreement is rounding, measured.
            measured = (
                hist[1, 0] - true_before if ev.validation is None and _first_step_ran(hist) else 0.0
            )
            floor = holdout_lib.rounding_floor(select_before, dtype, measured)
        if not (select_before - select_after > floor):
            best_step = -1
            rejected = select_after
    if best_step < 0:
        gains, x_out, after, val_after = gains0, x0, true_before, val_before
    else:
        gains, x_out = to_gains(ev.space, x_best, ev.base), np.asarray(x_best)
    return Selection(gains, x_out, after, val_after, floor, rejected, best_step, best_step >= 0)


def _first_step_ran(hist: np.ndarray) -> bool:
    """Whether the first step ran and recorded a finite true cost (the measured rounding)."""
    return bool(hist.shape[1] > 0 and np.isfinite(hist[1, 0]))
