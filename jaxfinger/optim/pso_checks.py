"""Argument checks of PSO: integers, bounds mode, hyperparameters, the box and a start point.

They check only concrete values: under jit/vmap the checks were done by the caller.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .pso_types import BOUNDS_MODES, Array, PSOParams


def _is_concrete(x: Any) -> bool:
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(x))


def _check_positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _check_bounds_mode(bounds: str) -> None:
    if bounds not in BOUNDS_MODES:
        raise ValueError(f"bounds must be one of {BOUNDS_MODES}, got {bounds!r}")


def _check_params(params: PSOParams) -> None:
    if not isinstance(params, PSOParams):
        raise ValueError(f"params must be a PSOParams, got {type(params).__name__}")
    if not _is_concrete(params):
        return
    ranges = {
        "w_start": (0.0, 1.2, "in [0, 1.2]"),
        "w_end": (0.0, 1.2, "in [0, 1.2]"),
        "c1": (0.0, np.inf, ">= 0"),
        "c2": (0.0, np.inf, ">= 0"),
    }
    for name, (lo, hi, text) in ranges.items():
        v = np.asarray(getattr(params, name), dtype=float)
        if not (np.all(v >= lo) and np.all(v <= hi)):
            raise ValueError(f"PSOParams.{name} must be {text}, got {v}")
    v = np.asarray(params.v_max_frac, dtype=float)
    if not np.all(v > 0):
        raise ValueError(f"PSOParams.v_max_frac must be > 0 (inf disables clamping), got {v}")


def _prepare_bounds(lower, upper, scale) -> tuple[Array, Array, Array]:
    """Converts and validates bounds; returns ``lower, upper`` (dim,) float, ``scale`` bool."""
    lower = jnp.asarray(lower)
    upper = jnp.asarray(upper)
    dtype = jnp.result_type(lower.dtype, upper.dtype, float)
    if lower.ndim > 1 or upper.ndim > 1:
        raise ValueError(
            f"lower and upper must be scalars or 1-D (dim,) arrays, got shapes {lower.shape} "
            f"and {upper.shape}"
        )
    try:
        lower, upper = jnp.broadcast_arrays(jnp.atleast_1d(lower), jnp.atleast_1d(upper))
    except ValueError:
        raise ValueError(
            f"lower and upper must have the same shape (dim,), got {lower.shape} and {upper.shape}"
        ) from None
    lower = lower.astype(dtype)
    upper = upper.astype(dtype)
    dim = lower.shape[0]
    if scale is None:
        scale = jnp.zeros((dim,), dtype=bool)
    else:
        scale = jnp.asarray(scale)
        if scale.dtype != bool or scale.ndim > 1 or scale.size not in (1, dim):
            raise ValueError(
                f"scale must be a boolean array of shape ({dim},) (True: log10 search), got "
                f"dtype {scale.dtype} shape {scale.shape}"
            )
        scale = jnp.broadcast_to(scale, (dim,))
    if _is_concrete((lower, upper, scale)):
        lo, hi, sc = np.asarray(lower), np.asarray(upper), np.asarray(scale)
        for i in range(dim):
            if not (np.isfinite(lo[i]) and np.isfinite(hi[i])):
                raise ValueError(
                    f"lower and upper must be finite; lower[{i}] = {lo[i]}, upper[{i}] = {hi[i]}"
                )
            if not lo[i] < hi[i]:
                raise ValueError(
                    f"lower must be < upper elementwise; lower[{i}] = {lo[i]} >= "
                    f"upper[{i}] = {hi[i]}"
                )
            if sc[i] and not lo[i] > 0:
                raise ValueError(
                    f"scale[{i}] is True (log10 search) but lower[{i}] = {lo[i]} is not > 0; "
                    "log-scale coordinates need 0 < lower < upper"
                )
    return lower, upper, scale


def _check_x0(x0: Any, lower: Array, upper: Array) -> Array:
    """`x0` as a (dim,) array of the bounds' dtype, checked to lie in `[lower, upper]`."""
    x = jnp.asarray(x0, dtype=lower.dtype)
    if x.shape != lower.shape:
        raise ValueError(f"x0 must have shape {lower.shape} (dim,), got {x.shape}")
    if _is_concrete(x):
        xv, lo, hi = np.asarray(x), np.asarray(lower), np.asarray(upper)
        bad = np.flatnonzero(~(np.isfinite(xv) & (xv >= lo) & (xv <= hi)))
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"x0[{i}] = {xv[i]} must be finite and inside [lower, upper] = "
                f"[{lo[i]}, {hi[i]}] (clip the start into the box)"
            )
    return x


# Always compiled (also when called eagerly) so that every path initialises bit for bit alike:
