"""`refine`'s settings, checked once (in the order `refine` always checked them) and passed
whole as a `RefineOptions`.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..io import checkpoint as checkpoint_lib
from . import smoothing as smoothing_lib
from .refine_anneal import Smoothing, check_smoothing
from .refine_optimizers import DEFAULT_LEARNING_RATE, DEFAULT_OPTIMIZER, LBFGS, check_optimizer
from .reparam import PARAMETRIZATIONS
from .space import SearchSpace


class RefineOptions(NamedTuple):
    """How `refine` runs (validated)."""

    kind: str  # the optimiser: "adam", "lbfgs" or "custom"
    optimizer: Any  # its optax transformation
    learning_rate: float  # Adam's (default `DEFAULT_LEARNING_RATE`)
    n_steps: int
    smoothing: Smoothing | None
    smooth_gain: str | None  # the smoothed gain's name (None: no smoothing)
    param: str  # the parametrization, "logit" or "box"
    gradient: str  # "autodiff", "smoothed" or "auto"
    smoothing_scale: float
    n_pairs: int
    key: Any  # key of the smoothed estimates (None: `PRNGKey(0)`)


def check_options(
    gains0, space: SearchSpace, stepping, gradient, run, n_steps, smoothing
) -> RefineOptions:
    """`refine`'s arguments as `RefineOptions`; a ValueError naming the first bad one.

    `stepping` is a `refine.Stepping`, `gradient` a `Autodiff`/`Smoothed`/`Auto` (scale and
    pairs default to `smoothing.DEFAULT_SCALE`, `DEFAULT_PAIRS`), `run` a `LoopControl`.
    """
    optimizer, learning_rate = stepping.optimizer, stepping.learning_rate
    parametrization, key = stepping.parametrization, gradient.key
    checkpoint_path, checkpoint_every = run.checkpoint, run.every
    resume, fingerprint = run.resume, run.fingerprint
    smoothing_scale = smoothing_lib.DEFAULT_SCALE if gradient.scale is None else gradient.scale
    n_pairs = smoothing_lib.DEFAULT_PAIRS if gradient.n_pairs is None else gradient.n_pairs
    gradient = gradient.kind
    kind = check_optimizer(optimizer, learning_rate, gradient)
    learning_rate = DEFAULT_LEARNING_RATE if learning_rate is None else learning_rate
    optimizer = {"adam": DEFAULT_OPTIMIZER, "lbfgs": LBFGS}.get(kind, optimizer)
    n_steps = _check_settings(
        learning_rate,
        n_steps,
        checkpoint_every,
        parametrization,
        gradient,
        smoothing_scale,
        n_pairs,
    )
    _check_checkpointing(checkpoint_path, resume, fingerprint)
    smooth_gain = check_smoothing(smoothing, gains0, space)
    return RefineOptions(
        kind,
        optimizer,
        learning_rate,
        n_steps,
        smoothing,
        smooth_gain,
        parametrization,
        gradient,
        smoothing_scale,
        n_pairs,
        key,
    )


def _check_settings(
    learning_rate, n_steps, checkpoint_every, parametrization, gradient, smoothing_scale, n_pairs
) -> int:
    """Checks the numbers and names; `n_steps` as an int."""
    if not (isinstance(learning_rate, int | float) and 0 < learning_rate < float("inf")):
        raise ValueError(f"learning_rate must be a finite number > 0, got {learning_rate!r}")
    if not (isinstance(n_steps, int | np.integer) and n_steps >= 1):
        raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
    n_steps = int(n_steps)
    if checkpoint_every is not None and not (
        isinstance(checkpoint_every, int) and checkpoint_every >= 1
    ):
        raise ValueError(
            f"checkpoint_every must be None or an integer >= 1, got {checkpoint_every}"
        )
    if parametrization not in PARAMETRIZATIONS:
        raise ValueError(
            f"parametrization must be one of {list(PARAMETRIZATIONS)}, got {parametrization!r}"
        )
    if gradient not in smoothing_lib.GRADIENTS:
        raise ValueError(
            f"gradient must be one of {list(smoothing_lib.GRADIENTS)}, got {gradient!r}"
        )
    if not (isinstance(smoothing_scale, int | float) and 0 < smoothing_scale < float("inf")):
        raise ValueError(f"smoothing_scale must be a finite number > 0, got {smoothing_scale!r}")
    if isinstance(n_pairs, bool) or not (isinstance(n_pairs, int) and n_pairs >= 1):
        raise ValueError(f"n_pairs must be an integer >= 1, got {n_pairs!r}")
    return n_steps


def _check_checkpointing(checkpoint_path, resume, fingerprint) -> None:
    if resume and checkpoint_path is None:
        raise ValueError("resume=True requires checkpoint_path")
    if checkpoint_path is not None:
        checkpoint_lib.check_path(checkpoint_path)  # a folder in its place fails before any work
    if fingerprint is not None and not isinstance(fingerprint, dict):
        raise ValueError(f"fingerprint must be None or a dict, got {type(fingerprint).__name__}")
