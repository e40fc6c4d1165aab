"""The PSO algorithm as three pure functions over a :class:`PSOState`: :func:`init`,
:func:`ask` (positions to evaluate, user space) and :func:`tell` (update the bests, move the
swarm), plus :func:`best_position`. See :mod:`jaxfinger.optim.pso` for the update rule.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp

from .pso_checks import (
    _check_bounds_mode,
    _check_params,
    _check_positive_int,
    _check_x0,
    _prepare_bounds,
)
from .pso_types import DEFAULT_PARAMS, Array, PSOParams, PSOState
from .space import to_internal, to_user


def _internal_bounds(state: PSOState) -> tuple[Array, Array]:
    return to_internal(state.lower, state.scale), to_internal(state.upper, state.scale)


def init(
    key: Array,
    lower: Any,
    upper: Any,
    n_particles: int,
    params: PSOParams = DEFAULT_PARAMS,
    scale: Any = None,
    *,
    n_iterations: int = 30,
    x0: Any = None,
) -> PSOState:
    """Initialises a swarm uniformly in the box (log-uniformly on log-scale coordinates).

    Args:
        key: PRNG key (``jax.random.key`` or ``jax.random.PRNGKey``).
        lower: (dim,) lower bounds, user space (a scalar is broadcast against ``upper``).
        upper: (dim,) upper bounds, ``lower < upper`` elementwise.
        n_particles: number of particles ``n >= 1`` (static).
        params: hyperparameters; ``v_max_frac`` sets the initial velocities, uniform in
            ``[-v_max, v_max]`` (capped at the range).
        scale: optional (dim,) bool; True searches that coordinate in log10 space (its bounds
            must then be > 0).
        n_iterations: total iterations planned; the inertia weight decreases linearly over
            them. Stored in the state so that a resumed run keeps the same schedule.
        x0: optional (dim,) start inside the box (user space), e.g. the current gains: it
            replaces particle 0's initial position (its velocity stays random), so the start is
            always evaluated and the result is never worse than it. ``None``: all particles
            random (the same state as without the argument).

    Returns:
        The initial :class:`PSOState` (iteration 0, bests at +inf).

    Raises:
        ValueError: on invalid ``n_particles``, ``n_iterations``, bounds, scale, params or x0.
    """
    n = _check_positive_int("n_particles", n_particles)
    n_iterations = _check_positive_int("n_iterations", n_iterations)
    _check_params(params)
    lower, upper, scale = _prepare_bounds(lower, upper, scale)
    if x0 is not None:
        x0 = _check_x0(x0, lower, upper)
    return _init(key, lower, upper, scale, params, n_iterations, x0, n_particles=n)


# n_iterations is traced (it only fills a state field): one compilation serves every budget.
@partial(jax.jit, static_argnames=("n_particles",))
def _init(key, lower, upper, scale, params, n_iterations, x0=None, *, n_particles) -> PSOState:
    n = n_particles
    dtype = lower.dtype
    dim = lower.shape[0]
    lo, hi = to_internal(lower, scale), to_internal(upper, scale)
    k_state, k_pos, k_vel = jax.random.split(key, 3)
    u = jax.random.uniform(k_pos, (n, dim), dtype=dtype)
    position = jnp.clip(lo + u * (hi - lo), lo, hi)
    if x0 is not None:  # a pytree None: a separate, static branch of the trace
        position = position.at[0].set(jnp.clip(to_internal(x0, scale), lo, hi))
    v0 = jnp.minimum(params.v_max_frac * (hi - lo), hi - lo)
    velocity = jax.random.uniform(k_vel, (n, dim), dtype=dtype, minval=-1.0, maxval=1.0) * v0
    return PSOState(
        position=position,
        velocity=velocity,
        best_position=position,
        best_fitness=jnp.full((n,), jnp.inf, dtype=dtype),
        global_best_position=position[0],
        global_best_fitness=jnp.asarray(jnp.inf, dtype=dtype),
        lower=lower,
        upper=upper,
        scale=scale,
        key=k_state,
        iteration=jnp.asarray(0, dtype=jnp.int32),
        n_iterations=jnp.asarray(n_iterations, dtype=jnp.int32),
    )


@jax.jit
def ask(state: PSOState) -> Array:
    """Returns the positions to evaluate next.

    Args:
        state: current state.

    Returns:
        (n, dim) positions in user (linear) space, inside ``[lower, upper]``.
    """
    return to_user(state.position, state.scale, state.lower, state.upper)


def _inertia(state: PSOState, params: PSOParams) -> Array:
    dtype = state.position.dtype
    t = state.iteration.astype(dtype)
    span = jnp.maximum(state.n_iterations - 1, 1).astype(dtype)
    # Clamped so that tells beyond the horizon keep w_end instead of extrapolating.
    frac = jnp.clip(t / span, 0.0, 1.0)
    return params.w_start + (params.w_end - params.w_start) * frac


def _apply_bounds(x, v, lo, hi, mode: str, key):
    """Brings positions back into ``[lo, hi]`` (internal space); see :data:`BOUNDS_MODES`."""
    out = (x < lo) | (x > hi)
    width = hi - lo
    if mode == "clip":
        return jnp.clip(x, lo, hi), jnp.where(out, 0.0, v)
    if mode == "reflect":
        # Fold onto [lo, hi] with a triangle wave: exact mirror images for any overshoot,
        # including several widths (possible only when v_max_frac > 1).
        s = (x - lo) / width
        y = jnp.mod(x - lo, 2.0 * width)
        y = jnp.where(y > width, 2.0 * width - y, y)
        folded = jnp.clip(lo + y, lo, hi)
        odd = jnp.mod(jnp.floor(s), 2.0) == 1.0  # odd number of wall hits: velocity reversed
        return jnp.where(out, folded, x), jnp.where(out & odd, -v, v)
    if mode == "random":
        u = jax.random.uniform(key, x.shape, dtype=x.dtype)
        return jnp.where(out, jnp.clip(lo + u * width, lo, hi), x), jnp.where(out, 0.0, v)
    _check_bounds_mode(mode)
    raise AssertionError("unreachable")


@partial(jax.jit, static_argnames=("bounds",))
def tell(
    state: PSOState, fitness: Array, params: PSOParams = DEFAULT_PARAMS, *, bounds: str = "reflect"
) -> PSOState:
    """Updates the bests with the fitness of :func:`ask`'s positions, then moves the swarm.

    Args:
        state: state whose positions were evaluated.
        fitness: (n,) fitness of ``ask(state)`` (lower is better). Non-finite values (NaN,
            +-inf) are treated as ``+inf`` and never become a best.
        params: hyperparameters (may be traced; see :class:`PSOParams`).
        bounds: bound handling, one of :data:`BOUNDS_MODES` (static).

    Returns:
        The next state: bests updated, positions and velocities moved, key split, iteration
        counter incremented.

    Raises:
        ValueError: if ``fitness`` does not have shape (n,) or ``bounds`` is unknown.
    """
    _check_bounds_mode(bounds)
    fitness = jnp.asarray(fitness)
    if fitness.shape != state.best_fitness.shape:
        raise ValueError(
            f"fitness must have shape (n_particles,) = {state.best_fitness.shape}, got "
            f"{fitness.shape} (does f return a scalar?)"
        )
    dtype = state.position.dtype
    fitness = fitness.astype(dtype)
    fitness = jnp.where(jnp.isfinite(fitness), fitness, jnp.inf)

    # Strict `<`: ties and +inf never replace an existing best.
    improved = fitness < state.best_fitness
    best_fitness = jnp.where(improved, fitness, state.best_fitness)
    best_position = jnp.where(improved[:, None], state.position, state.best_position)
    i_best = jnp.argmin(best_fitness)
    g_improved = best_fitness[i_best] < state.global_best_fitness
    global_best_fitness = jnp.where(g_improved, best_fitness[i_best], state.global_best_fitness)
    global_best_position = jnp.where(g_improved, best_position[i_best], state.global_best_position)

    key, k_r1, k_r2, k_bounds = jax.random.split(state.key, 4)
    shape = state.position.shape
    r1 = jax.random.uniform(k_r1, shape, dtype=dtype)
    r2 = jax.random.uniform(k_r2, shape, dtype=dtype)
    x = state.position
    w = _inertia(state, params)
    v = (
        w * state.velocity
        + params.c1 * r1 * (best_position - x)
        + params.c2 * r2 * (global_best_position[None, :] - x)
    )
    lo, hi = _internal_bounds(state)
    v_max = params.v_max_frac * (hi - lo)
    v = jnp.clip(v, -v_max, v_max).astype(dtype)
    x, v = _apply_bounds(x + v, v, lo, hi, bounds, k_bounds)

    return state._replace(
        position=x.astype(dtype),
        velocity=v.astype(dtype),
        best_position=best_position,
        best_fitness=best_fitness,
        global_best_position=global_best_position,
        global_best_fitness=global_best_fitness,
        key=key,
        iteration=state.iteration + 1,
    )


@jax.jit
def best_position(state: PSOState) -> Array:
    """Returns the swarm's best position so far, (dim,), in user space."""
    return to_user(state.global_best_position, state.scale, state.lower, state.upper)
