"""A sweep's folder: its spec (fingerprint), its manifest, and the chunk files it resumes from.

    out/spec.json             {"fingerprint": ..., "spec": ...}: another sweep refuses to resume
    out/manifest.json         {"command": "sweep", ...}: `tune` / `reproduce` refuse the folder
    out/chunks/chunk_NNNNNN.npz   one finished chunk: its columns, the sweep's fingerprint and a
                              digest of the rows it holds (`sweep_checks.rows_digest`)
    out/sweep.csv, sweep.npz  the table (written last)

A damaged chunk (truncated, empty, a flipped byte) is computed again; a chunk of this sweep
that holds other rows than its name says (copied over another) is refused, one line.
"""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

from ..io import files, manifest, provenance
from . import sweep_checks

__all__ = ["finish_out", "fingerprint", "load_chunk", "points_hash", "prepare_out"]


def points_hash(pts: dict) -> str:
    digest = hashlib.sha256()
    for name, column in sorted(pts.items()):
        column = np.asarray(column)
        digest.update(name.encode())
        digest.update(column.tobytes() if column.dtype != object else repr(list(column)).encode())
    return digest.hexdigest()


def fingerprint(spec: dict) -> str:
    text = json.dumps(provenance.to_jsonable(spec), sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def prepare_out(out, fingerprint: str, spec: dict, resume: bool) -> str:
    """Check `out` (see `sweep_checks.check_folder`), write its spec and a partial manifest;
    returns the chunk folder."""
    out = files.check_writable_dir(out)
    chunks = os.path.join(out, "chunks")
    spec_path = os.path.join(out, "spec.json")
    has_spec = os.path.exists(spec_path)
    sweep_checks.check_folder(out, has_spec)
    if has_spec:
        old = sweep_checks.read_spec(spec_path)["fingerprint"]
        if old != fingerprint:
            raise ValueError(
                f"out={out} holds another sweep (fingerprint {old}, this one {fingerprint}): "
                "choose another folder or remove it"
            )
        done = os.path.isdir(chunks) and any(f.endswith(".npz") for f in os.listdir(chunks))
        if done and not resume:
            raise ValueError(
                f"out={out} holds finished chunks of this sweep: pass resume=True (--resume) "
                "to continue it, or choose another folder"
            )
    else:
        provenance.atomic_write_json(spec_path, {"fingerprint": fingerprint, "spec": spec})
    os.makedirs(chunks, exist_ok=True)
    if manifest.read(out) is None:
        manifest.finish(out, "sweep", ["spec.json"], status="partial")
    return chunks


def finish_out(out) -> None:
    """Mark the folder's manifest complete, listing the sweep's files."""
    manifest.finish(out, "sweep", ["spec.json", *sweep_checks.OUTPUTS])


def load_chunk(path: str, fingerprint: str, digest: str, n_rows: int):
    """The columns of a finished chunk, or None to compute it again (damaged, or of another
    sweep); ValueError when it is this sweep's but holds other rows (a copied file)."""
    try:
        with np.load(path) as data:
            if "fingerprint" not in data.files or str(data["fingerprint"]) != fingerprint:
                return None
            if "rows" not in data.files:
                return None  # written before chunks carried their rows: computed again
            stored = str(data["rows"])
            columns = {k: data[k] for k in data.files if k not in ("fingerprint", "rows")}
    except Exception:  # noqa: BLE001 - any damage (zip, zlib, pickle, EOF): computed again
        return None
    if stored != digest:
        raise ValueError(
            f"{path} holds other rows than its name says (copied over another chunk?): "
            "remove it to compute it again"
        )
    if any(np.shape(v)[:1] != (n_rows,) for v in columns.values()):
        return None
    return columns
