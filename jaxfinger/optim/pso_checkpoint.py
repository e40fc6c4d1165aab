"""The checkpoint of :func:`jaxfinger.optim.pso.minimize` (format ``jaxfinger.pso/1``): the
run's metadata, the history stacked from rows, saving, and loading after checking that the file
belongs to this run.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np

from ..io import checkpoint
from . import driver
from .pso_types import PSOHistory, PSOParams, PSOState

_CHECKPOINT_FORMAT = "jaxfinger.pso/1"


def _run_meta(
    state: PSOState,
    key,
    *,
    n_particles: int,
    n_iterations: int,
    bounds: str,
    params: PSOParams,
    x0,
    fingerprint: dict | None,
) -> dict:
    """What a checkpoint records of the run's settings (and a resumed run must match)."""
    dim = state.lower.shape[0]
    meta = {
        "format": _CHECKPOINT_FORMAT,
        "n_particles": n_particles,
        "dim": dim,
        "n_iterations": n_iterations,
        "bounds": bounds,
        "params": _params_meta(params),
        "init_key": _key_meta(key),
        "dtype": str(state.position.dtype),
    }
    if x0 is not None:
        meta["x0"] = [float(v) for v in np.asarray(x0, dtype=float).ravel()]
    if fingerprint is not None:
        meta["fingerprint"] = dict(fingerprint)
    return meta


def _empty_row(state: PSOState) -> PSOHistory:
    """A history row of the state's shapes and dtypes (the template of an empty history)."""
    return PSOHistory(
        best_fitness=state.global_best_fitness,
        mean_fitness=state.global_best_fitness,
        best_position=state.lower,
        positions=state.position,
    )


def _save(path, state: PSOState, history: PSOHistory, meta: dict, stopped_early: bool) -> None:
    """Writes the state and the history so far, atomically, with the run's metadata."""
    checkpoint.save(
        path,
        {"state": state, "history": history},
        metadata={
            **meta,
            "iteration": int(state.iteration),
            "stopped_early": stopped_early,
            "jax_version": jax.__version__,
        },
    )


def _stack_history(prior: PSOHistory | None, rows: list[PSOHistory], like: PSOHistory):
    """Concatenates a loaded history block and per-iteration rows into one PSOHistory."""
    fields = []
    for name in PSOHistory._fields:
        parts = [] if prior is None else [getattr(prior, name)]
        if rows:
            parts.append(jnp.stack([getattr(r, name) for r in rows]))
        if not parts:
            ref = getattr(like, name)
            parts.append(jnp.zeros((0, *ref.shape), ref.dtype))
        fields.append(parts[0] if len(parts) == 1 else jnp.concatenate(parts))
    return PSOHistory(*fields)


def _params_meta(params: PSOParams) -> dict:
    return {k: float(np.asarray(v)) for k, v in params._asdict().items()}


def _key_meta(key) -> list[int]:
    data = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
    return [int(v) for v in np.asarray(data).ravel()]


def _load_checkpoint(path, state: PSOState, empty_row: PSOHistory, meta: dict):
    """Loads a minimize checkpoint after checking it belongs to this run."""
    saved = driver.check_resume(path, meta, "PSO")
    k = int(saved["iteration"])
    like_history = jax.tree.map(lambda a: jnp.zeros((k, *a.shape), a.dtype), empty_row)
    tree, _ = checkpoint.load(path, {"state": state, "history": like_history})
    loaded: PSOState = tree["state"]
    for name in ("lower", "upper", "scale"):
        if not np.array_equal(np.asarray(getattr(loaded, name)), np.asarray(getattr(state, name))):
            raise ValueError(
                f"checkpoint {os.fspath(path)!r} was written for different {name!r} bounds "
                f"({np.asarray(getattr(loaded, name))} vs {np.asarray(getattr(state, name))})"
            )
    return loaded, tree["history"]
