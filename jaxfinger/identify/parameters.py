"""The free parameters of a fit: which plant fields, their transform, and the initial states.

The fit works on one flat vector `z` (the LM unknowns):

    z = [ phys_1 | phys_2 | ... | x0 of recording 1 | x0 of recording 2 | ... ]

`phys_i` is a free plant field (per joint by default, one value when `shared`), stored as
`log(value)` when the field is positive (every stiffness, damping, inertia, mass: a step in `z`
is then a relative change, and the value never leaves `(0, inf)`), as the value otherwise
(`spring_rest`, `q_min`, `q_max`, the pseudo-field `torque_offset`, N m, added to the recorded
torque). Each recording's initial state `x0 = (q, q', theta, theta')` (the rigid model: `(q,
q')`) is free too: the response is then compared from its first sample. Boxes (`bounds`) are
in the field's units and become boxes on `z`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..dynamics import models

__all__ = ["Block", "Layout", "TORQUE_OFFSET", "layout", "apply", "get_field"]

#: Pseudo-field: a constant motor-torque offset (m,) N m added to the recorded torque.
TORQUE_OFFSET = "torque_offset"
#: Fields that may be negative or zero (never log-parametrised).
SIGNED = ("spring_rest", "q_min", "q_max", TORQUE_OFFSET)


class Block(NamedTuple):
    """One free physical parameter: its name, size in `z`, and how it maps to the plant."""

    name: str  # plant field (or TORQUE_OFFSET)
    path: str  # dotted pytree path ("link.mass"); "" for TORQUE_OFFSET
    size: int  # entries in z (1 when shared)
    width: int  # entries in the plant field
    log: bool  # z = log(value)


class Layout(NamedTuple):
    """Where everything sits in `z` (static, hashable)."""

    blocks: tuple  # Block, ...
    n_joints: int
    n_motors: int
    n_recordings: int
    rigid: bool

    @property
    def n_physical(self) -> int:
        return sum(b.size for b in self.blocks)

    @property
    def state_size(self) -> int:
        return 2 * self.n_joints if self.rigid else 2 * (self.n_joints + self.n_motors)

    @property
    def size(self) -> int:
        return self.n_physical + self.n_recordings * self.state_size

    def labels(self) -> list[str]:
        """A name per physical entry of `z`: `"tendon_stiffness[0]"`, ..."""
        out = []
        for b in self.blocks:
            out += [f"{b.name}[{j}]" for j in range(b.size)] if b.size > 1 else [f"{b.name}"]
        return out


def get_field(plant, path: str):
    """The leaf at a dotted `path` of `plant` ("link.mass")."""
    for part in path.split("."):
        plant = getattr(plant, part)
    return plant


def _set_field(plant, path: str, value):
    head, _, rest = path.partition(".")
    if not rest:
        return plant._replace(**{head: value})
    return plant._replace(**{head: _set_field(getattr(plant, head), rest, value)})


def layout(plant, free, shared, n_motors: int, n_recordings: int, rigid: bool) -> Layout:
    """The static layout of `z` for these free names (ValueError for an unknown name)."""
    if isinstance(free, str):
        free = (free,)
    if len(set(free)) != len(free):
        raise ValueError(f"free names a parameter twice: {list(free)}")
    unknown = [s for s in shared if s not in free]
    if unknown:
        raise ValueError(f"shared names parameters that are not free: {unknown}")
    blocks = []
    for name in free:
        if name == TORQUE_OFFSET:
            path, width = "", n_motors
        else:
            if name == "gravity":
                raise ValueError("gravity cannot be identified from joint angles alone; fix it")
            path = models.field_path(plant, name)
            width = int(np.size(get_field(plant, path)))
        size = 1 if name in shared else width
        blocks.append(Block(name, path, size, width, name not in SIGNED))
    return Layout(tuple(blocks), models.n_joints(plant), n_motors, n_recordings, rigid)


def start_values(plant, lay: Layout, start: dict) -> np.ndarray:
    """The physical part of `z` at the start (ValueError: a log parameter that is not > 0)."""
    out = []
    for b in lay.blocks:
        if b.name in start:
            value = np.broadcast_to(np.asarray(start[b.name], float), (b.width,))
        elif b.name == TORQUE_OFFSET:
            value = np.zeros(b.width)
        else:
            value = np.asarray(get_field(plant, b.path), float).reshape(-1)
        value = value[:1] if b.size == 1 else value
        if not np.all(np.isfinite(value)):
            raise ValueError(f"start of {b.name} must be finite, got {value.tolist()}")
        if b.log:
            if np.any(value <= 0):
                raise ValueError(
                    f"{b.name} is fitted as log(value): its start must be > 0, got "
                    f"{value.tolist()} (pass start={{{b.name!r}: ...}})"
                )
            value = np.log(value)
        out.append(value)
    return np.concatenate(out) if out else np.zeros(0)


def z_bounds(lay: Layout, bounds: dict) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper boxes on `z` (-inf/inf where none), from boxes in physical units."""
    unknown = [k for k in bounds if k not in [b.name for b in lay.blocks]]
    if unknown:
        raise ValueError(f"bounds names parameters that are not free: {unknown}")
    lo, hi = np.full(lay.size, -np.inf), np.full(lay.size, np.inf)
    i = 0
    for b in lay.blocks:
        if b.name in bounds:
            a, c = (float(v) for v in bounds[b.name])
            if not a < c:
                raise ValueError(f"bounds of {b.name} must be (low, high) with low < high")
            if b.log:
                a = math.log(a) if a > 0 else -np.inf
                c = math.log(c) if c > 0 else -np.inf
                if c == -np.inf:
                    raise ValueError(f"bounds of {b.name}: the upper bound must be > 0")
            lo[i : i + b.size], hi[i : i + b.size] = a, c
        i += b.size
    return lo, hi


def physical(lay: Layout, z) -> dict:
    """`{name: (width,) value}` of the physical part of `z` (log undone, shared broadcast)."""
    out, i = {}, 0
    for b in lay.blocks:
        v = z[i : i + b.size]
        v = jnp.exp(v) if b.log else v
        out[b.name] = jnp.broadcast_to(v, (b.width,))
        i += b.size
    return out


def apply(plant, lay: Layout, z):
    """`(plant with the free fields of z, torque offset (m,))`."""
    values = physical(lay, z)
    offset = values.pop(TORQUE_OFFSET, None)
    for b in lay.blocks:
        if b.name in values:
            leaf = get_field(plant, b.path)
            plant = _set_field(plant, b.path, values[b.name].reshape(jnp.shape(leaf)))
    return plant, offset


def initial_states(lay: Layout, z) -> list:
    """Per recording, `(q0, qd0, theta0, thetad0)` from `z` (rigid: theta = q)."""
    n, m = lay.n_joints, lay.n_motors
    out, i = [], lay.n_physical
    for _ in range(lay.n_recordings):
        x = z[i : i + lay.state_size]
        if lay.rigid:
            out.append((x[:n], x[n:], x[:n], x[n:]))
        else:
            out.append((x[:n], x[n : 2 * n], x[2 * n : 2 * n + m], x[2 * n + m :]))
        i += lay.state_size
    return out
