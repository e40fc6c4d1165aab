"""Atomic checkpoints of pytrees of arrays in a single ``.npz`` file.

A checkpoint holds the leaves of one pytree (NumPy or JAX arrays, Python scalars, and PRNG key
arrays, both raw ``uint32`` keys from ``jax.random.PRNGKey`` and typed keys from
``jax.random.key``) plus a JSON-able metadata dictionary. The tree *structure* is not pickled:
:func:`load` restores the leaves into the structure of a template (``like``), and checks that
the leaf paths, shapes and dtypes agree, so a checkpoint can never be silently loaded into the
wrong kind of state.

Writes are atomic: the file is written to a temporary file in the same directory, flushed and
``fsync``-ed, then moved over the destination with ``os.replace`` (atomic on POSIX and
Windows). A crash or an exception while saving leaves the previous checkpoint intact and no
temporary file behind.

Example:
    >>> state = {"x": jnp.zeros(3), "key": jax.random.key(0)}
    >>> checkpoint.save("run.npz", state, metadata={"iteration": 3})
    >>> state, meta = checkpoint.load("run.npz", like=state)
"""

from __future__ import annotations

import json
import os
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from . import files

__all__ = ["save", "load", "load_metadata"]

# Bumped whenever the on-disk layout changes, so old files fail loudly instead of misloading.
FORMAT = "jaxfinger.checkpoint/1"
_META_KEY = "__metadata__"


def _is_typed_key(x: Any) -> bool:
    dtype = getattr(x, "dtype", None)
    return dtype is not None and jnp.issubdtype(dtype, jax.dtypes.prng_key)


def _leaf_paths(tree: Any) -> tuple[list[str], list[Any], Any]:
    """Flattens ``tree`` (typed keys are leaves) and names every leaf by its key path."""
    path_leaves, treedef = jax.tree_util.tree_flatten_with_path(tree)
    paths = [jax.tree_util.keystr(p) for p, _ in path_leaves]
    leaves = [leaf for _, leaf in path_leaves]
    return paths, leaves, treedef


def save(path: str | os.PathLike, tree: Any, metadata: dict | None = None) -> None:
    """Atomically writes a pytree of arrays and a metadata dict to one ``.npz`` file.

    Args:
        path: destination file. Written exactly at this path (no suffix is appended); use a
            ``.npz`` suffix by convention. Its directory must exist.
        tree: pytree whose leaves are arrays, scalars or PRNG key arrays (typed keys are
            stored as their ``jax.random.key_data`` plus the key implementation name).
        metadata: JSON-serialisable dict stored alongside (e.g. iteration counter, settings,
            versions). ``None`` stores ``{}``.

    Raises:
        TypeError: if ``metadata`` is not JSON-serialisable (raised before anything is
            written).
        OSError: if writing fails; the previous file at ``path`` is then left untouched.
    """
    path = os.fspath(path)
    paths, leaves, _ = _leaf_paths(tree)
    arrays: dict[str, np.ndarray] = {}
    leaf_info = []
    for i, (name, leaf) in enumerate(zip(paths, leaves, strict=True)):
        if _is_typed_key(leaf):
            arrays[f"leaf_{i}"] = np.asarray(jax.random.key_data(leaf))
            leaf_info.append({"path": name, "key_impl": str(jax.random.key_impl(leaf))})
        else:
            arrays[f"leaf_{i}"] = np.asarray(leaf)
            leaf_info.append({"path": name, "key_impl": None})
    header = {
        "format": FORMAT,
        "leaves": leaf_info,
        "metadata": {} if metadata is None else metadata,
    }
    # Serialise first: a bad metadata dict must fail before a temporary file exists.
    arrays[_META_KEY] = np.asarray(json.dumps(header))

    with files.atomic_path(path) as tmp, open(tmp, "wb") as fh:
        _write_npz(fh, arrays)
        fh.flush()


def _write_npz(fh, arrays: dict[str, np.ndarray]) -> None:
    # A separate function so that tests can simulate a failure in the middle of a write.
    np.savez(fh, **arrays)


def _read_header(npz) -> dict:
    if _META_KEY not in npz.files:
        raise ValueError("not a jaxfinger checkpoint: missing metadata entry")
    header = json.loads(str(npz[_META_KEY][()]))
    if header.get("format") != FORMAT:
        raise ValueError(
            f"unsupported checkpoint format {header.get('format')!r}; expected {FORMAT!r}"
        )
    return header


def load_metadata(path: str | os.PathLike) -> dict:
    """Reads only the metadata dict of a checkpoint written by :func:`save`.

    Args:
        path: checkpoint file.

    Returns:
        The metadata dict given to :func:`save`.
    """
    with np.load(os.fspath(path), allow_pickle=False) as npz:
        return _read_header(npz)["metadata"]


def load(path: str | os.PathLike, like: Any) -> tuple[Any, dict]:
    """Restores a checkpoint into the structure of ``like``.

    Args:
        path: checkpoint file written by :func:`save`.
        like: template pytree with the same structure, leaf shapes and dtypes as the saved one
            (e.g. a freshly initialised state). Only its structure, shapes, dtypes and key
            implementations are used. Typed-key leaves in ``like`` are restored as typed keys
            with ``jax.random.wrap_key_data``; raw ``uint32`` keys stay raw.

    Returns:
        ``(tree, metadata)``: the restored pytree (leaves are JAX arrays) and the metadata dict.

    Raises:
        ValueError: if the file's leaf paths, shapes or dtypes do not match ``like``.
    """
    paths, like_leaves, treedef = _leaf_paths(like)
    with np.load(os.fspath(path), allow_pickle=False) as npz:
        header = _read_header(npz)
        saved = header["leaves"]
        saved_paths = [s["path"] for s in saved]
        if saved_paths != paths:
            raise ValueError(
                f"checkpoint {os.fspath(path)!r} has leaves {saved_paths}, but `like` has {paths}"
            )
        out = []
        for i, (name, ref, info) in enumerate(zip(paths, like_leaves, saved, strict=True)):
            data = npz[f"leaf_{i}"]
            if _is_typed_key(ref):
                impl_obj = jax.random.key_impl(ref)
                impl = str(impl_obj)
                if info["key_impl"] != impl:
                    raise ValueError(
                        f"leaf {name}: checkpoint holds key implementation "
                        f"{info['key_impl']!r}, `like` expects a typed key of {impl!r}"
                    )
                ref_data = jax.random.key_data(ref)
                _check_leaf(name, data, ref_data.shape, ref_data.dtype)
                out.append(jax.random.wrap_key_data(jnp.asarray(data), impl=impl_obj))
            else:
                if info["key_impl"] is not None:
                    raise ValueError(
                        f"leaf {name}: checkpoint holds a typed key, `like` has a plain array"
                    )
                ref_arr = np.asarray(ref) if not hasattr(ref, "dtype") else ref
                _check_leaf(name, data, np.shape(ref_arr), ref_arr.dtype)
                out.append(jnp.asarray(data))
    return jax.tree_util.tree_unflatten(treedef, out), header["metadata"]


def _check_leaf(name: str, data: np.ndarray, shape, dtype) -> None:
    if tuple(data.shape) != tuple(shape) or np.dtype(data.dtype) != np.dtype(dtype):
        raise ValueError(
            f"leaf {name}: checkpoint has shape {tuple(data.shape)} dtype {data.dtype}, "
            f"`like` expects shape {tuple(shape)} dtype {np.dtype(dtype)}"
        )
