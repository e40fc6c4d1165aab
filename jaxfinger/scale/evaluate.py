"""A batch of gains evaluated on every local device: `jf.evaluate(cost, gains)`.

    cost = jf.make_cost(plant, ctrl, scenario, t_final=6.0)         # BoundCost: gains -> ()
    swarm = jax.tree.map(lambda g: jnp.full(4096, g), ctrl.default_gains)   # (B,) per gain
    costs = jf.evaluate(cost, swarm)                                        # (B,) costs
    costs = jf.evaluate(cost, x, space=space)       # or flat positions x (B, dim), optim.space

Plain ``jax.jit(jax.vmap(cost))`` runs on ONE device. `import jaxfinger` creates one XLA host
device per core (`jaxfinger.runtime`) and XLA:CPU runs a compiled loop on one core, so only a
program split over the devices uses them all: `evaluate` splits the batch axis over every local
device with :func:`jaxfinger.scale.sharding.shard_evaluate`, built once per (cost, search
space, mesh) and cached, so a second call with the same shapes neither retraces nor compiles.
The results are bit for bit those of one device (``jax.jit(jax.vmap(cost))`` on device 0 for a
batch of at most 16 rows or a multiple of 16, a one-device mesh for any size): rows are padded
to 16 per device (`sharding.LANES`), so the bits do not depend on the device count.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh

from ..optim.space import SearchSpace, to_gains
from ..sim.cost import BoundCost
from . import sharding

__all__ = ["evaluate"]


def evaluate(
    cost: BoundCost | Callable[..., Any],
    gains: Any,
    plant: Any = None,
    scenario: Any = None,
    *,
    space: SearchSpace | None = None,
    base: Any = None,
    mesh: Mesh | None = None,
) -> jax.Array:
    """Costs of a batch of gains, split over every local device (bits of one device).

    Args:
      cost: a `BoundCost` (`jf.make_cost(plant, ctrl, scenario, ...)`), or a pure
        ``cost(gains, plant, scenario) -> ()`` (`jf.make_cost(ctrl, config)`).
      gains: the controller's gains NamedTuple with a leading batch axis B on every gain
        (``(B,)`` for a scalar gain, ``(B, n_joints)`` per joint); or, with ``space``, flat
        positions ``(B, space.dim)`` in ``space.names`` order, in the gains' own units.
      plant, scenario: the data to evaluate on (pytrees, the same for every row); by default
        those of a `BoundCost`, required with a pure cost.
      space: the `SearchSpace` of flat positions (`jaxfinger.optim.space`).
      base: gains NamedTuple supplying the untuned gains of flat positions; default the
        controller's defaults.
      mesh: a 1-D mesh with axis ``"particles"``; default every local device.

    Returns:
      ``(B,)`` costs, as the cost path gives them: ``inf`` for a diverged rollout and for gains
      that are NaN or outside their range.

    Raises:
      TypeError: a cost that is not callable, or gains of another controller.
      ValueError: gains without one common leading size B >= 1, or flat positions of the wrong
        shape.
    """
    if isinstance(cost, BoundCost):
        plant = cost.plant if plant is None else plant
        scenario = cost.scenario if scenario is None else scenario
        pure = cost.cost
    elif callable(cost):
        pure = cost
        if plant is None or scenario is None:
            raise TypeError("evaluate: plant and scenario are required with a pure cost")
    else:
        raise TypeError(f"cost must be a BoundCost or cost(gains, plant, scenario), got {cost!r}")
    controller = getattr(pure, "controller", None)
    mesh = _local_mesh() if mesh is None else mesh
    plant, scenario = _replicated((plant, scenario), mesh)
    if space is None:
        _check_gains(gains, controller)
        return _evaluator(pure, None, mesh)(gains, plant, scenario)
    if not isinstance(space, SearchSpace):
        raise TypeError(f"space must be a SearchSpace, got {type(space).__name__}")
    x = np.asarray(gains)
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] != space.dim:
        raise ValueError(
            f"gains: flat positions must have shape (B, {space.dim}) for {space.names}, "
            f"got {x.shape}"
        )
    if base is None:
        if controller is None:
            raise TypeError("evaluate: base (the untuned gains) is required with this cost")
        base = controller.default_gains
    return _evaluator(pure, space, mesh)(x, base, plant, scenario)


def _check_gains(gains, controller) -> None:
    if controller is not None and not isinstance(gains, controller.gains_type):
        raise TypeError(
            f"gains must be {controller.gains_type.__name__} with fields "
            f"{list(controller.default_gains._fields)}, each with a leading batch axis, got "
            f"{type(gains).__name__}"
        )
    named = getattr(gains, "_asdict", None)
    leaves = named() if named else dict(enumerate(jax.tree.leaves(gains)))
    shapes = {k: tuple(np.shape(v)) for k, v in leaves.items()}
    sizes = {s[0] if s else None for s in shapes.values()}
    if not shapes or len(sizes) != 1 or None in sizes or 0 in sizes:
        raise ValueError(
            f"gains: every gain needs the same leading batch size B >= 1, got shapes {shapes}"
        )


# Plant and scenario already copied to every device, by the identity of their leaves (kept
# alive here, so an id is not reused); only immutable leaves: JAX arrays and scalars.
_PLACED: dict = {}
_IMMUTABLE = (jax.Array, float, int, bool, np.generic)


def _replicated(data, mesh: Mesh):
    """`data` copied to every device of `mesh`, once per data (a copy costs ~ms per call)."""
    leaves, treedef = jax.tree.flatten(data)
    if not all(isinstance(leaf, _IMMUTABLE) for leaf in leaves):
        return data  # a NumPy array may change in place: staged afresh by every call
    key = (mesh, treedef, tuple(map(id, leaves)))
    if key not in _PLACED:
        if len(_PLACED) >= 16:
            _PLACED.pop(next(iter(_PLACED)))
        placed = jax.device_put(jax.device_get(data), sharding.replicated_sharding(mesh))
        _PLACED[key] = (leaves, placed)
    return _PLACED[key][1]


@functools.cache
def _local_mesh() -> Mesh:
    return sharding.particle_mesh(jax.local_devices())


@functools.lru_cache(maxsize=64)
def _evaluator(pure: Callable, space: SearchSpace | None, mesh: Mesh) -> Callable:
    """The sharded evaluator of one cost (cached: a second call reuses its compiled program)."""
    if space is None:
        batched = jax.vmap(pure, (0, None, None))
    else:

        def batched(x, base, plant, scenario):
            one = lambda xi: pure(to_gains(space, xi, base), plant, scenario)  # noqa: E731
            return jax.vmap(one)(x)

    return sharding.shard_evaluate(batched, mesh=mesh)
