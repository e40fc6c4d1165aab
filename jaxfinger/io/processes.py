"""The process layout of a run and reading arrays that several processes hold.

Here in `io` (which imports nothing above it) because provenance records, manifests and
checkpoints need it; `jaxfinger.scale.distributed` (which sets up the run, above `io`) records
its settings here and re-exports both functions. In an ordinary run: one process.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

__all__ = ["layout", "to_host"]

#: The settings of the multi-process run: written by `jaxfinger.scale.distributed.initialize`
#: (``"settings"``, ``"heartbeat_timeout_s"``), read by :func:`layout`.
_STATE: dict[str, Any] = {}


def layout() -> dict:
    """The process layout, for provenance records and manifests (JSON-able).

    Returns:
      ``{"num_processes", "process_id", "local_device_count", "global_device_count",
      "coordinator", "heartbeat_timeout_s"}`` (the last two None in an ordinary run).
    """
    wanted = _STATE.get("settings") or {}
    return {
        "num_processes": jax.process_count(),
        "process_id": jax.process_index(),
        "local_device_count": jax.local_device_count(),
        "global_device_count": jax.device_count(),
        "coordinator": wanted.get("coordinator"),
        "heartbeat_timeout_s": _STATE.get("heartbeat_timeout_s"),
    }


def to_host(x: Any) -> np.ndarray:
    """A NumPy copy of `x` on every process, also when it is spread over other processes.

    Fully replicated arrays are read from this process's copy; an array split over several
    processes' devices is gathered with ``multihost_utils.process_allgather`` (a collective:
    every process must call it). Anything else is ``np.asarray(x)``.
    """
    if isinstance(x, jax.Array) and not x.is_fully_addressable:
        if x.is_fully_replicated:
            return np.asarray(x.addressable_data(0))
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(x, tiled=True))
    return np.asarray(x)
