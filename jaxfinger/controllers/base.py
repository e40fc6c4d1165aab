"""The controller interface: pure `init` and `step` functions over a gains pytree.

A controller is data plus two pure functions, in the spirit of `optax.GradientTransformation`:

    state = controller.init(gains, nominal, obs0)
    out, state = controller.step(gains, nominal, state, obs)

Gains are always a function argument (a NamedTuple of arrays), never closed over, so
`jax.vmap` over a swarm of gains and `jax.grad` with respect to gains just work. `nominal` is
what the designer knows of the plant (nominal inertia `Jbar`, torque limit, control period).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class Observation(NamedTuple):
    """What the controller measures at a control instant."""

    t: jax.Array  # () s
    q: jax.Array  # (n,) rad, measured link angle
    qd: jax.Array  # (n,) rad/s, measured link velocity
    q_ref: jax.Array  # (n,) rad, reference
    qd_ref: jax.Array  # (n,) rad/s
    qdd_ref: jax.Array  # (n,) rad/s^2


class Nominal(NamedTuple):
    """The designer's model of the plant."""

    jbar: jax.Array  # (n,) kg m^2, nominal diagonal inertia of eq. (4)
    torque_limit: jax.Array  # (n,) N m, actuator limit (the controller saturates its output)
    dt: jax.Array  # () s, control period


class ControlOutput(NamedTuple):
    tau: jax.Array  # (n,) N m, applied (saturated) torque
    d_hat: jax.Array  # (n,) N m, the controller's estimate of the lumped disturbance d
    s: jax.Array  # (n,) sliding variable (PID: the tracking error e)


class Bound(NamedTuple):
    """Allowed range of one gain: `lower <(=) g <(=) upper`."""

    lower: float
    upper: float = math.inf
    lower_open: bool = False
    upper_open: bool = True

    def contains(self, value: np.ndarray) -> bool:
        lo_ok = value > self.lower if self.lower_open else value >= self.lower
        hi_ok = value < self.upper if self.upper_open else value <= self.upper
        return bool(np.all(lo_ok & hi_ok))

    def describe(self) -> str:
        left = "(" if self.lower_open else "["
        right = ")" if self.upper_open else "]"
        return f"{left}{self.lower:g}, {self.upper:g}{right}"


POSITIVE = Bound(0.0, lower_open=True)
NONNEGATIVE = Bound(0.0)


class SearchRange(NamedTuple):
    """Default PSO search range of one tuned gain."""

    lower: float
    upper: float
    log: bool  # search in log10 space (gains that span decades)


@dataclasses.dataclass(frozen=True, eq=False)
class Controller:
    """A control law: pure functions plus its gains' defaults, bounds and search space.

    Hashable by identity, so it can be a static argument of `jax.jit`: build it once (at module
    level, or cached as `jf.controllers.get` does) so that compiled programs are reused.

    Attributes:
      name: a short identifier (provenance, messages).
      init: `init(gains, nominal, obs0) -> state`, the controller state (any pytree).
      step: `step(gains, nominal, state, obs) -> (ControlOutput(tau, d_hat, s), state)`; `tau`
        (n,) N m is the commanded torque (the rollout saturates it at the plant's limit).
      default_gains: the gains container: a NamedTuple whose fields are numbers or (n,) arrays
        (one per joint). It is pytree data, always an argument, never closed over.
      bounds: `{gain: Bound}` allowed ranges, checked by `validate` on concrete values; a gain
        without a bound is only checked for NaN. Optional.
      search_space: `{gain: SearchRange}` default PSO ranges of the tuned gains; needed only by
        `jf.tuning.search_space` without explicit `bounds`. Optional.
      description: one line for listings.
    """

    name: str
    init: Callable[[Any, Nominal, Observation], Any]
    step: Callable[[Any, Nominal, Any, Observation], tuple[ControlOutput, Any]]
    default_gains: Any
    bounds: Mapping[str, Bound] = dataclasses.field(default_factory=dict)
    search_space: Mapping[str, SearchRange] = dataclasses.field(default_factory=dict)
    description: str = ""

    def __post_init__(self):
        fields = getattr(self.default_gains, "_fields", None)
        if fields is None:
            raise TypeError(
                f"controller {self.name!r}: default_gains must be a NamedTuple of gains, got "
                f"{type(self.default_gains).__name__}"
            )
        for what, mapping in (("bounds", self.bounds), ("search_space", self.search_space)):
            unknown = sorted(set(mapping) - set(fields))
            if unknown:
                raise ValueError(
                    f"controller {self.name!r}: {what} names unknown gain(s) {unknown}; "
                    f"gains: {list(fields)}"
                )

    @property
    def gains_type(self) -> type:
        return type(self.default_gains)

    def gains(self, n_joints: int | None = None, **overrides) -> Any:
        """Default gains with some replaced, validated: `ctrl.gains(k1=20.0)`.

        A gain is a number, or a list of one number per joint; `n_joints` (e.g.
        `jf.plants.n_joints(plant)`) checks the lists' length now rather than at the first
        simulation.
        """
        unknown = set(overrides) - set(self.default_gains._fields)
        if unknown:
            raise ValueError(
                f"unknown gain(s) {sorted(unknown)} for {self.name}; "
                f"valid gains: {list(self.default_gains._fields)}"
            )
        # Every field becomes an array (not only the overridden ones), so gains built with
        # different overrides share one jit cache entry.
        values = {**self.default_gains._asdict(), **overrides}
        cast = {}
        for k, v in values.items():
            try:
                cast[k] = jnp.asarray(v, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(
                    f"{self.name} gain {k} must be a number or a list of numbers (one per "
                    f"joint), got {v!r}"
                ) from None
        return self.validate(self.gains_type(**cast), n_joints=n_joints)

    def validate(self, gains, n_joints: int | None = None) -> Any:
        """Raise ValueError naming the first gain of a wrong shape or outside its range.

        Shapes (checked also on tracers: they are static): every gain is `()` or, one value per
        joint, `(n_joints,)`; without `n_joints` any `(n,)`. Ranges and NaN: concrete values
        only.
        """
        if not isinstance(gains, self.gains_type):
            raise TypeError(
                f"{self.name} expects gains of type {self.gains_type.__name__} "
                f"with fields {list(self.default_gains._fields)}, got {type(gains).__name__}"
            )
        for field, value in gains._asdict().items():
            if not isinstance(value, jax.core.Tracer) and not _numeric(value):
                raise TypeError(
                    f"{self.name} gain {field} must be a number or one number per joint, got "
                    f"{value!r}"
                )
            shape = tuple(np.shape(value))
            if len(shape) > 1 or (n_joints is not None and shape not in ((), (n_joints,))):
                expected = "() or (n_joints,)" if n_joints is None else f"() or ({n_joints},)"
                per = "" if n_joints is None else f" of the {n_joints}-joint plant"
                raise ValueError(
                    f"{self.name} gain {field} has shape {shape}; expected {expected}: a "
                    f"number, or one number per joint{per}"
                )
        for field, value in gains._asdict().items():
            if isinstance(value, jax.core.Tracer):
                continue  # inside jit/vmap: bounds are the caller's (e.g. PSO's) business
            arr = np.asarray(value)
            if np.any(np.isnan(arr)):
                raise ValueError(f"{self.name} gain {field} is NaN")
            bound = self.bounds.get(field)
            if bound is not None and not bound.contains(arr):
                raise ValueError(
                    f"{self.name} gain {field}={arr.tolist()} is outside its allowed range "
                    f"{bound.describe()}"
                )
        return gains

    def valid(self, gains) -> jax.Array:
        """() bool, traceable: no gain is NaN and each is inside its `bounds` (as `validate`).

        Under `jit`/`vmap` a range cannot raise; the cost path (`jaxfinger.sim.cost`) uses this
        to give out-of-range gains (e.g. a PSO particle with NFTSM `gamma = 3`) an `inf` cost.
        """
        ok = jnp.asarray(True)
        for field, value in gains._asdict().items():
            v = jnp.asarray(value)
            good = ~jnp.isnan(v)
            bound = self.bounds.get(field)
            if bound is not None:
                lo = v > bound.lower if bound.lower_open else v >= bound.lower
                hi = v < bound.upper if bound.upper_open else v <= bound.upper
                good = good & lo & hi
            ok = ok & jnp.all(good)
        return ok

    def guard(self, gains) -> tuple[Any, jax.Array]:
        """`(safe gains, valid)`: the gains where `valid(gains)`, else the defaults (traceable).

        The first half of equinox's double-where: the rollout runs on valid gains only, so its
        value and gradient stay finite; the caller masks the result (`where(valid, cost, inf)`).
        Valid gains pass through bitwise unchanged.
        """
        valid = self.valid(gains)

        def safe(g, d):
            g = jnp.asarray(g)
            d = jnp.asarray(d).astype(g.dtype)
            if d.shape != g.shape:
                d = jnp.broadcast_to(d.reshape(-1)[0], g.shape)
            return jnp.where(valid, g, d)

        fields = {k: safe(v, getattr(self.default_gains, k)) for k, v in gains._asdict().items()}
        return type(gains)(**fields), valid


def _numeric(value) -> bool:
    """Whether `value` is a real number or an array of them (not a string, None, an object)."""
    try:
        return np.asarray(value).dtype.kind in "biuf"
    except (TypeError, ValueError):
        return False


def gains_from_dict(controller: Controller, values: Mapping[str, Any]):
    """Gains from a mapping of names to numbers (e.g. parsed JSON), validated."""
    return controller.gains(**dict(values))


def gains_to_dict(gains) -> dict[str, Any]:
    """Gains as plain Python numbers/lists (JSON-ready)."""
    return {k: np.asarray(v).tolist() for k, v in gains._asdict().items()}


def tracking_error(obs: Observation):
    """`(e, e') = (q_r - q, q_r' - q')` (the paper's convention, Sec. 3.2.1)."""
    return obs.q_ref - obs.q, obs.qd_ref - obs.qd


def saturate(tau, nominal: Nominal):
    """Actuator saturation `clip(tau, -limit, limit)`."""
    return jnp.clip(tau, -nominal.torque_limit, nominal.torque_limit)
