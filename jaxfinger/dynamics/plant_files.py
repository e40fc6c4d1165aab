"""A plant of either model as a JSON file: `save(plant, path)` and `load(path)` (`jf.plants.load`).

    {"model": "Plant" | "TendonPlant", "name": "...", "parameters": {field: number or list}}

A `TendonPlant`'s `link` is a nested `Plant` record and its `contact` a `Contact` record or
`null`. Non-finite numbers (a rigid plant's `inf` tendon stiffness) are the strings
`"Infinity"`, ... of `jaxfinger.io.provenance`, so the file is strict JSON. The file is written
atomically; `load` checks the plant (`models.check`), so a bad file is a one-line ValueError.
"""

from __future__ import annotations

import json
import os

import jax.numpy as jnp

from ..io import provenance
from . import contact, models
from .joint_plant import Plant
from .tendon_plant import TendonPlant

__all__ = ["from_dict", "load", "save", "to_dict"]


def to_dict(plant, name: str | None = None) -> dict:
    """The JSON-safe record of a plant (see the module docstring)."""
    model = "TendonPlant" if models.is_tendon(plant) else "Plant"
    return {"model": model, "name": name, "parameters": provenance.to_jsonable(plant)}


def _arrays(cls, record: dict, where: str):
    missing = [f for f in cls._fields if f not in record and f != "contact"]
    if missing:
        raise ValueError(f"{where}: missing parameter {missing[0]}")
    return {f: jnp.asarray(provenance.as_array(record[f])) for f in cls._fields if f in record}


def from_dict(record: dict, where: str = "plant") -> Plant | TendonPlant:
    """The plant of a record written by `to_dict` (checked)."""
    model = record.get("model")
    params = record.get("parameters")
    if not isinstance(params, dict):
        raise ValueError(f"{where}: no 'parameters' object")
    if model == "Plant":
        plant = Plant(**_arrays(Plant, params, where))
    elif model == "TendonPlant":
        fields = {k: v for k, v in params.items() if k not in ("link", "contact")}
        own = _arrays(TendonPlant, {**fields, "link": 0}, where)
        own.pop("link")
        link = Plant(**_arrays(Plant, params.get("link") or {}, f"{where}: link"))
        obj = params.get("contact")
        touch = None if obj is None else contact.Contact(**_arrays(contact.Contact, obj, where))
        plant = TendonPlant(link=link, contact=touch, **own)
    else:
        raise ValueError(f"{where}: 'model' must be 'Plant' or 'TendonPlant', got {model!r}")
    try:
        return models.check(plant)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None


def save(plant, path: str | os.PathLike, name: str | None = None) -> None:
    """Write `plant` to `path` as strict JSON, atomically."""
    provenance.atomic_write_json(path, to_dict(plant, name))


def load(path: str | os.PathLike) -> Plant | TendonPlant:
    """The plant in a file written by `save` (or `Identification.save`'s `plant.json`).

    Raises:
      ValueError: one line naming the file: not JSON, an unknown model, a missing or bad
        parameter.
    """
    path = os.fspath(path)
    try:
        with open(path) as f:
            record = json.load(f)
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not a JSON file ({err.msg}, line {err.lineno})") from None
    if not isinstance(record, dict):
        raise ValueError(f"{path}: expected a JSON object")
    return from_dict(record, path)
