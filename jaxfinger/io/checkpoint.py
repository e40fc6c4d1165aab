"""Atomic checkpoints of pytrees of arrays in a single ``.npz`` file.

A checkpoint holds the leaves of one pytree (NumPy or JAX arrays, Python scalars, and PRNG key
arrays, both raw ``uint32`` keys from ``jax.random.PRNGKey`` and typed keys from
``jax.random.key``) plus a JSON-able metadata dictionary. The tree *structure* is not pickled:
:func:`load` restores the leaves into the structure of a template (``like``), and checks that
the leaf paths, shapes and dtypes agree, so a checkpoint can never be silently loaded into the
wrong kind of state.

Several processes (``jax.distributed``): every process calls :func:`save` (leaves spread over
other processes' devices are gathered, a collective), and only process 0 writes the file
(:func:`jaxfinger.io.files.atomic_path`); every process can :func:`load` it, with any process
count (the state does not depend on the device layout).

Writes are atomic: the file is written to a temporary file in the same directory, flushed and
``fsync``-ed, then moved over the destination with ``os.replace`` (atomic on POSIX and
Windows). A crash or an exception while saving leaves the previous checkpoint intact and no
temporary file behind.

Damaged or misplaced files (truncated, empty, a flipped byte caught by the zip CRC, not a
checkpoint, a folder in the file's place, a file in the folder's place) raise
:class:`CheckpointError`, a ``ValueError`` with one line naming the file and what to do (remove
it, or write elsewhere); :func:`check_path` checks a destination before any work.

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

__all__ = ["CheckpointError", "check_path", "save", "load", "load_metadata"]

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


def check_path(path: str | os.PathLike) -> str:
    """`path` if a checkpoint can be written there: not a folder, in an existing folder.

    Call it before any work, so a misplaced checkpoint fails at once, not at the first save.

    Raises:
        CheckpointError: (a ValueError) naming the path and what to do.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise _damaged(path, "is a folder, not a checkpoint file")
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise CheckpointError(
            f"checkpoint folder {folder!r} is a file, not a folder; remove it or write "
            "elsewhere (e.g. another --out folder)"
        )
    if not os.path.isdir(folder):
        raise CheckpointError(f"checkpoint folder {folder!r} does not exist")
    return path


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
    from .processes import to_host  # gathers leaves split over several processes

    path = check_path(path)
    paths, leaves, _ = _leaf_paths(tree)
    arrays: dict[str, np.ndarray] = {}
    leaf_info = []
    for i, (name, leaf) in enumerate(zip(paths, leaves, strict=True)):
        if _is_typed_key(leaf):
            arrays[f"leaf_{i}"] = to_host(jax.random.key_data(leaf))
            leaf_info.append({"path": name, "key_impl": str(jax.random.key_impl(leaf))})
        else:
            arrays[f"leaf_{i}"] = to_host(leaf)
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


class CheckpointError(ValueError):
    """A checkpoint file that cannot be read: damaged, empty, not a checkpoint, or a folder."""


def _damaged(path: str, reason: str) -> CheckpointError:
    return CheckpointError(
        f"checkpoint {path!r} {reason}; remove it to start over (or write elsewhere, e.g. "
        "another --out folder)"
    )


def _read(path: str | os.PathLike) -> tuple[dict, dict[str, np.ndarray]]:
    """The header and every array of a checkpoint, read eagerly.

    Raises:
        CheckpointError: (one line, what to do) when `path` is a folder, empty, truncated, has a
            flipped byte (zip CRC), or is not a jaxfinger checkpoint of this format.
        FileNotFoundError: when it does not exist.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise _damaged(path, "is a folder, not a checkpoint file")
    if not os.path.exists(path):
        raise FileNotFoundError(f"checkpoint {path!r} does not exist")
    if os.path.getsize(path) == 0:
        raise _damaged(path, "is empty (an interrupted copy?)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            if not hasattr(npz, "files"):
                raise _damaged(path, "is a single .npy array, not a jaxfinger checkpoint")
            if _META_KEY not in npz.files:
                raise _damaged(path, "is not a jaxfinger checkpoint (no metadata entry)")
            arrays = {name: np.array(npz[name]) for name in npz.files}
        header = json.loads(str(arrays.pop(_META_KEY)[()]))
    except CheckpointError:
        raise
    except Exception as err:  # noqa: BLE001 - zip, zlib, npy-header and JSON errors alike
        reason = " ".join(str(err).split()) or type(err).__name__
        raise _damaged(path, f"is damaged or truncated ({type(err).__name__}: {reason})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        found = header.get("format") if isinstance(header, dict) else None
        raise _damaged(path, f"has format {found!r}, expected {FORMAT!r}")
    if not isinstance(header.get("metadata"), dict) or not isinstance(header.get("leaves"), list):
        raise _damaged(path, "has a malformed header")
    return header, arrays


def load_metadata(path: str | os.PathLike) -> dict:
    """Reads only the metadata dict of a checkpoint written by :func:`save`.

    Args:
        path: checkpoint file.

    Returns:
        The metadata dict given to :func:`save`.

    Raises:
        CheckpointError: (a ValueError) a damaged file, or a folder; the message says what to do.
    """
    return _read(path)[0]["metadata"]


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
        CheckpointError: (a ValueError) a damaged file, or a folder.
    """
    paths, like_leaves, treedef = _leaf_paths(like)
    header, arrays = _read(path)
    saved = header["leaves"]
    saved_paths = [s.get("path") if isinstance(s, dict) else None for s in saved]
    if saved_paths != paths:
        raise ValueError(
            f"checkpoint {os.fspath(path)!r} has leaves {saved_paths}, but `like` has {paths}"
        )
    out = []
    for i, (name, ref, info) in enumerate(zip(paths, like_leaves, saved, strict=True)):
        data = arrays.get(f"leaf_{i}")
        if data is None:
            raise _damaged(os.fspath(path), f"lacks the array of leaf {name}")
        if _is_typed_key(ref):
            impl_obj = jax.random.key_impl(ref)
            impl = str(impl_obj)
            if info.get("key_impl") != impl:
                raise ValueError(
                    f"leaf {name}: checkpoint holds key implementation "
                    f"{info.get('key_impl')!r}, `like` expects a typed key of {impl!r}"
                )
            ref_data = jax.random.key_data(ref)
            _check_leaf(name, data, ref_data.shape, ref_data.dtype)
            out.append(jax.random.wrap_key_data(jnp.asarray(data), impl=impl_obj))
        else:
            if info.get("key_impl") is not None:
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
