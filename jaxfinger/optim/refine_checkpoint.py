"""The checkpoint of `refine` (format `jaxfinger.refine/2`): the run's metadata, the check
that a file belongs to this run, and the tree of the loop's state that it stores.
"""

from __future__ import annotations

import os

import jax.numpy as jnp
import numpy as np

from . import driver
from .refine_options import RefineOptions
from .space import SearchSpace

_CHECKPOINT_FORMAT = "jaxfinger.refine/2"  # /2: a fifth history row (validation cost)


def run_meta(
    space: SearchSpace, x0: np.ndarray, opts: RefineOptions, *, dtype, validated: bool, fingerprint
) -> dict:
    """What a checkpoint records of the run's settings (and a resumed run must match)."""
    meta = {
        "format": _CHECKPOINT_FORMAT,
        "n_steps": opts.n_steps,
        "space": space.as_dict(),
        "x0": x0.tolist(),
        "smoothing": None if opts.smoothing is None else dict(opts.smoothing._asdict()),
        "dtype": str(np.dtype(dtype)),
        "learning_rate": opts.learning_rate if opts.kind != "custom" else None,
        "validation": validated,
        "parametrization": opts.param,
        "gradient": opts.gradient,
        "smoothing_scale": float(opts.smoothing_scale),
        "n_pairs": int(opts.n_pairs),
    }
    if opts.kind == "lbfgs":
        # Absent for Adam: checkpoints from before L-BFGS still resume.
        meta["optimizer"] = opts.kind
    if fingerprint is not None:
        meta["fingerprint"] = dict(fingerprint)
    return meta


def check_resume(checkpoint_path, meta: dict) -> dict:
    """The saved metadata, after checking the checkpoint belongs to this run (else ValueError)."""
    saved_meta = driver.check_resume(checkpoint_path, meta, "refine")
    if saved_meta.get("optimizer", "adam") != meta.get("optimizer", "adam"):
        raise ValueError(
            f"refine checkpoint {os.fspath(checkpoint_path)!r} does not match this run: "
            f"optimizer: checkpoint {saved_meta.get('optimizer', 'adam')!r} vs now "
            f"{meta.get('optimizer', 'adam')!r}; pass the same optimizer or remove the file"
        )
    return saved_meta


def state_tree(y, opt_state, best_y, best_cost, best_step, hist, step, dtype) -> dict:
    """The pytree a checkpoint stores after `step` steps (also the template to load it into)."""
    return {
        "y": y,
        "opt_state": opt_state,
        "best_y": best_y,
        "best_cost": jnp.asarray(best_cost, dtype),
        "best_step": jnp.asarray(best_step, jnp.int32),
        "history": jnp.asarray(hist, dtype),
        "step": jnp.asarray(step, jnp.int32),
    }
