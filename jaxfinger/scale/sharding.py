"""Spreading a swarm's fitness evaluations over all visible devices.

The swarm axis (leading axis of the positions, ``(n_particles, dim)``) is split over a 1-D
device mesh with axis name ``"particles"``. The same code runs on one device (a mesh of one),
on several GPUs, or on CPU with ``XLA_FLAGS=--xla_force_host_platform_device_count=N``.

Typical use with PSO::

    from jaxfinger import pso, sharding

    evaluate = sharding.shard_evaluate(jax.vmap(cost))   # build ONCE, reuse (jit cache)
    res = pso.minimize(None, lower, upper, key=key, evaluate=evaluate)

Particles x scenarios: extra arguments of the evaluator are replicated on every device, so a
cost over a batch of scenarios is ``shard_evaluate(lambda x, scen: jax.vmap(lambda g:
jnp.mean(jax.vmap(lambda s: cost(g, s))(scen)))(x))`` called as ``evaluate(x, scenarios)``
(bind ``scenarios`` with :func:`functools.partial` to pass it to :func:`pso.minimize`).

Many hosts: call ``jax.distributed.initialize()`` at start-up on every process (before any
other JAX call). ``jax.devices()`` then lists the devices of *all* hosts, so
:func:`particle_mesh` spans the whole cluster with no code change. Every process must run the
same program with the same PRNG key (PSO's swarm update is then computed identically,
replicated, on every process) and only the fitness evaluations are split across hosts. Inside
``jit`` (as in :func:`pso.minimize`) the placement is a sharding constraint and works as is;
eager calls with host (NumPy) data must build global arrays, e.g. with
``jax.make_array_from_process_local_data``, since ``jax.device_put`` cannot place data on
another host's devices. Fetch results on one process with
``jax.experimental.multihost_utils.process_allgather`` if they are not fully replicated.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = [
    "AXIS",
    "particle_mesh",
    "particle_sharding",
    "replicated_sharding",
    "padded_size",
    "shard_evaluate",
]

Array = jax.Array

#: Name of the mesh axis the swarm is split over.
AXIS = "particles"


def particle_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """Builds a 1-D mesh with axis ``"particles"``.

    Args:
        devices: devices to use; ``None`` means all visible devices, ``jax.devices()`` (all
            hosts' devices after ``jax.distributed.initialize()``).

    Returns:
        A :class:`jax.sharding.Mesh` of shape ``(n_devices,)``.
    """
    devices = jax.devices() if devices is None else list(devices)
    if not devices:
        raise ValueError("devices must not be empty")
    return Mesh(np.asarray(devices), (AXIS,))


def particle_sharding(n_devices: int | None = None, *, mesh: Mesh | None = None) -> NamedSharding:
    """Sharding that splits an array's leading (particle) axis over the mesh.

    Args:
        n_devices: use the first ``n_devices`` of ``jax.devices()`` (``None``: all). Ignored if
            ``mesh`` is given.
        mesh: an existing mesh with a ``"particles"`` axis.

    Returns:
        ``NamedSharding(mesh, PartitionSpec("particles"))``; trailing axes are replicated.
        The leading size of an array placed with it must be a multiple of the device count
        (see :func:`padded_size`).
    """
    if mesh is None:
        devices = jax.devices()
        if n_devices is not None:
            if not 1 <= n_devices <= len(devices):
                raise ValueError(
                    f"n_devices must be in [1, {len(devices)}] (visible devices), got {n_devices}"
                )
            devices = devices[:n_devices]
        mesh = particle_mesh(devices)
    return NamedSharding(mesh, PartitionSpec(AXIS))


def replicated_sharding(mesh: Mesh) -> NamedSharding:
    """Sharding that keeps a full copy of an array on every device of ``mesh``."""
    return NamedSharding(mesh, PartitionSpec())


def padded_size(n: int, n_devices: int) -> int:
    """Smallest multiple of ``n_devices`` that is ``>= n``."""
    return -(-n // n_devices) * n_devices


def _pad_leading(x: Array, n_padded: int) -> Array:
    """Pads the leading axis to ``n_padded`` by repeating the last row.

    Repeating a real row (rather than zeros) keeps the padding inside the search box, so the
    padded evaluations cannot fail or be slower than the real ones.
    """
    n = x.shape[0]
    if n == n_padded:
        return x
    tail = jnp.repeat(x[-1:], n_padded - n, axis=0)
    return jnp.concatenate([x, tail], axis=0)


def _place(tree: Any, sharding: NamedSharding) -> Any:
    def put(x):
        if isinstance(x, jax.core.Tracer):
            # Under jit (e.g. inside pso.minimize's iteration) placement is a constraint.
            return jax.lax.with_sharding_constraint(x, sharding)
        return jax.device_put(x, sharding)

    return jax.tree.map(put, tree)


def shard_evaluate(
    batched_fn: Callable[..., Any], *, mesh: Mesh | None = None
) -> Callable[..., Any]:
    """Wraps a batched function so its leading axis is split over all devices.

    Args:
        batched_fn: ``batched_fn(x, *args) -> out`` where ``x`` is (n, ...) (e.g. positions
            (n, dim)) and every leaf of ``out`` has leading size n (e.g. fitness (n,)), such
            as ``jax.vmap(cost)``. Extra ``args`` (e.g. a batch of scenarios) are replicated on
            every device, so the work is particles x scenarios.
        mesh: mesh with a ``"particles"`` axis; ``None`` builds :func:`particle_mesh` over all
            visible devices.

    Returns:
        ``evaluate(x, *args)`` with the same result as ``batched_fn(x, *args)``: ``x`` is padded
        to a multiple of the device count (padding rows repeat the last row), placed with
        :func:`particle_sharding`, evaluated by ``jax.jit(batched_fn)``, and the padding rows
        are dropped. It can be called eagerly or inside ``jit`` (e.g. as the ``evaluate``
        argument of :func:`jaxfinger.optim.pso.minimize`). Build it once and reuse it: it is a
        static argument there, and a new wrapper means a new compilation.
    """
    mesh = particle_mesh() if mesh is None else mesh
    n_devices = mesh.devices.size
    sharded = NamedSharding(mesh, PartitionSpec(AXIS))
    replicated = replicated_sharding(mesh)
    jitted = jax.jit(batched_fn)

    @functools.wraps(batched_fn)
    def evaluate(x, *args):
        leaves = jax.tree.leaves(x)
        if not leaves or any(np.ndim(leaf) == 0 for leaf in leaves):
            raise ValueError("x must have a leading (particle) axis")
        n = leaves[0].shape[0]
        if n == 0:
            raise ValueError("x must have at least one row (particle)")
        n_padded = padded_size(n, n_devices)
        x = jax.tree.map(lambda a: _pad_leading(jnp.asarray(a), n_padded), x)
        x = _place(x, sharded)
        args = _place(args, replicated)
        out = jitted(x, *args)
        if n == n_padded:
            return out  # keep the particle sharding of the output
        return jax.tree.map(lambda o: o[:n], out)

    evaluate.mesh = mesh  # for introspection (tests, benchmarks)
    return evaluate
