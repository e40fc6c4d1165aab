"""One PSO iteration (ask -> evaluate -> tell, with its history row), and :func:`run`: many
iterations in one ``lax.scan``, a pure function of ``(state, params)`` (jit- and vmap-able).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jax import lax

from .pso_ask_tell import ask, best_position, tell
from .pso_checks import _check_bounds_mode, _check_params, _check_positive_int, _is_concrete
from .pso_types import Array, PSOHistory, PSOParams, PSOState


def _iteration(
    state: PSOState,
    params: PSOParams,
    data: tuple,
    *,
    f: Callable | None,
    evaluate: Callable | None,
    bounds: str,
) -> tuple[PSOState, PSOHistory]:
    """ask -> evaluate -> tell, plus the history row of this iteration."""
    positions = ask(state)
    if evaluate is not None:
        fitness = evaluate(positions, *data)
    else:
        fitness = jax.vmap(f, in_axes=(0, *(None for _ in data)))(positions, *data)
    return _tell_row(state, positions, fitness, params, bounds=bounds, batched=evaluate is not None)


def _tell_row(
    state: PSOState, positions: Array, fitness: Array, params: PSOParams, *, bounds: str, batched
) -> tuple[PSOState, PSOHistory]:
    """tell, plus the history row of the iteration that evaluated ``positions``."""
    fitness = jnp.asarray(fitness)
    if fitness.shape != state.best_fitness.shape:
        what = "evaluate must return (n,)" if batched else "f must return a scalar"
        raise ValueError(
            f"{what}: fitness of the swarm has shape {fitness.shape}, expected "
            f"{state.best_fitness.shape}"
        )
    new_state = tell(state, fitness, params, bounds=bounds)
    dtype = state.position.dtype
    finite = jnp.isfinite(fitness)
    count = jnp.sum(finite)
    total = jnp.sum(jnp.where(finite, fitness, 0.0).astype(dtype))
    mean = jnp.where(count > 0, total / jnp.maximum(count, 1), jnp.nan).astype(dtype)
    row = PSOHistory(
        best_fitness=new_state.global_best_fitness,
        mean_fitness=mean,
        best_position=best_position(new_state),
        positions=positions,
    )
    return new_state, row


def run(
    f: Callable | None,
    state: PSOState,
    params: PSOParams,
    n_iterations: int,
    *,
    data: tuple = (),
    bounds: str = "reflect",
    evaluate: Callable | None = None,
) -> tuple[PSOState, PSOHistory]:
    """Runs ``n_iterations`` PSO iterations in one ``lax.scan`` (pure; jit- and vmap-able).

    Args:
        f: fitness of ONE position, ``f(x, *data)``, (dim,) -> (); vmapped over the swarm. May
            be ``None`` when ``evaluate`` is given.
        state: initial state (e.g. from :func:`init`, or a previous run to continue it).
        params: hyperparameters (may be traced / batched).
        n_iterations: number of iterations to scan (static). The inertia schedule follows the
            state's ``n_iterations`` horizon, not this number, so a run split into pieces
            equals the run in one piece.
        data: extra arguments of ``f`` (a tuple of pytrees, traced, shared by every particle).
        bounds: bound handling, one of :data:`BOUNDS_MODES`.
        evaluate: optional batched fitness, ``evaluate(x, *data)``, (n, dim) -> (n,), used
            instead of ``vmap(f)``.

    Returns:
        ``(final_state, history)`` with history arrays of leading size ``n_iterations``.
    """
    _check_positive_int("n_iterations", n_iterations)
    _check_bounds_mode(bounds)
    if evaluate is None and not callable(f):
        raise ValueError("f must be callable (or pass evaluate)")
    if _is_concrete(params):
        _check_params(params)

    def body(s, _):
        return _iteration(s, params, data, f=f, evaluate=evaluate, bounds=bounds)

    return lax.scan(body, state, None, length=n_iterations)
