"""Batches of (true plant, scenario) pairs with a leading batch axis, evaluated by one `vmap`.

One implementation of stacking pytrees of numbers (`stack`) serves scenario batches, robust
tuning batches and the paper's batched runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics import models
from ..dynamics.plants import Plant
from .scenarios import Scenario

__all__ = ["ScenarioBatch", "as_batch", "batch_size", "index", "stack", "stack_batch"]


# --- scenario batches --------------------------------------------------------------------------


class ScenarioBatch(NamedTuple):
    """`B` (true plant, scenario) pairs: every leaf carries a leading batch axis of size `B`.

    The nominal plant the controllers know (its `jbar`, torque limit) is the one given to the
    objective (`jf.tuning.make_objective`); the batch's plants are the *true* plants (e.g.
    another tendon stiffness), and `scenario.inertia_scale` scales their inertia on top
    (Table 2's 0.8-1.2 J0).
    """

    plant: Plant  # leaves (B, n) (gravity (B,))
    scenario: Scenario  # leaves (B, ...) ; key (B, 2)


def batch_size(batch: ScenarioBatch) -> int:
    """The number `B` of (plant, scenario) pairs."""
    return int(np.shape(batch.scenario.inertia_scale)[0])


def stack(items: Sequence[Any]):
    """Stack pytrees of numbers, broadcasting each leaf to the common shape over the items."""

    def stack_leaf(*leaves):
        arrays = [np.asarray(v) for v in leaves]
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
        dtype = np.result_type(*arrays)
        return jnp.asarray(np.stack([np.broadcast_to(a, shape).astype(dtype) for a in arrays]))

    return jax.tree.map(stack_leaf, *items)


def stack_batch(plants: Plant | Sequence[Plant], scenario_list: Sequence[Scenario]):
    """Build a `ScenarioBatch` from a plant (shared) or one plant per scenario, and scenarios.

    A scenario without a key gets `PRNGKey(0)`, as `simulate` would use.
    """
    scenario_list = list(scenario_list)
    if not scenario_list:
        raise ValueError("a scenario batch needs at least one scenario")
    if models.is_plant(plants):  # one plant shared (a NamedTuple, not a list of plants)
        plants = [plants] * len(scenario_list)
    plants = list(plants)
    if len(plants) != len(scenario_list):
        raise ValueError(f"got {len(plants)} plants for {len(scenario_list)} scenarios")
    keyed = [s._replace(key=jax.random.PRNGKey(0)) if s.key is None else s for s in scenario_list]
    if any(jnp.issubdtype(jnp.asarray(s.key).dtype, jax.dtypes.prng_key) for s in keyed):
        keyed = [
            s._replace(key=jax.random.key_data(s.key))
            if jnp.issubdtype(jnp.asarray(s.key).dtype, jax.dtypes.prng_key)
            else s
            for s in keyed
        ]
    return ScenarioBatch(stack(plants), stack(keyed))


def as_batch(plant: Plant, scenario_or_batch) -> ScenarioBatch:
    """A `ScenarioBatch` from a single `Scenario` (B = 1), a list of them, or a batch."""
    if isinstance(scenario_or_batch, ScenarioBatch):
        return scenario_or_batch
    if isinstance(scenario_or_batch, Scenario):
        return stack_batch(plant, [scenario_or_batch])
    if isinstance(scenario_or_batch, Sequence) and all(
        isinstance(s, Scenario) for s in scenario_or_batch
    ):
        return stack_batch(plant, scenario_or_batch)
    raise ValueError(
        "scenarios must be a Scenario, a list of Scenarios or a ScenarioBatch, got "
        f"{type(scenario_or_batch).__name__}"
    )


def index(tree, i: int):
    """Element `i` of a batched pytree (every leaf's leading axis)."""
    return jax.tree.map(lambda x: x[i], tree)
