"""Search spaces: which gains are tuned, their box, and the log-scale mapping of the box.

A position `x` (dim,) holds the tuned gains in `space.names` order in their own units; the
other gains come from a base gains pytree (`to_gains`). Log-flagged coordinates are searched in
`z = log10(x)` (`to_internal` / `to_user`), by PSO and by the refinement alike, so a gain in
`[1e-6, 1]` is explored uniformly over its six decades and moves by factors, not steps.

Per-joint gains (`search_space(ctrl, per_joint=3)`): a tuned gain `k1` becomes the coordinates
`"k1[0]", "k1[1]", "k1[2]"` (same box and log flag), which `to_gains` assembles into a `(3,)`
array, one value per joint (the controllers accept `()` or `(n_joints,)` gains).
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import controllers as controllers_lib
from ..controllers.base import Controller

__all__ = [
    "SearchSpace",
    "as_float_gains",
    "check_inside",
    "check_joints",
    "coordinate_name",
    "from_gains",
    "on_faces",
    "search_space",
    "to_gains",
    "to_internal",
    "to_user",
]


class SearchSpace(NamedTuple):
    """The tuned gains and their box (static configuration: plain Python tuples, hashable).

    Position `x` (dim,) holds the gains in `names` order, in their own (linear) units; `log[i]`
    says that coordinate `i` is searched in log10 space (PSO) and reparametrised on a log scale
    (refinement). Untuned gains come from a base gains pytree (`to_gains`).

    A name is a gain (`"k1"`: a scalar gain) or a per-joint coordinate `"k1[j]"` (entry `j` of
    a `(n,)` gain); a per-joint gain must list every `j` in `0..n-1` (any order).
    """

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    log: tuple[bool, ...]

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def gain_names(self) -> tuple[str, ...]:
        """The tuned gains (fields of the gains NamedTuple), in order of first appearance."""
        return tuple(g for g, _ in _layout(self))

    @property
    def per_joint(self) -> dict[str, int]:
        """`{gain: n}` for the gains tuned per joint (as `(n,)` arrays); `{}` when all scalar."""
        return {g: len(pos) for g, pos in _layout(self) if isinstance(pos, tuple)}

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """`{name: {"lower", "upper", "log"}}`, JSON-ready (provenance)."""
        return {
            n: {"lower": lo, "upper": hi, "log": lg}
            for n, lo, hi, lg in zip(self.names, self.lower, self.upper, self.log, strict=True)
        }


_COORD = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\[(0|[1-9][0-9]*)\]$")


def coordinate_name(gain: str, joint: int) -> str:
    """Name of entry `joint` of a per-joint gain: `coordinate_name("k1", 2) == "k1[2]"`."""
    return f"{gain}[{int(joint)}]"


@functools.lru_cache(maxsize=256)
def _layout_of(names: tuple[str, ...]) -> tuple[tuple[str, int | tuple[int, ...]], ...]:
    """`((gain, slot), ...)` in order of first appearance: `slot` is the position of a scalar
    gain, or the positions of joints `0..n-1` of a per-joint gain."""
    scalar: dict[str, int] = {}
    joints: dict[str, dict[int, int]] = {}
    order: list[str] = []
    for pos, name in enumerate(names):
        if not isinstance(name, str):
            raise ValueError(f"search space names must be strings, got {name!r}")
        m = _COORD.match(name)
        gain, joint = (m.group(1), int(m.group(2))) if m else (name, None)
        if "[" in name and m is None:
            raise ValueError(
                f"search space name {name!r} is neither a gain nor a per-joint coordinate "
                "'gain[j]' (j = 0, 1, ...)"
            )
        if gain in scalar or (joint is None and gain in joints):
            raise ValueError(
                f"gain {gain!r} appears twice in the search space (as a scalar and/or per "
                f"joint): {list(names)}"
            )
        if gain not in joints:
            order.append(gain)
        if joint is None:
            scalar[gain] = pos
            continue
        slots = joints.setdefault(gain, {})
        if joint in slots:
            raise ValueError(f"duplicate per-joint coordinate {name!r} in the search space")
        slots[joint] = pos
    for gain, slots in joints.items():
        if sorted(slots) != list(range(len(slots))):
            raise ValueError(
                f"per-joint gain {gain!r} must have the coordinates {gain}[0] .. "
                f"{gain}[{len(slots) - 1}], got joints {sorted(slots)}"
            )
    return tuple(
        (g, scalar[g]) if g in scalar else (g, tuple(joints[g][j] for j in range(len(joints[g]))))
        for g in order
    )


def _layout(space: SearchSpace):
    return _layout_of(tuple(space.names))


def _per_joint_sizes(per_joint, names: tuple[str, ...]) -> dict[str, int]:
    """`{gain: n}` from `search_space`'s `per_joint` argument (ValueError on bad input)."""
    if per_joint is None:
        return {}

    def size(value, what):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"{what} must be an integer >= 1 (joints), got {value!r}")
        return int(value)

    if isinstance(per_joint, Mapping):
        for gain in per_joint:
            if gain not in names:
                raise ValueError(
                    f"per_joint names gain {gain!r}, which is not tuned (names={list(names)})"
                )
        return {g: size(n, f"per_joint[{g!r}]") for g, n in per_joint.items()}
    n = size(per_joint, "per_joint")
    return dict.fromkeys(names, n)


def search_space(
    controller: Controller | str,
    names: Sequence[str] | None = None,
    *,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    log: Mapping[str, bool] | None = None,
    per_joint: int | Mapping[str, int] | None = None,
) -> SearchSpace:
    """The search space of a controller's gains, from its declared defaults plus overrides.

    Each controller declares its tuned gains and ranges (`controller.search_space`): for
    NDO-NFTSM the paper's `beta, k1, K` (Sec. 4), for the others the analogous three (surface
    slope, reaching or adaptation gain, observer gain). Ranges are an ASSUMPTION documented in
    the controller modules (a decade or more around Table 1).

    Args:
      controller: a `Controller` or a registry name.
      names: gains to tune, in this order; default: the controller's declared gains plus any
        other gain named in `bounds`.
      bounds: `{name: (lower, upper)}` overriding or adding ranges (the gains' own units).
      log: `{name: bool}` overriding the log10 flags (default: the declared flag, False for a
        gain without a declared range).
      per_joint: tune gains per joint: an int `n` expands every tuned gain, `{name: n}` only
        those gains, into the coordinates `name[0] .. name[n-1]` (same box and log flag, in
        place of `name`), assembled by `to_gains` into `(n,)` arrays. `n` is the plant's joint
        count (`jf.plants.n_joints(plant)`, 3 for `finger3()`). Default: scalar gains.

    Returns:
      A validated `SearchSpace`.

    Raises:
      ValueError: naming the parameter, for an unknown gain, a gain without a range, a
        non-finite bound, `lower >= upper`, a log-scaled bound `<= 0`, a range leaving the
        gain's allowed set (e.g. `gamma` outside (1, 2)), or a `per_joint` size `< 1` or naming
        an untuned gain.
    """
    ctrl = controllers_lib.get(controller) if isinstance(controller, str) else controller
    fields = tuple(ctrl.default_gains._fields)
    bounds = {} if bounds is None else dict(bounds)
    log = {} if log is None else dict(log)
    if names is None:
        names = tuple(ctrl.search_space) + tuple(b for b in bounds if b not in ctrl.search_space)
    elif isinstance(names, str):
        names = (names,)
    names = tuple(names)
    if not names:
        raise ValueError(
            f"a search space needs at least one gain: {ctrl.name} declares none (its "
            "search_space is empty); pass names=[...] and bounds={name: (lower, upper)}"
        )
    for name in (*names, *bounds, *log):
        if name not in fields:
            raise ValueError(f"unknown gain {name!r} for {ctrl.name}; valid gains: {list(fields)}")
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate gain names in the search space: {list(names)}")
    for name in (*bounds, *log):
        if name not in names:
            raise ValueError(
                f"gain {name!r} has a bound/log override but is not in names={list(names)}"
            )
    lower, upper, flags = [], [], []
    for name in names:
        declared = ctrl.search_space.get(name)
        if name in bounds:
            pair = bounds[name]
            if not (isinstance(pair, Sequence) and len(pair) == 2):
                raise ValueError(f"bounds[{name!r}] must be a (lower, upper) pair, got {pair!r}")
            lo, hi = (float(v) for v in pair)
        elif declared is not None:
            lo, hi = float(declared.lower), float(declared.upper)
        else:
            raise ValueError(
                f"gain {name!r} of {ctrl.name} has no declared search range; pass "
                f"bounds={{{name!r}: (lower, upper)}}"
            )
        flag = bool(log.get(name, declared.log if declared is not None else False))
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"search range of {name!r} must be finite, got ({lo}, {hi})")
        if not lo < hi:
            raise ValueError(f"search range of {name!r}: lower={lo} must be < upper={hi}")
        if flag and lo <= 0:
            raise ValueError(
                f"search range of {name!r} is log-scaled, so its lower bound must be > 0, got {lo}"
            )
        allowed = ctrl.bounds.get(name)
        if allowed is not None and not allowed.contains(np.asarray([lo, hi])):
            raise ValueError(
                f"search range [{lo}, {hi}] of {name!r} leaves the allowed range "
                f"{allowed.describe()} of that gain of {ctrl.name}"
            )
        lower.append(lo)
        upper.append(hi)
        flags.append(flag)
    sizes = _per_joint_sizes(per_joint, names)
    coords, c_lo, c_hi, c_log = [], [], [], []
    for name, lo, hi, flag in zip(names, lower, upper, flags, strict=True):
        n = sizes.get(name)
        expanded = [name] if n is None else [coordinate_name(name, j) for j in range(n)]
        coords += expanded
        c_lo += [lo] * len(expanded)
        c_hi += [hi] * len(expanded)
        c_log += [flag] * len(expanded)
    return SearchSpace(tuple(coords), tuple(c_lo), tuple(c_hi), tuple(c_log))


def to_gains(space: SearchSpace, x, base_gains):
    """Gains pytree from a flat position: tuned gains from `x`, the others from `base_gains`.

    Args:
      space: the search space.
      x: (dim,) tuned gains in `space.names` order (traceable; leading batch axes allowed).
      base_gains: gains NamedTuple supplying every untuned gain.

    Returns:
      `base_gains` with the tuned fields replaced by the entries of `x`: a scalar gain becomes
      a 0-d array `x[i]`, a per-joint gain `k1` the `(n,)` array `(x[k1[0]], .., x[k1[n-1]])`.
    """
    x = jnp.asarray(x)
    if x.shape[-1:] != (space.dim,):
        raise ValueError(f"x must have shape ({space.dim},) for gains {space.names}, got {x.shape}")
    out = {}
    for gain, slot in _layout(space):
        if isinstance(slot, int):
            out[gain] = x[..., slot]
        elif slot == tuple(range(slot[0], slot[0] + len(slot))):
            out[gain] = x[..., slot[0] : slot[0] + len(slot)]  # contiguous: a slice
        else:
            out[gain] = jnp.take(x, np.asarray(slot), axis=-1)
    return base_gains._replace(**out)


def from_gains(space: SearchSpace, gains) -> jax.Array:
    """The flat position (dim,) of a gains pytree's tuned gains (traceable).

    A scalar coordinate needs a `()` gain; a per-joint gain of `n` coordinates takes a `(n,)`
    gain entry by entry, or a `()` gain broadcast to all `n` joints (e.g. Table 1 gains).
    """
    values: list[Any] = [None] * space.dim
    for gain, slot in _layout(space):
        v = jnp.asarray(getattr(gains, gain))
        if isinstance(slot, int):
            if v.ndim != 0:
                raise ValueError(
                    f"gain {gain!r} has shape {v.shape} but is tuned as a scalar; tune it per "
                    f"joint (search_space(..., per_joint={v.shape[-1] if v.ndim else 1})) or "
                    "pass a scalar"
                )
            values[slot] = v
            continue
        n = len(slot)
        if v.ndim == 0:
            v = jnp.broadcast_to(v, (n,))
        elif v.shape != (n,):
            raise ValueError(
                f"gain {gain!r} has shape {v.shape}; tuned per joint it must be () or ({n},)"
            )
        for j, pos in enumerate(slot):
            values[pos] = v[j]
    return jnp.stack(values)


def check_joints(space: SearchSpace, n_joints: int) -> None:
    """ValueError when a per-joint gain of `space` does not have `n_joints` coordinates."""
    for gain, n in space.per_joint.items():
        if n != n_joints:
            raise ValueError(
                f"search space tunes gain {gain!r} per joint over {n} joint(s), but the plant "
                f"has {n_joints}; use search_space(..., per_joint={n_joints})"
            )


def as_float_gains(gains):
    """Gains with every leaf a JAX array of the default float dtype (one jit signature)."""
    dtype = jnp.result_type(float)
    return jax.tree.map(lambda v: jnp.asarray(v, dtype=dtype), gains)


def check_inside(space: SearchSpace, x: np.ndarray, what: str) -> None:
    """ValueError naming the first coordinate of `x` (dim,) outside its range (e.g. `k1[1]`)."""
    for i, name in enumerate(space.names):
        lo, hi = space.lower[i], space.upper[i]
        if not (lo * (1 - 1e-9) - 1e-300 <= x[i] <= hi * (1 + 1e-9) + 1e-300):
            raise ValueError(f"{what} gain {name}={x[i]} is outside its search range [{lo}, {hi}]")


#: Relative distance (fraction of the box width, in search coordinates) that counts as "on a face".
FACE_TOL = 1e-3


def on_faces(space: SearchSpace, x, tol: float = FACE_TOL) -> dict[str, str]:
    """`{name: "lower" | "upper"}` for the coordinates of `x` (dim,) on a face of the box.

    Names are `space.names`: a per-joint gain reports its joints separately (`{"k1[1]": ...}`).

    A coordinate is on a face when it lies within `tol` of the box width from a bound, measured
    in search coordinates (log10 for log-flagged gains: for `kp` in [1, 1e4], within 0.004
    decades, i.e. kp >= 9,908). An optimum on a face means the box, not the cost, stopped the
    search: widen that range (`search_space(..., bounds=...)`) and tune again.
    """
    x = np.asarray(x, dtype=float)
    log = np.asarray(space.log, dtype=bool)
    lo, hi = np.asarray(space.lower, dtype=float), np.asarray(space.upper, dtype=float)
    z = np.asarray(to_internal(x, log))
    z_lo, z_hi = np.asarray(to_internal(lo, log)), np.asarray(to_internal(hi, log))
    u = (z - z_lo) / (z_hi - z_lo)
    faces = {}
    for i, name in enumerate(space.names):
        if u[i] <= tol:
            faces[name] = "lower"
        elif u[i] >= 1.0 - tol:
            faces[name] = "upper"
    return faces


def to_internal(x, log):
    """Search coordinates `z` of gains `x` (..., dim): `log10(x)` where `log`, else `x`.

    Double where: `log10` never sees the (possibly <= 0) linear coordinates it does not use.
    """
    safe = jnp.where(log, x, 1.0)
    return jnp.where(log, jnp.log10(safe), x)


def to_user(z, log, lower, upper):
    """Gains `x` (..., dim) of search coordinates `z`, inside `[lower, upper]`.

    `10**log10(b)` can miss `b` by an ulp; clipping keeps every evaluated point inside the box.
    """
    safe = jnp.where(log, z, 0.0)
    x = jnp.where(log, jnp.power(10.0, safe).astype(z.dtype), z)
    return jnp.clip(x, lower, upper)
