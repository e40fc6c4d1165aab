"""How refinement keeps gains in their search box: a vector `y` the optimiser moves freely.

    z = log10(g) (log-flagged gains) or g;   u = (z - z_lo) / (z_hi - z_lo) in [0, 1]
    "logit": y = logit(u), g = inverse(z_lo + (z_hi - z_lo) sigmoid(y))   (every y inside)
    "box":   y = u in [0, 1], projected after every step                 (moves along a face)

No optax here: the maps are plain JAX (`jaxfinger.optim.refine` re-exports them).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .space import SearchSpace, to_gains, to_internal, to_user

# Start points on (or within EDGE of) a box face are pulled inside: logit(0) is -inf.
_EDGE = 1e-6


def _internal_box(space: SearchSpace):
    """The box in search coordinates, host-side NumPy (constants of the compiled step)."""
    log = np.asarray(space.log, dtype=bool)
    lo, hi = np.asarray(space.lower, dtype=float), np.asarray(space.upper, dtype=float)
    lo_z = np.where(log, np.log10(np.where(log, lo, 1.0)), lo)
    hi_z = np.where(log, np.log10(np.where(log, hi, 1.0)), hi)
    return lo_z, hi_z, log


def to_unconstrained(space: SearchSpace, x):
    """`y = logit(u)` (dim,) of gains `x` (dim,) inside the box (faces pulled in by 1e-6)."""
    lo_z, hi_z, log = _internal_box(space)
    z = to_internal(jnp.asarray(x), log)
    u = jnp.clip((z - lo_z) / (hi_z - lo_z), _EDGE, 1.0 - _EDGE)
    return jnp.log(u) - jnp.log1p(-u)


def from_unconstrained(space: SearchSpace, y):
    """Gains `x` (dim,) of an unconstrained `y` (dim,): always inside `[lower, upper]`."""
    lo_z, hi_z, log = _internal_box(space)
    y = jnp.asarray(y)
    z = (lo_z + (hi_z - lo_z) * jax.nn.sigmoid(y)).astype(y.dtype)
    return to_user(z, log, np.asarray(space.lower), np.asarray(space.upper)).astype(y.dtype)


#: How refinement keeps the gains in their box: "logit" (y = logit(u), every y inside; the
#: gradient vanishes near a face, so an optimum on a face freezes) or "box" (y = u in [0, 1],
#: projected after every step: moves along a face, leaves it when the gradient says so).
PARAMETRIZATIONS = ("logit", "box")


def to_box(space: SearchSpace, x):
    """`u` (dim,) in [0, 1]: normalised search coordinates of gains `x` (log10 where flagged)."""
    lo_z, hi_z, log = _internal_box(space)
    z = to_internal(jnp.asarray(x), log)
    return jnp.clip((z - lo_z) / (hi_z - lo_z), 0.0, 1.0)


def from_box(space: SearchSpace, u):
    """Gains `x` (dim,) of normalised coordinates `u` (clipped into [0, 1] first)."""
    lo_z, hi_z, log = _internal_box(space)
    u = jnp.clip(jnp.asarray(u), 0.0, 1.0)
    z = (lo_z + (hi_z - lo_z) * u).astype(u.dtype)
    return to_user(z, log, np.asarray(space.lower), np.asarray(space.upper)).astype(u.dtype)


def _to_y(space, x, param):
    return to_box(space, x) if param == "box" else to_unconstrained(space, x)


def _from_y(space, y, param):
    return from_box(space, y) if param == "box" else from_unconstrained(space, y)


def reparametrize(cost: Callable, space: SearchSpace, base_gains, data: tuple = ()) -> Callable:
    """`y -> cost(to_gains(space, from_unconstrained(space, y), base_gains), *data)` (checks)."""

    def f(y):
        return cost(to_gains(space, from_unconstrained(space, y), base_gains), *data)

    return f
