"""What refinement returns: `RefineHistory` (per step), `RefineResult`, and the message that
says in words what happened.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


class RefineHistory(NamedTuple):
    """Per step `k` (leading axis), values at the iterate before update `k`."""

    cost: np.ndarray  # (n,) the optimised (smoothed) cost
    true_cost: np.ndarray  # (n,) the true, unsmoothed cost
    grad_norm: np.ndarray  # (n,) |d cost / d y|, unconstrained space
    smoothing: np.ndarray  # (n,) value of the smoothed gain (NaN: no smoothing)
    validation_cost: np.ndarray | None = None  # (n,) true cost on the validation data (NaN: none)


class RefineResult(NamedTuple):
    """Result of `refine`. Costs are Python floats; `true_cost_after <= true_cost_before`."""

    gains: Any  # the best gains by true cost (the start itself if nothing beat it)
    x: np.ndarray  # (dim,) their tuned coordinates
    true_cost_before: float  # true cost of gains0
    true_cost_after: float  # true cost of `gains`, same compiled program as the one before
    improved: bool
    best_step: int  # -1: the start; k: the iterate before update k (n_steps: the last iterate)
    history: RefineHistory
    y: np.ndarray  # (dim,) last unconstrained iterate (to continue)
    opt_state: Any  # optimiser state after the last step
    n_steps_run: int
    message: str  # what happened, in words
    compile_time_s: float
    run_time_s: float
    noise_floor: float = 0.0  # the decrease `improved` had to exceed (cost units)
    validation_cost_before: float = float("nan")  # on `validation` (NaN: no validation data)
    validation_cost_after: float = float("nan")
    criterion: str = "training"  # what selected the iterate: "training" or "validation"
    gradient: str = "autodiff"  # the gradient used: "autodiff" or "smoothed"
    gradient_cosine: float = float("nan")  # cos(autodiff, smoothed) at the start ("auto" only)
    gradient_reason: str = ""  # why that gradient
    parametrization: str = "logit"  # "logit" (saturating) or "box" (projected steps)
    optimizer: str = "adam"  # "adam", "lbfgs" or "custom" (an optax transformation passed in)


def outcome_message(
    message: str,
    hist: np.ndarray,
    n_run: int,
    sel,
    *,
    true_before: float,
    val_before: float,
    select_before: float,
    n_steps: int,
    smoothing,
    validated: bool,
) -> str:
    """`message` (a stop reason, or empty) followed by the outcome of `sel` (a
    `refine_select.Selection`): the improvement, or why the start came back unchanged."""
    smoothed = (
        "" if smoothing is None else f" (smoothing {smoothing.gain} from {smoothing.start:g})"
    )
    row = 1 if not validated else 4
    what = "true cost" if not validated else "validation cost"
    if sel.improved:
        message += (
            f"true cost {true_before:.6g} -> {sel.after:.6g} "
            f"({100 * (sel.after - true_before) / abs(true_before):+.3g} %)"
            + (
                ""
                if not validated
                else f", validation cost {val_before:.6g} -> {sel.val_after:.6g} "
                f"({100 * (sel.val_after - val_before) / abs(val_before):+.3g} %)"
            )
            + f", best at step {sel.best_step} of {n_steps}{smoothed}; noise floor {sel.floor:.3g}"
        )
    else:
        finite_hist = hist[row, :n_run][np.isfinite(hist[row, :n_run])]
        lowest = float(np.min(finite_hist)) if finite_hist.size else float("nan")
        if sel.rejected is None:
            message += (
                f"no iterate beat the start's {what} {select_before:.6g} (lowest seen "
                f"{lowest:.6g}){smoothed}; returned the start unchanged"
            )
        else:
            message += (
                f"the best iterate's {what} {sel.rejected:.6g} does not beat the start's "
                f"{select_before:.6g} by more than the noise floor {sel.floor:.3g}{smoothed}; "
                "returned the start unchanged"
            )
    return message
