"""Several independent PSO swarms in one computation: :func:`minimize_batch`, one vmapped,
jitted ``lax.scan`` over swarms of different keys and/or hyperparameters.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .pso_ask_tell import _init, best_position
from .pso_checks import _check_bounds_mode, _check_params, _check_positive_int, _prepare_bounds
from .pso_scan import run
from .pso_types import Array, PSOParams, PSOResult


@partial(jax.jit, static_argnames=("n_particles", "n_iterations", "param_axes"))
def _init_batch(keys, lower, upper, scale, params, *, n_particles, n_iterations, param_axes):
    def one(key, p):
        return _init(key, lower, upper, scale, p, n_iterations, n_particles=n_particles)

    return jax.vmap(one, in_axes=(0, param_axes))(keys, params)


# Initialisation and iterations are compiled separately on purpose, as in `minimize`: in one
# program XLA may simplify them together (e.g. fold the now-constant schedule horizon), and the
# batch would then differ from the swarms run one by one in the last bits.
@partial(jax.jit, static_argnames=("f", "evaluate", "bounds", "n_iterations", "param_axes"))
def _run_batch(states, params, data, *, f, evaluate, bounds, n_iterations, param_axes):
    def one(state, p):
        return run(f, state, p, n_iterations, data=data, bounds=bounds, evaluate=evaluate)

    return jax.vmap(one, in_axes=(0, param_axes))(states, params)


def minimize_batch(
    f: Callable | None,
    lower: Any,
    upper: Any,
    *,
    keys: Array,
    data: tuple = (),
    n_particles: int = 20,
    n_iterations: int = 30,
    params: PSOParams | None = None,
    scale: Any = None,
    bounds: str = "reflect",
    evaluate: Callable | None = None,
) -> PSOResult:
    """Runs ``n_swarms`` independent swarms as one vmapped, jitted computation.

    Swarm ``s`` equals ``minimize(f, lower, upper, key=keys[s], params=params_s, ...)``
    (``params_s``: swarm ``s``'s hyperparameters); all swarms run the full budget (no stall
    stopping, no checkpoints: the computation is a single ``lax.scan``).

    Args:
        f: fitness of ONE position, ``f(x, *data)``, (dim,) -> ().
        lower: (dim,) lower bounds, shared by all swarms.
        upper: (dim,) upper bounds.
        data: extra arguments of ``f``, shared by every swarm.
        keys: (n_swarms,) typed keys or (n_swarms, 2) raw keys, one per swarm (e.g.
            ``jax.random.split(key, n_swarms)``).
        n_particles: particles per swarm.
        n_iterations: iterations per swarm.
        params: :class:`PSOParams` whose fields are scalars (shared) or (n_swarms,) arrays
            (one value per swarm), e.g. to compare hyperparameters in one run.
        scale: optional (dim,) bool log-scale flags.
        bounds: bound handling, one of :data:`BOUNDS_MODES`.
        evaluate: optional batched fitness (n, dim) -> (n,) per swarm; it is vmapped over
            swarms.

    Returns:
        A :class:`PSOResult` whose arrays (best_position (n_swarms, dim), best_fitness
        (n_swarms,), history with leading (n_swarms, n_iterations), state) carry a leading
        swarm axis.
    """
    if evaluate is None and not callable(f):
        raise ValueError("f must be callable (or pass evaluate)")
    n_particles = _check_positive_int("n_particles", n_particles)
    n_iterations = _check_positive_int("n_iterations", n_iterations)
    _check_bounds_mode(bounds)
    params = PSOParams() if params is None else params
    _check_params(params)
    lower, upper, scale = _prepare_bounds(lower, upper, scale)
    keys = _check_keys(keys)
    param_axes = _param_axes(params, keys.shape[0])
    params = PSOParams(*[jnp.asarray(p) for p in params])
    kwargs = dict(
        f=None if evaluate is not None else f,
        evaluate=evaluate,
        bounds=bounds,
        n_iterations=n_iterations,
        param_axes=param_axes,
    )
    state, history, compile_time_s, run_time_s = _init_and_run(
        keys, lower, upper, scale, params, data, n_particles=n_particles, **kwargs
    )
    return PSOResult(
        best_position=jax.vmap(best_position)(state),
        best_fitness=state.global_best_fitness,
        history=history,
        state=state,
        n_iterations_run=n_iterations,
        stopped_early=False,
        compile_time_s=compile_time_s,
        run_time_s=run_time_s,
    )


def _check_keys(keys) -> Array:
    """`keys` as an array of (n_swarms,) typed or (n_swarms, 2) raw keys."""
    keys = jnp.asarray(keys) if not hasattr(keys, "dtype") else keys
    is_typed = jnp.issubdtype(keys.dtype, jax.dtypes.prng_key)
    if keys.ndim != (1 if is_typed else 2):
        raise ValueError(
            f"keys must be (n_swarms,) typed or (n_swarms, 2) raw keys, got shape {keys.shape}"
        )
    return keys


def _param_axes(params: PSOParams, n_swarms: int) -> PSOParams:
    """The vmap axis of each hyperparameter: None (a scalar, shared) or 0 (one per swarm)."""
    for name, p in params._asdict().items():
        if np.ndim(p) not in (0,) and np.shape(p) != (n_swarms,):
            raise ValueError(
                f"params.{name} must be a scalar or have shape ({n_swarms},), got "
                f"shape {np.shape(p)}"
            )
    return PSOParams(*[None if np.ndim(p) == 0 else 0 for p in params])


def _init_and_run(keys, lower, upper, scale, params, data, *, n_particles, **kwargs):
    """Initialises the swarms and runs them (two programs, compiled first): the final states,
    the histories, and the seconds spent compiling and running."""
    t0 = time.perf_counter()
    states = _init_batch(
        keys,
        lower,
        upper,
        scale,
        params,
        n_particles=n_particles,
        n_iterations=kwargs["n_iterations"],
        param_axes=kwargs["param_axes"],
    )
    _run_batch.lower(states, params, data, **kwargs).compile()
    compile_time_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    state, history = jax.block_until_ready(_run_batch(states, params, data, **kwargs))
    run_time_s = time.perf_counter() - t0
    return state, history, compile_time_s, run_time_s
