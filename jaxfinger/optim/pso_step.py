"""The iteration that :func:`jaxfinger.optim.pso.minimize`'s host loop calls, compiled once
per ``(f, evaluate, bounds)``: on one device (or under a sharding constraint) one jitted
program, or, for a device-sharded evaluator, a jitted ask and tell around an eager evaluation.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import numpy as np

from .pso_ask_tell import ask
from .pso_scan import _iteration, _tell_row
from .pso_types import PSOParams, PSOState

# The host loop of `minimize` calls this; f / evaluate / bounds are static, so the same function
# objects hit the compilation cache on every iteration and on every later call.
_step = jax.jit(_iteration, static_argnames=("f", "evaluate", "bounds"))
_tell_step = jax.jit(_tell_row, static_argnames=("bounds", "batched"))


def _uses_devices(evaluate: Callable | None) -> bool:
    """True for an evaluator of `jaxfinger.scale.sharding.shard_evaluate` (it has a ``mesh``).

    Such an evaluator is called eagerly between a jitted ask and a jitted tell, with the
    positions and the fitness passing through the host: that program then holds no
    collective (see `jaxfinger.scale.sharding`), and a sharded run is bit-identical to a
    one-device run.
    """
    return isinstance(getattr(evaluate, "mesh", None), jax.sharding.Mesh)


def _split_step(state: PSOState, params: PSOParams, data: tuple, *, evaluate, bounds: str):
    """One iteration as ask (jit) -> ``evaluate`` (eager, on every device) -> tell (jit)."""
    positions = ask(state)
    fitness = np.asarray(evaluate(np.asarray(positions), *data), dtype=state.best_fitness.dtype)
    return _tell_step(state, positions, fitness, params, bounds=bounds, batched=True)


def _compile_split_step(state: PSOState, params: PSOParams, data: tuple, *, evaluate, bounds):
    """Compiles the three programs of :func:`_split_step` without evaluating anything."""
    positions = ask(state)
    if callable(getattr(evaluate, "compile", None)):
        evaluate.compile(np.asarray(positions), *data)
    fitness = jax.ShapeDtypeStruct(state.best_fitness.shape, state.best_fitness.dtype)
    _tell_step.lower(state, positions, fitness, params, bounds=bounds, batched=True).compile()


def _place_for_step(state: PSOState, params: PSOParams, data: tuple, **static) -> PSOState:
    """Compiles the iteration and places ``state`` where the iteration puts its output.

    An evaluator that shards over a device mesh makes the iteration return the state on that
    mesh, while :func:`init` leaves it on one device; the jit cache keys on placement, so the
    second iteration would retrace and recompile. Placing the initial state like the output
    up front keeps it to one compilation per placement.
    """
    mesh = getattr(static["evaluate"], "mesh", None)  # set by sharding.shard_evaluate
    if isinstance(mesh, jax.sharding.Mesh):
        replicated = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
        state = jax.device_put(state, replicated)
    compiled = _step.lower(state, params, data, **static).compile()
    out_shardings = compiled.output_shardings[0]
    same = jax.tree.map(lambda a, s: a.sharding == s, state, out_shardings)
    if not all(jax.tree.leaves(same)):
        state = jax.device_put(state, out_shardings)
        _step.lower(state, params, data, **static).compile()
    return state
