"""The shared loop kit of both plant models' closed loops (`scan` for the flexible-joint plant,
`tendon_rollout` for the tendon plant): the setup of a rollout (nominal model, signals, noise,
initial state), the divergence bookkeeping, the chunked scan and the casting of inputs.

A rollout that blows up (non-finite state, `|q| > Q_LIMIT`, `|q'| > QD_LIMIT`) is flagged by
`freeze`: the state is frozen at its last finite value, `diverged` is set and `t_diverged`
records when.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..controllers.base import Nominal, Observation
from ..dynamics import integrators
from . import scenarios
from .config import SimConfig
from .scenarios import Scenario

__all__ = [
    "CHUNK",
    "LoopSetup",
    "QD_LIMIT",
    "Q_LIMIT",
    "all_finite",
    "as_dtype",
    "cast_inputs",
    "chunked_scan",
    "freeze",
    "initial_observation",
    "loop_setup",
]

Q_LIMIT = 100.0  # rad: a finger past this has left any physical regime
QD_LIMIT = 1e4  # rad/s


def _broadcast(x, n, dtype):
    return jnp.broadcast_to(jnp.asarray(x, dtype), (n,))


class LoopSetup(NamedTuple):
    """What the closed loops of both plant models share, built once per rollout."""

    nominal: Nominal  # the controllers' model: jbar (n,), torque limit (n,), dt
    ref: object  # reference pytree, leaves (n,)
    dist: object  # disturbance pytree, leaves (n,)
    noise: jax.Array  # held noise samples (`scenarios.noise_samples`)
    h: float  # s, substep dt / substeps
    step_fn: object  # the integrator's step (`integrators.get`)
    q0: jax.Array  # (n,) rad, initial link angle q_r(0) - e0
    qd0: jax.Array  # (n,) rad/s
    ref0: tuple  # (q_r, q_r', q_r'') at t = 0


def loop_setup(plant, n: int, dtype, scen: Scenario, cfg: SimConfig) -> LoopSetup:
    """The nominal model, signals, noise and initial link state of a rollout of `plant`.

    `plant` is either model: its `jbar` and `torque_limit` are the controllers' nominal model.
    `scen` must already be cast (`cast_inputs`).
    """
    nominal = Nominal(plant.jbar, plant.torque_limit, jnp.asarray(cfg.dt, dtype))
    ref = jax.tree_util.tree_map(lambda x: _broadcast(x, n, dtype), scen.reference)
    dist = jax.tree_util.tree_map(lambda x: _broadcast(x, n, dtype), scen.disturbance)
    key = jax.random.PRNGKey(0) if scen.key is None else scen.key
    noise = scenarios.noise_samples(dist, key, cfg.n_steps, n, dtype)
    ref0 = scenarios.reference_at(ref, jnp.zeros((), dtype))
    q0 = ref0[0] - _broadcast(scen.initial_error, n, dtype)
    qd0 = ref0[1] - _broadcast(scen.initial_velocity_error, n, dtype)
    h = cfg.dt / cfg.substeps
    return LoopSetup(nominal, ref, dist, noise, h, integrators.get(cfg.integrator), q0, qd0, ref0)


def initial_observation(setup: LoopSetup, q, qd) -> Observation:
    """The controller's observation at `t = 0` of the initial state `(q, q')`."""
    return Observation(jnp.zeros((), q.dtype), q, qd, *setup.ref0)


def freeze(diverged, t_diverged, bad, t_next, new, old):
    """Divergence bookkeeping of one control step: `(diverged, t_diverged, kept)`.

    Once `bad` (a blown-up new state) has happened, `kept` is `old` forever (the last finite
    state) and `t_diverged` records `t_next`, the end of the step that failed. `new`, `old`:
    matching pytrees (plant and controller state).
    """
    now = diverged | bad
    t_div = jnp.where(bad & ~diverged, t_next, t_diverged)
    kept = jax.tree_util.tree_map(lambda a, b: jnp.where(now, b, a), new, old)
    return now, t_div, kept


def all_finite(tree) -> jax.Array:
    """() bool: every entry of every leaf is finite."""
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]))


#: Steps per inner loop of :func:`chunked_scan`.
CHUNK = 256


def chunked_scan(body, carry0, n_steps: int):
    """`lax.scan(body, carry0, arange(n_steps, int32))` as an outer scan over chunks of `CHUNK`
    steps (and a scan of the remainder).

    The same steps in the same order, so the same numbers (a float64 trajectory is bitwise that
    of the flat scan); only the loop nesting differs. Under jaxfinger's XLA defaults
    (`jaxfinger.runtime`: multi-output fusion with the small-loop threshold) XLA:CPU copies a
    loop's whole stacked output, or reverse mode's stacked residuals, on every iteration: a
    flat recorded rollout was quadratic in its length (60 s: 17 s instead of 0.2 s) and a
    one-rollout `jax.grad` took 80x its forward pass. Nested loops keep each copy short.

    Returns:
      `(final carry, ys)` with `ys` stacked over all `n_steps` steps, as `lax.scan` returns.
    """
    n_chunks, rest = divmod(n_steps, CHUNK)
    ks = jnp.arange(n_steps, dtype=jnp.int32)
    carry, parts = carry0, []
    if n_chunks:

        def chunk(c, k_block):
            return jax.lax.scan(body, c, k_block)

        blocks = ks[: n_chunks * CHUNK].reshape(n_chunks, CHUNK)
        carry, ys = jax.lax.scan(chunk, carry, blocks)
        parts.append(jax.tree.map(lambda a: a.reshape(n_chunks * CHUNK, *a.shape[2:]), ys))
    if rest or not n_chunks:
        carry, ys = jax.lax.scan(body, carry, ks[n_chunks * CHUNK :])
        parts.append(ys)
    if len(parts) == 1:
        return carry, parts[0]
    return carry, jax.tree.map(lambda *a: jnp.concatenate(a), *parts)


def cast_inputs(gains, scen: Scenario, dtype):
    """Gains and every scenario number as strongly typed `dtype` arrays; the key stays uint32."""
    data = {k: v for k, v in scen._asdict().items() if k != "key"}
    return as_dtype(gains, dtype), scen._replace(**as_dtype(data, dtype))


def as_dtype(tree, dtype):
    """Every leaf as a (strongly typed) array of `dtype`; `None` leaves stay `None`."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), tree)
