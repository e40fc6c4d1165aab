"""Provenance records for everything the command line writes, as strict JSON.

A provenance record is a plain, JSON-safe dict: every parameter a result depends on (plant,
gains, scenario with its PRNG key, time stepping, dtype), the seeds, the software versions
(jaxfinger, JAX, jaxlib, NumPy, Python), the machine (platform, CPU architecture, JAX backend
and device kind, the process layout of a `jax.distributed` run) and wall times, so that a
result can be replayed by another simulator (DESIGN.md sec. 2: "every file the CLI writes
carries its provenance").

JSON has no `inf`/`nan`, and `json.dumps` would silently write the non-standard tokens
`Infinity`/`NaN` that strict parsers reject. `to_jsonable` therefore encodes non-finite floats
as the *strings* `"Infinity"`, `"-Infinity"` and `"NaN"` (the tokens JavaScript and Python
print), and `from_json_number` / `as_array` decode them. Arrays become nested lists, NamedTuples
become dicts of their fields.

`atomic_write_json` writes a record atomically (`jaxfinger.io.files`).
"""

from __future__ import annotations

import datetime
import json
import math
import os
import platform
import subprocess
import sys
from collections.abc import Mapping
from typing import Any

import numpy as np

from . import files

__all__ = [
    "as_array",
    "atomic_write_json",
    "atomic_write_json",
    "collect",
    "dumps",
    "environment",
    "from_json_number",
    "to_jsonable",
]

_NONFINITE = {"Infinity": math.inf, "-Infinity": -math.inf, "NaN": math.nan}


# --- JSON-safe encoding ------------------------------------------------------------------------


def _float(x: float) -> float | str:
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "Infinity" if x > 0 else "-Infinity"
    return x


def to_jsonable(obj: Any) -> Any:
    """A JSON-safe copy of `obj` (dicts, lists, str, int, finite float, bool, None).

    NamedTuples become dicts of their fields, objects with an `as_dict()` (`SimConfig`,
    `Objective`) its dict, NumPy/JAX arrays nested lists, NumPy scalars
    Python numbers, non-finite floats the strings `"Infinity"`, `"-Infinity"`, `"NaN"`; tuples
    and sets become lists; other objects their `str`.

    Args:
      obj: any (nested) Python/NumPy/JAX value.

    Returns:
      A value `json.dumps(..., allow_nan=False)` accepts.
    """
    if obj is None or isinstance(obj, bool | str):
        return obj
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return _float(float(obj))
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, tuple) and hasattr(obj, "_asdict"):  # NamedTuple
        return {k: to_jsonable(v) for k, v in obj._asdict().items()}
    if hasattr(obj, "as_dict") and not isinstance(obj, type):  # SimConfig, Objective, ...
        return to_jsonable(obj.as_dict())
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [to_jsonable(v) for v in obj]
    if hasattr(obj, "__array__") or isinstance(obj, np.ndarray):
        arr = np.asarray(obj)
        if arr.dtype.kind in "fc":
            arr = arr.astype(float)
        return to_jsonable(arr.tolist()) if arr.ndim else to_jsonable(arr.item())
    return str(obj)


def dumps(obj: Any, *, indent: int | None = 2) -> str:
    """Strict JSON text of `to_jsonable(obj)` (never the non-standard `NaN`/`Infinity`)."""
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False, sort_keys=False)


def from_json_number(value: Any) -> Any:
    """Decode one value written by `to_jsonable`: `"Infinity"` -> `inf`, etc.; lists recurse."""
    if isinstance(value, str) and value in _NONFINITE:
        return _NONFINITE[value]
    if isinstance(value, list):
        return [from_json_number(v) for v in value]
    return value


def as_array(value: Any, dtype=float) -> np.ndarray:
    """A NumPy array from a JSON value written by `to_jsonable` (non-finite strings decoded)."""
    return np.asarray(from_json_number(value), dtype=dtype)


# --- environment -------------------------------------------------------------------------------


def _git_revision() -> dict[str, Any] | None:
    """Commit and dirty flag of the source checkout, when it is a git work tree."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5
        )
        if rev.returncode != 0:
            return None
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=5,
        )
        return {"commit": rev.stdout.strip(), "dirty": bool(status.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return None


def environment() -> dict[str, Any]:
    """Software versions, machine and JAX device of this process (JSON-safe)."""
    import jax
    import jaxlib

    from .. import __version__, runtime
    from .processes import layout

    devices = jax.devices()
    return {
        "jaxfinger": __version__,
        "git": _git_revision(),
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "numpy": np.__version__,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or None,
        "cpu_count": os.cpu_count(),
        "jax_backend": jax.default_backend(),
        "device_kind": devices[0].device_kind if devices else None,
        "device_count": len(devices),
        "jax_enable_x64": bool(jax.config.jax_enable_x64),
        "processes": layout(),
        "xla_defaults": runtime.status(),
    }


def collect(
    parameters: Mapping[str, Any],
    *,
    seeds: Any = None,
    wall_times: Mapping[str, float] | None = None,
    command: list[str] | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """A complete provenance record (JSON-safe dict).

    Args:
      parameters: everything the result depends on (plant, gains, scenario, time stepping,
        dtype, ...); converted with `to_jsonable`.
      seeds: the PRNG seeds used (any JSON-able value).
      wall_times: named wall-clock durations, s.
      command: the command line (default: `sys.argv`).
      **extra: further top-level entries.

    Returns:
      `{"created": ISO time (UTC), "command", "parameters", "seeds", "wall_times_s",
      "environment", ...extra}`.
    """
    record = {
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": list(sys.argv) if command is None else list(command),
        "parameters": to_jsonable(parameters),
        "seeds": to_jsonable(seeds),
        "wall_times_s": to_jsonable(dict(wall_times or {})),
        "environment": environment(),
    }
    record.update(to_jsonable(extra))
    return record


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write `obj` as strict JSON (see `dumps`) to `path` atomically."""
    files.atomic_write_text(path, dumps(obj) + "\n")
