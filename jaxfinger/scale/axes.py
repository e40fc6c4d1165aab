"""Sweep axes: named parameters, their values, and the points a sweep visits.

    axis = parse_axis("plant.tendon_stiffness=log:1:1000:40")   # 40 log-spaced values
    axis = parse_axis("gains.K=lin:5:500:10")                   # 10 evenly spaced values
    axis = parse_axis("config.dt=0.001,0.002,0.005")            # a list (static: recompiles)
    axis = parse_axis("config.integrator=rk4,euler")

A name is `group.field`: `plant.<Plant field>` (the value is applied to every joint),
`scenario.<field>` (top level: `inertia_scale`, `initial_error`, ...; nested:
`scenario.disturbance.noise_std`, `scenario.reference.amplitude`; a nested field may be named
without its parent when unique, `scenario.noise_std`), `gains.<gain>` or
`config.<dt|substeps|integrator|model>`. Plant, scenario and gain axes are *data* (one compiled,
vmapped program); config axes are *static* (one program per distinct value).

`points(axes, sample, n, seed)` gives the points: the full grid (`"grid"`, axis 0 slowest), or
`n` random (`"random"`, uniform; log-uniform on a `log:` axis) or Sobol (`"sobol"`, a
low-discrepancy sequence, at most `len(SOBOL_DIRECTIONS) + 1` continuous axes) points; a list
axis draws one of its values at random (the Sobol coordinate picks the index).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping, Sequence

import numpy as np

from ..dynamics import integrators
from ..dynamics.plants import Plant
from ..dynamics.tendons import TendonPlant
from ..sim.config import MODELS
from ..sim.scenarios import Disturbance, Reference, Scenario

__all__ = [
    "CONFIG_FIELDS",
    "SAMPLES",
    "Axis",
    "as_axes",
    "parse_axis",
    "points",
    "sobol",
]

CONFIG_FIELDS = ("dt", "substeps", "integrator", "model")
SAMPLES = ("grid", "random", "sobol")
_SCENARIO_TOP = tuple(f for f in Scenario._fields if f not in ("reference", "disturbance", "key"))
_NESTED = {"reference": Reference._fields, "disturbance": Disturbance._fields}


@dataclasses.dataclass(frozen=True)
class Axis:
    """One swept parameter.

    Attributes:
      name: canonical `group.field` name (`scenario.disturbance.noise_std`).
      values: the grid values (floats; for `config.integrator` / `config.model` strings, for
        `config.substeps` ints or None for automatic).
      scale: `"lin"` or `"log"` (a continuous range `[lower, upper]`) or `"list"`.
      lower, upper: the range of a `lin` / `log` axis (NaN for a list).
    """

    name: str
    values: tuple
    scale: str = "list"
    lower: float = math.nan
    upper: float = math.nan

    @property
    def group(self) -> str:
        """`plant`, `scenario`, `gains` or `config`."""
        return self.name.split(".", 1)[0]

    @property
    def field(self) -> str:
        """The field path after the group (`disturbance.noise_std`)."""
        return self.name.split(".", 1)[1]

    @property
    def static(self) -> bool:
        """True for a config axis (a new compilation per value)."""
        return self.group == "config"

    @property
    def numeric(self) -> bool:
        return not (self.static and self.field in ("integrator", "model"))

    def spec(self) -> str:
        """The spec string this axis parses from (round trip)."""
        if self.scale in ("lin", "log"):
            return f"{self.name}={self.scale}:{self.lower!r}:{self.upper!r}:{len(self.values)}"
        return f"{self.name}=" + ",".join("auto" if v is None else str(v) for v in self.values)


def _canonical_name(name: str) -> str:
    name = name.strip()
    group, dot, field = name.partition(".")
    if not dot or not field:
        raise ValueError(
            f"axis {name!r}: a name is group.field with group plant, scenario, gains or config"
        )
    if group == "plant":
        valid = {*Plant._fields, *TendonPlant._fields} - {"link", "contact"}
        if field not in valid:
            raise ValueError(f"axis {name!r}: unknown plant field; valid: {sorted(valid)}")
        return name
    if group == "scenario":
        if field in _SCENARIO_TOP:
            return name
        parent, dot, leaf = field.partition(".")
        if dot:
            if parent in _NESTED and leaf in _NESTED[parent]:
                return name
        else:
            owners = [p for p, fields in _NESTED.items() if field in fields]
            if len(owners) == 1:
                return f"scenario.{owners[0]}.{field}"
        valid = [*_SCENARIO_TOP, *(f"{p}.{f}" for p, fs in _NESTED.items() for f in fs)]
        raise ValueError(f"axis {name!r}: unknown scenario field; valid: {valid}")
    if group == "gains":
        if not field.isidentifier():
            raise ValueError(f"axis {name!r}: a gain name must be an identifier")
        return name  # checked against the controllers by the sweep
    if group == "config":
        if field not in CONFIG_FIELDS:
            raise ValueError(
                f"axis {name!r}: unknown config field; valid: {list(CONFIG_FIELDS)} "
                "(t_final fixes the horizon of the whole sweep)"
            )
        return name
    raise ValueError(
        f"axis {name!r}: unknown group {group!r}; valid: plant, scenario, gains, config"
    )


def _number(text: str, name: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"axis {name!r}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"axis {name!r}: values must be finite, got {text!r}")
    return value


def _range(name: str, scale: str, body: str) -> Axis:
    parts = body.split(":")
    if len(parts) != 3:
        raise ValueError(f"axis {name!r}: expected {scale}:LOWER:UPPER:COUNT, got {body!r}")
    lower, upper = _number(parts[0], name), _number(parts[1], name)
    try:
        count = int(parts[2])
    except ValueError:
        raise ValueError(f"axis {name!r}: COUNT must be an integer, got {parts[2]!r}") from None
    if count < 2:
        raise ValueError(f"axis {name!r}: empty range: COUNT must be >= 2, got {count}")
    if not lower < upper:
        raise ValueError(f"axis {name!r}: empty range: LOWER={lower:g} must be < UPPER={upper:g}")
    if scale == "log":
        if lower <= 0:
            raise ValueError(f"axis {name!r}: log bounds must be > 0, got LOWER={lower:g}")
        values = np.geomspace(lower, upper, count)
    else:
        values = np.linspace(lower, upper, count)
    return Axis(name, tuple(float(v) for v in values), scale, lower, upper)


def _static_value(name: str, field: str, value):
    """A config value, checked (one-line ValueError naming the axis)."""
    if field == "integrator":
        if value not in integrators.INTEGRATORS:
            raise ValueError(
                f"axis {name!r}: unknown integrator {value!r}; "
                f"valid: {list(integrators.INTEGRATORS)}"
            )
        return str(value)
    if field == "model":
        if value not in MODELS:
            raise ValueError(f"axis {name!r}: unknown model {value!r}; valid: {list(MODELS)}")
        return str(value)
    if field == "substeps":
        if value is None or value == "auto":
            return None
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = math.nan
        if not (number.is_integer() and number >= 1):
            raise ValueError(
                f"axis {name!r}: substeps must be integers >= 1 or auto, got {value!r}"
            )
        return int(number)
    number = float(value) if not isinstance(value, str) else _number(value, name)
    if not (math.isfinite(number) and number > 0):
        raise ValueError(f"axis {name!r}: dt must be a finite number > 0 s, got {value!r}")
    return number


def _list(name: str, values: Sequence) -> Axis:
    values = list(values)
    if not values:
        raise ValueError(f"axis {name!r}: empty list of values")
    group, field = name.split(".", 1)
    if group == "config":
        out = tuple(_static_value(name, field, v) for v in values)
    else:
        bad = [v for v in values if not isinstance(v, str | int | float | np.number)]
        if bad or any(isinstance(v, bool | np.bool_) for v in values):
            raise ValueError(f"axis {name!r}: values must be finite numbers, got {list(values)}")
        out = tuple(_number(v, name) if isinstance(v, str) else float(v) for v in values)
        if not all(math.isfinite(v) for v in out):
            raise ValueError(f"axis {name!r}: values must be finite, got {list(values)}")
    if len(set(out)) != len(out):
        raise ValueError(f"axis {name!r}: repeated values {list(values)}")
    return Axis(name, out)


def parse_axis(spec: str) -> Axis:
    """An `Axis` from `NAME=lin:LOWER:UPPER:COUNT`, `NAME=log:...` or `NAME=V1,V2,...`.

    Raises:
      ValueError: one line naming the axis (unknown field, empty range, log bound <= 0, bad or
        out-of-range static value).
    """
    name, eq, body = str(spec).partition("=")
    if not eq or not body.strip():
        raise ValueError(f"axis {spec!r}: expected NAME=lin:A:B:N, NAME=log:A:B:N or NAME=V1,V2")
    name = _canonical_name(name)
    body = body.strip()
    scale, colon, rest = body.partition(":")
    if colon and scale in ("lin", "log"):
        if name.startswith("config."):
            raise ValueError(f"axis {name!r}: a config axis takes a list of values, not a range")
        return _range(name, scale, rest)
    if colon:
        raise ValueError(f"axis {name!r}: unknown scale {scale!r}; use lin:, log: or a list")
    return _list(name, [v.strip() for v in body.split(",")])


def as_axes(axes) -> tuple[Axis, ...]:
    """Axes from spec strings, `Axis` objects, or a mapping `name -> values | "lin:..."`."""
    if isinstance(axes, str | Axis):
        axes = [axes]
    if axes is None:
        raise ValueError("axes must be spec strings, Axis objects or {name: values}, got None")
    if isinstance(axes, Mapping):
        items = []
        for name, values in axes.items():
            if isinstance(values, str):
                items.append(parse_axis(f"{name}={values}"))
            else:
                values = np.atleast_1d(np.asarray(values, dtype=object)).tolist()
                items.append(_list(_canonical_name(name), values))
        axes = items
    out = tuple(a if isinstance(a, Axis) else parse_axis(a) for a in axes)
    names = [a.name for a in out]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"axis {repeated[0]!r} is given twice")
    return out


# --- points ------------------------------------------------------------------------------------

# Sobol direction numbers (Joe & Kuo 2008, new-joe-kuo-6.21201) for dimensions 2..10:
# (degree s, coefficient a, initial m_1..m_s). Dimension 1 is the van der Corput sequence.
SOBOL_DIRECTIONS = (
    (1, 0, (1,)),
    (2, 1, (1, 3)),
    (3, 1, (1, 3, 1)),
    (3, 2, (1, 1, 1)),
    (4, 1, (1, 1, 3, 3)),
    (4, 4, (1, 3, 5, 13)),
    (5, 2, (1, 1, 5, 5, 17)),
    (5, 4, (1, 1, 5, 5, 5)),
    (5, 7, (1, 1, 7, 11, 19)),
)
_BITS = 32


def _direction_numbers(dim: int) -> np.ndarray:
    """`V[j, k] = m_k 2^(BITS - k)`, (dim, BITS) uint64."""
    v = np.zeros((dim, _BITS), dtype=np.uint64)
    v[0] = [1 << (_BITS - 1 - k) for k in range(_BITS)]
    for j in range(1, dim):
        s, a, m = SOBOL_DIRECTIONS[j - 1]
        mm = list(m)
        for k in range(s, _BITS):
            new = mm[k - s] ^ (mm[k - s] << s)
            for i in range(1, s):
                if (a >> (s - 1 - i)) & 1:
                    new ^= mm[k - i] << i
            mm.append(new)
        v[j] = [mm[k] << (_BITS - 1 - k) for k in range(_BITS)]
    return v


def sobol(n: int, dim: int) -> np.ndarray:
    """The first `n` points of the (unscrambled) Sobol sequence in `[0, 1)^dim`, (n, dim).

    Gray-code construction; the first point is 0. Every block of `2^k` points puts one point
    in each of the `2^k` equal intervals of every coordinate.
    """
    if dim > len(SOBOL_DIRECTIONS) + 1:
        raise ValueError(
            f"sobol sampling supports at most {len(SOBOL_DIRECTIONS) + 1} axes, got {dim}"
        )
    v = _direction_numbers(dim)
    out = np.zeros((n, dim), dtype=np.uint64)
    x = np.zeros(dim, dtype=np.uint64)
    for i in range(1, n):
        c = ((~(i - 1)) & i).bit_length() - 1  # index of the lowest zero bit of i - 1
        x ^= v[:, c]
        out[i] = x
    return out.astype(np.float64) / float(1 << _BITS)


def points(axes: Sequence[Axis], sample: str = "grid", n: int | None = None, seed: int = 0):
    """The sweep's points: `{axis name: (N,) values}` (object arrays for string axes).

    `grid`: the product of every axis's values, the first axis slowest. `random` / `sobol`: `n`
    points, ranges sampled continuously (log-uniform on a log axis), lists by index.
    """
    if sample not in SAMPLES:
        raise ValueError(f"sample must be one of {list(SAMPLES)}, got {sample!r}")
    if not axes:
        return {}
    if sample == "grid":
        if n is not None:
            raise ValueError("n is only for sample='random' or 'sobol' (a grid has every point)")
        index = np.indices([len(a.values) for a in axes]).reshape(len(axes), -1)
        return {a.name: _take(a, idx) for a, idx in zip(axes, index, strict=True)}
    if n is None or isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise ValueError(f"n must be an integer >= 1 for sample={sample!r}, got {n!r}")
    n = int(n)
    if sample == "random":
        u = np.random.default_rng(seed).random((n, len(axes)))
    else:
        u = sobol(n, len(axes))
    out = {}
    for j, a in enumerate(axes):
        if a.scale == "lin":
            out[a.name] = a.lower + (a.upper - a.lower) * u[:, j]
        elif a.scale == "log":
            lo, hi = math.log(a.lower), math.log(a.upper)
            out[a.name] = np.exp(lo + (hi - lo) * u[:, j])
        else:
            idx = np.minimum((u[:, j] * len(a.values)).astype(int), len(a.values) - 1)
            out[a.name] = _take(a, idx)
    return out


def _take(axis: Axis, idx: np.ndarray) -> np.ndarray:
    if axis.numeric and not (axis.static and axis.field == "substeps"):
        return np.asarray(axis.values, dtype=float)[idx]
    return np.asarray(axis.values, dtype=object)[idx]
