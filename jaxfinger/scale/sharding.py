"""Spreading a swarm's fitness evaluations over all visible devices.

The swarm axis (leading axis of the positions, ``(n_particles, dim)``) is split over a 1-D
device mesh with axis name ``"particles"``. The same code runs on one device (a mesh of one),
on several GPUs, or on CPU with ``XLA_FLAGS=--xla_force_host_platform_device_count=N``.

Typical use with PSO::

    from jaxfinger import pso, sharding

    evaluate = sharding.shard_evaluate(jax.vmap(cost))   # build ONCE, reuse (jit cache)
    res = pso.minimize(None, lower, upper, key=key, evaluate=evaluate)

No collectives on one host. Called eagerly (as :func:`jaxfinger.optim.pso.minimize`, the
tuning and the sweep engine call it), the evaluator copies the rows to the devices through the
host, runs one compiled program whose rows are independent, and the caller fetches the result:
the program contains no all-gather or all-reduce. This is deliberate. XLA:CPU runs a
collective of several host devices on its intra-op thread pool and blocks a pool thread while
it waits; with as many devices as cores, every pool thread can end up waiting for a
participant that has no thread left to run on, and XLA aborts the process after its 40 s
rendezvous timeout (reproduced with a sharded PSO step on 2 host devices, 64 particles: the
first run aborted, `all reduce ... only 1 of them arrived`). Under ``jit`` (a tracer argument)
the placement becomes a sharding constraint and XLA may add collectives; jaxfinger itself uses
that path only across processes (:func:`shard_evaluate_across_processes`, one device per
process).

Rows per device are padded to a multiple of :data:`LANES`, and at most :data:`LANES` rows run
unpadded on the first device, so the results are bit-identical for any device count
(tests/test_runtime.py).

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
    "leading_rows",
    "pad_rows",
    "padded_size",
    "shard_evaluate",
    "shard_evaluate_across_processes",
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


#: Rows per device are padded to a multiple of this: every row then takes the vector body of
#: XLA:CPU's loops (16 float32 lanes with AVX-512; a multiple of 8 and 4, the AVX2 and SSE
#: widths), never a remainder loop, whose rounding can differ. This makes the results
#: bit-identical for any device count.
LANES = 16


def padded_size(n: int, n_devices: int, lanes: int = 1) -> int:
    """Smallest multiple of ``n_devices * lanes`` that is ``>= n``."""
    block = n_devices * lanes
    return -(-n // block) * block


def leading_rows(x: Any) -> int:
    """The number of rows (leading size) of a batch pytree such as a swarm's positions.

    Raises:
      ValueError: for a pytree with no leaves, a scalar leaf, or zero rows.
    """
    leaves = jax.tree.leaves(x)
    if not leaves or any(np.ndim(leaf) == 0 for leaf in leaves):
        raise ValueError("x must have a leading (particle) axis")
    n = leaves[0].shape[0]
    if n == 0:
        raise ValueError("x must have at least one row (particle)")
    return n


def pad_rows(x: Any, n_padded: int) -> Any:
    """Pads the leading axis to ``n_padded`` by repeating the last row: with `jnp` for a traced
    array, on the host (NumPy) for anything else.

    Repeating a real row (rather than zeros) keeps the padding inside the search box, so the
    padded evaluations cannot fail or be slower than the real ones.
    """
    xp = jnp if isinstance(x, jax.core.Tracer) else np
    x = xp.asarray(x)
    n = x.shape[0]
    if n == n_padded:
        return x
    return xp.concatenate([x, xp.repeat(x[-1:], n_padded - n, axis=0)], axis=0)


def _is_traced(*trees: Any) -> bool:
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(trees))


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
        ``evaluate(x, *args)`` with the same result as ``batched_fn(x, *args)``. Called eagerly,
        ``x`` is padded to a multiple of ``LANES`` x the device count (padding rows repeat the
        last row; at most ``LANES`` rows run unpadded on the first device), copied to the
        devices through the host, evaluated by ``jax.jit(batched_fn)`` (no collective), and
        the padding rows are dropped. Inside ``jit`` the placement is a sharding constraint.
        Build it once and reuse it: it is a static argument of :func:`jaxfinger.optim.pso.
        minimize`, and a new wrapper means a new compilation. ``evaluate.compile(x, *args)``
        compiles without evaluating; ``evaluate.mesh`` is the mesh.
    """
    mesh = particle_mesh() if mesh is None else mesh
    n_devices = mesh.devices.size
    sharded = NamedSharding(mesh, PartitionSpec(AXIS))
    replicated = replicated_sharding(mesh)
    if len({d.process_index for d in mesh.devices.flat}) > 1:  # several processes
        return shard_evaluate_across_processes(batched_fn, mesh)
    jitted = jax.jit(batched_fn)

    @functools.wraps(batched_fn)
    def evaluate(x, *args):
        n = leading_rows(x)
        n_padded = padded_size(n, n_devices, LANES)
        if _is_traced(x, args):
            # Under jit: placement is a constraint; XLA may add collectives (see the module
            # docstring). Eager calls (below) never do.
            if n <= LANES:
                return jitted(x, *args)
            x = jax.tree.map(lambda a: pad_rows(a, n_padded), x)
            out = jitted(_place(x, sharded), *_place(args, replicated))
            return out if n == n_padded else jax.tree.map(lambda o: o[:n], out)
        if n <= LANES:
            # At most one vector of rows: the first device alone, unpadded (splitting would
            # only add padding rows). The same program for every device count.
            x, args = jax.device_put((x, args), mesh.devices.flat[0])
            return jitted(x, *args)
        out = jitted(*_stage(x, args, n_padded))
        if n == n_padded:
            return out  # keep the particle sharding of the output
        return jax.tree.map(lambda o: o[:n], out)

    def _stage(x, args, n_padded):
        # Eager: stage through the host, so every transfer is a plain copy and the compiled
        # program, whose rows are independent, contains no collective.
        x = jax.tree.map(lambda a: pad_rows(np.asarray(a), n_padded), x)

        def host(a):  # arrays already replicated on this mesh stay where they are
            placed = isinstance(a, jax.Array) and a.sharding == replicated
            return a if placed else jax.device_get(a)

        return jax.device_put(x, sharded), *jax.device_put(jax.tree.map(host, args), replicated)

    def compile(x, *args) -> None:
        """Compiles the program ``evaluate(x, *args)`` will run (no evaluation)."""
        n = leading_rows(x)
        if n <= LANES:
            x, args = jax.device_put((x, args), mesh.devices.flat[0])
            jitted.lower(x, *args).compile()
        else:
            jitted.lower(*_stage(x, args, padded_size(n, n_devices, LANES))).compile()

    evaluate.compile = compile

    evaluate.mesh = mesh  # for introspection (tests, benchmarks)
    return evaluate


def shard_evaluate_across_processes(batched_fn, mesh: jax.sharding.Mesh):
    """`shard_evaluate` for a mesh over several processes' devices (it calls this).

    The rows are split with ``shard_map``: every device evaluates its slice of ``x``
    (``batched_fn`` on ``n / n_devices`` rows, as in the single-process sharded run) and the
    outputs are all-gathered, so inputs and outputs are replicated on every device of every
    process. Nothing around the call (e.g. the PSO state inside ``pso.minimize``'s step)
    inherits a split over processes, and every process can read every result
    (``np.asarray``); host inputs are placed by each process from its own copy, and the only
    traffic is the all-gather of the outputs.

    Args:
      batched_fn: ``batched_fn(x, *args) -> out``, every leaf of ``out`` with leading size n.
      mesh: a 1-D mesh with axis ``"particles"`` over several processes' devices.

    Returns:
      ``evaluate(x, *args)``, callable eagerly (host data: the same on every process) or
      inside ``jit``; ``evaluate.mesh`` is ``mesh``.
    """
    n_devices = mesh.devices.size
    replicated = NamedSharding(mesh, PartitionSpec())

    def body(x, *args):
        rows = jax.tree.leaves(x)[0].shape[0] // n_devices
        start = jax.lax.axis_index(AXIS) * rows
        mine = jax.tree.map(lambda a: jax.lax.dynamic_slice_in_dim(a, start, rows, 0), x)
        out = batched_fn(mine, *args)
        return jax.tree.map(lambda o: jax.lax.all_gather(o, AXIS, tiled=True), out)

    mapped = jax.jit(
        jax.shard_map(
            body, mesh=mesh, in_specs=PartitionSpec(), out_specs=PartitionSpec(), check_vma=False
        )
    )

    def place(tree):
        def put(a):
            if isinstance(a, jax.core.Tracer):
                return jax.lax.with_sharding_constraint(a, replicated)
            if isinstance(a, np.ndarray | np.generic):
                # Host data, the same on every process: each places its own copy, no traffic.
                return jax.make_array_from_process_local_data(replicated, a, a.shape)
            if isinstance(a, jax.Array) and a.is_fully_addressable and a.committed:
                return jax.make_array_from_process_local_data(replicated, np.asarray(a), a.shape)
            return a  # Python scalars and uncommitted arrays: jit places them (weak types kept)

        return jax.tree.map(put, tree)

    def pad(x):  # to LANES rows per device, as in the one-process run
        n_padded = padded_size(leading_rows(x), n_devices, LANES)
        return jax.tree.map(lambda a: pad_rows(a, n_padded), x)

    @functools.wraps(batched_fn)
    def evaluate(x, *args):
        n = leading_rows(x)
        out = mapped(place(pad(x)), *place(args))
        n_padded = padded_size(n, n_devices, LANES)
        return out if n == n_padded else jax.tree.map(lambda o: o[:n], out)

    def compile(x, *args) -> None:
        """Compiles the program ``evaluate(x, *args)`` will run (no evaluation)."""
        mapped.lower(place(pad(x)), *place(args)).compile()

    evaluate.compile = compile
    evaluate.mesh = mesh
    return evaluate
