"""Plants drawn from an identification's uncertainty: the robust batch of identify-then-tune.

    draws = jf.identify.draw_plants(ident, jax.random.PRNGKey(0), 8)     # tuple of 8 plants
    draws = jf.identify.draw_plants("ident/identified.json", key, 8)     # plant.json beside it
    batch = jf.tuning.robust_batch(ident.plant, 4, (1.0,), plants=draws)  # 8 x 4 scenarios

The fit's unknowns `z` (`identify.parameters`: `log(value)` of the positive fields, the value of
the signed ones, one entry per joint or one when shared) are asymptotically Gaussian, `z ~ N(z*,
Cov)` with `Cov = sigma^2 (J^T J)^-1` (`identify.uncertainty`). A draw is

    z_i = z* + V diag(sqrt(max(w, 0))) e_i,   e_i ~ N(0, I) from `key`,   Cov = V diag(w) V^T

over the physical block of `Cov` (the initial states marginalised out), so a positive field is
`exp(z_i)` and stays positive (log-normal draws). The torque offset is not a plant field: it is
marginalised out too. A parameter that is not identifiable (infinite standard error) has no
distribution to draw from: a one-line `ValueError` names it.
"""

from __future__ import annotations

import json
import os

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics import models, plant_files
from . import parameters

__all__ = ["draw_plants", "distribution"]


def _record(ident) -> tuple[dict, str]:
    """`(identified.json record, what it is called in errors)` of an Identification or a file."""
    if isinstance(ident, str | os.PathLike):
        path = os.fspath(ident)
        try:
            with open(path) as f:
                record = json.load(f)
        except FileNotFoundError:
            raise ValueError(f"{path}: no such identification file") from None
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}: not a JSON file ({err.msg}, line {err.lineno})") from None
        if not isinstance(record, dict):
            raise ValueError(f"{path}: expected a JSON object (an identified.json)")
        return record, path
    if isinstance(ident, dict):
        return ident, "the identification record"
    if hasattr(ident, "as_dict") and hasattr(ident, "covariance"):
        return ident.as_dict(), "the identification"
    raise TypeError(
        f"ident must be a jf.identify.Identification or the path of an identified.json, got "
        f"{type(ident).__name__}"
    )


def _number(v) -> float:
    return float(v) if not isinstance(v, str) else float(v.replace("Infinity", "inf"))


def distribution(ident) -> tuple[tuple, np.ndarray, np.ndarray]:
    """`(blocks, mean (p,), covariance (p, p))` of the physical unknowns `z` of a fit.

    `blocks`: `(name, size)` per free plant field, in `z` order (the torque offset left out).

    Raises:
      ValueError: one line: a record without covariance, a non-identifiable parameter.
    """
    record, where = _record(ident)
    for key in ("free", "labels", "parameters", "covariance"):
        if key not in record:
            extra = " (written before identified.json held it: identify again)" * (
                key == "covariance"
            )
            raise ValueError(f"{where}: no {key!r} to draw plants from{extra}")
    labels = list(record["labels"])
    cov = np.array([[_number(v) for v in row] for row in record["covariance"]], float)
    if cov.shape != (len(labels), len(labels)):
        raise ValueError(
            f"{where}: covariance is {cov.shape}, expected ({len(labels)}, {len(labels)}) "
            "(one row per label)"
        )
    blocks, means, keep, i = [], [], [], 0
    for name in record["free"]:
        size = sum(1 for lb in labels if lb == name or lb.startswith(f"{name}["))
        value = np.asarray([_number(v) for v in record["parameters"][name]["value"]], float)
        value = value[:size]
        if name != parameters.TORQUE_OFFSET:
            log = name not in parameters.SIGNED
            blocks.append((name, size))
            means.append(np.log(value) if log else value)
            keep += list(range(i, i + size))
        i += size
    cov = cov[np.ix_(keep, keep)]
    bad = [labels[j] for j, k in enumerate(keep) if not np.all(np.isfinite(cov[j]))]
    if bad:
        raise ValueError(
            f"{where}: cannot draw plants: {', '.join(bad)} not identifiable from the "
            "recordings (infinite standard error); fix them (leave them out of free) and "
            "identify again"
        )
    return tuple(blocks), np.concatenate(means) if means else np.zeros(0), cov


def _set(plant, path: str, value):
    """`plant` with the leaf at the dotted `path` replaced by `value`."""
    head, _, rest = path.partition(".")
    if not rest:
        return plant._replace(**{head: value})
    return plant._replace(**{head: _set(getattr(plant, head), rest, value)})


def _default_plant(ident, where: str):
    if hasattr(ident, "plant") and models.is_plant(ident.plant):
        return ident.plant
    if isinstance(ident, str | os.PathLike):
        beside = os.path.join(os.path.dirname(os.fspath(ident)), "plant.json")
        if os.path.exists(beside):
            return plant_files.load(beside)
    raise ValueError(f"{where}: pass plant= (the plant the draws change; no plant.json beside it)")


def draw_plants(ident, key, n: int, plant=None) -> tuple:
    """`n` plants with the identified fields drawn from the fit's covariance (module docstring).

    Args:
      ident: a `jf.identify.Identification`, or the path of an `identified.json` (or its dict).
      key: a `jax.random.PRNGKey`: the draws are a pure function of it.
      n: number of plants (>= 1).
      plant: the plant whose free fields the draws replace (default: the identified plant; for
        a file, the `plant.json` beside it). Every other field is kept.

    Returns:
      A tuple of `n` plants of `plant`'s type (positive fields > 0 in every draw).

    Raises:
      ValueError: one line: `n` < 1, no covariance in the record, a parameter that is not
        identifiable, a field whose width differs from the plant's.
    """
    if isinstance(n, bool) or not (isinstance(n, int | np.integer) and n >= 1):
        raise ValueError(f"n (plants to draw) must be an integer >= 1, got {n!r}")
    blocks, mean, cov = distribution(ident)
    where = os.fspath(ident) if isinstance(ident, str | os.PathLike) else "the identification"
    plant = _default_plant(ident, where) if plant is None else models.as_plant(plant)
    lay_blocks = []
    for name, size in blocks:
        path = models.field_path(plant, name)
        width = int(np.size(parameters.get_field(plant, path)))
        if size not in (1, width):
            raise ValueError(f"{where}: {name} has {size} identified values, the plant has {width}")
        lay_blocks.append(parameters.Block(name, path, size, width, name not in parameters.SIGNED))
    w, v = np.linalg.eigh(0.5 * (cov + cov.T)) if cov.size else (np.zeros(0), np.zeros((0, 0)))
    root = v * np.sqrt(np.clip(w, 0.0, None))  # Cov = root root^T
    with jax.enable_x64(True):  # the same draws in float32 and float64 sessions
        eps = np.asarray(jax.random.normal(key, (int(n), mean.size), jnp.float64), float)
    zs = mean[None, :] + eps @ root.T
    out = []
    for z in zs:
        drawn, i = plant, 0
        for b in lay_blocks:
            value = np.exp(z[i : i + b.size]) if b.log else z[i : i + b.size]
            leaf = parameters.get_field(plant, b.path)
            value = np.broadcast_to(value, (b.width,)).reshape(np.shape(leaf))
            drawn = _set(drawn, b.path, jnp.asarray(value, jnp.result_type(leaf)))
            i += b.size
        out.append(drawn)
    return tuple(out)
