"""Fingerprints: short sha256 digests of what defines a problem, so a checkpoint can be checked.

    fp = fingerprint.of(plant=plant, batch=batch, objective=objective.as_dict())
    # {"plant": "3f9a0c1e2b7d", "batch": "...", "objective": "..."}
    fingerprint.differences(saved_fp, fp)   # ["plant: checkpoint 3f9a.. vs now 81c2.."]

`digest(obj)` hashes a value by content: array leaves of a pytree (NumPy, JAX, Python numbers)
by their dtype, shape and bytes, and everything else (strings, dicts of settings, the tree
structure) by a canonical JSON or `repr`. Two runs with the same data and settings give the same
digest on every machine with the same byte order; any changed leaf, shape, dtype or setting
changes it.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import jax
import numpy as np

__all__ = ["DIGEST_CHARS", "differences", "digest", "of"]

#: Hex characters kept of each sha256 digest (48 bits: enough to tell settings apart).
DIGEST_CHARS = 12


def _update(h, obj: Any) -> None:
    if obj is None or isinstance(obj, str | bool):
        h.update(repr(obj).encode())
        return
    if isinstance(obj, dict):
        h.update(b"{")
        for k in sorted(obj, key=str):
            h.update(repr(k).encode())
            _update(h, obj[k])
        h.update(b"}")
        return
    leaves, treedef = jax.tree_util.tree_flatten(obj)
    if treedef.num_leaves == 1 and treedef.num_nodes == 1 and leaves[0] is obj:
        _update_leaf(h, obj)
        return
    h.update(str(treedef).encode())
    for leaf in leaves:
        _update_leaf(h, leaf)


def _update_leaf(h, leaf: Any) -> None:
    if leaf is None or isinstance(leaf, str | bool):
        h.update(repr(leaf).encode())
        return
    dtype = getattr(leaf, "dtype", None)
    if dtype is not None and jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key):
        leaf = jax.random.key_data(leaf)
    try:
        arr = np.asarray(leaf)
    except Exception:  # noqa: BLE001 - not an array: its repr is its identity
        h.update(repr(leaf).encode())
        return
    if arr.dtype == object:
        h.update(repr(leaf).encode())
        return
    arr = np.ascontiguousarray(arr)
    h.update(f"{arr.dtype.str}{arr.shape}".encode())
    h.update(arr.tobytes())


def digest(obj: Any) -> str:
    """Short sha256 hex digest (`DIGEST_CHARS` characters) of a pytree or settings value."""
    h = hashlib.sha256()
    _update(h, obj)
    return h.hexdigest()[:DIGEST_CHARS]


def of(**components: Any) -> dict[str, str]:
    """`{name: digest(value)}` for every component, e.g. `of(plant=p, objective=obj)`."""
    out = {name: digest(value) for name, value in components.items()}
    json.dumps(out)  # always JSON-able (it goes into checkpoint metadata)
    return out


def differences(saved: Any, now: dict[str, str]) -> list[str]:
    """`"name: checkpoint X vs now Y"` for every component that differs (missing: `None`)."""
    saved = saved if isinstance(saved, dict) else {}
    names = list(now) + [k for k in saved if k not in now]
    return [
        f"{k}: checkpoint {saved.get(k)} vs now {now.get(k)}"
        for k in names
        if saved.get(k) != now.get(k)
    ]
