"""Several processes, one computation: setting up JAX's multi-process runtime for jaxfinger.

JAX's own engine does the work (``jax.distributed``: a coordinator on process 0, one global
device list, collectives between processes; gloo on CPU); jaxfinger builds no scheduler. After
:func:`initialize`, ``jax.devices()`` lists every process's devices, so
:func:`jaxfinger.scale.sharding.particle_mesh` (PSO's ``sharded=True``) and the sweep's
evaluator split the swarm / the sweep points over all processes with no other change. Every
process runs the same program with the same PRNG key: the PSO update is computed identically,
replicated, on every process, and only the fitness evaluations are split, so the result is bit
for bit the one of a single process.

Where the settings come from (first match wins):

1. explicit arguments (the command line's ``--coordinator HOST:PORT --num-processes N
   --process-id I``);
2. ``JAXFINGER_COORDINATOR``, ``JAXFINGER_NUM_PROCESSES``, ``JAXFINGER_PROCESS_ID``;
3. ``JAX_COORDINATOR_ADDRESS`` (read by JAX itself) with ``JAX_NUM_PROCESSES`` and
   ``JAX_PROCESS_ID``, or alone, JAX's cluster detection (SLURM, Open MPI) supplying the rest;
4. a SLURM job step with ``SLURM_NTASKS > 1`` (JAX's cluster detection fills in everything).

Nothing of the above: one ordinary process (nothing is initialised).

Failure behaviour: every process sends heartbeats to the coordinator; a process that stops
(killed, hung, its machine gone) is declared dead after ``heartbeat_timeout`` seconds
(default 30, ``JAXFINGER_HEARTBEAT_TIMEOUT``) and JAX's coordination service then ends every
other process (its own message, SIGABRT). A killed process is usually noticed at once: the next
collective fails ("Gloo ... Connection reset by peer"), which the command line turns into one
line and exit status 3 (:func:`is_peer_failure`, :func:`abandon`).

Files: only process 0 writes (``jaxfinger.io.files.is_writer``, used by every atomic writer), so
outputs, checkpoints and manifests are written once; progress is printed once.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping
from typing import Any

import jax
import numpy as np

from .._process import exit_now
from ..io import files
from ..io.processes import _STATE, layout, to_host
from .sharding import shard_evaluate_across_processes

__all__ = [
    "DEFAULT_HEARTBEAT_TIMEOUT_S",
    "DEFAULT_INITIALIZATION_TIMEOUT_S",
    "DistributedError",
    "EXIT_PEER_FAILURE",
    "abandon",
    "check_timeout",
    "barrier",
    "global_array",
    "initialize",
    "is_peer_failure",
    "is_writer",
    "layout",
    "process_count",
    "process_index",
    "settings",
    "shard_evaluate_across_processes",
    "to_host",
]

#: Seconds without a heartbeat after which a process counts as dead (JAX's default is 100).
DEFAULT_HEARTBEAT_TIMEOUT_S = 30
#: Seconds every process waits for all the others to connect at start-up.
DEFAULT_INITIALIZATION_TIMEOUT_S = 120
#: Seconds process 0 waits for the others at the end of the run.
DEFAULT_SHUTDOWN_TIMEOUT_S = 30
#: Exit status of a command whose run lost one of its processes.
EXIT_PEER_FAILURE = 3

_ENV = {
    "coordinator": ("JAXFINGER_COORDINATOR", "JAX_COORDINATOR_ADDRESS"),
    "num_processes": ("JAXFINGER_NUM_PROCESSES", "JAX_NUM_PROCESSES"),
    "process_id": ("JAXFINGER_PROCESS_ID", "JAX_PROCESS_ID"),
}


class DistributedError(ValueError):
    """A bad multi-process setting or a failed start-up; one line naming what to fix."""


def _env_int(names: tuple[str, ...], what: str) -> int | None:
    for name in names:
        text = os.environ.get(name, "").strip()
        if text:
            try:
                return int(text)
            except ValueError:
                raise DistributedError(
                    f"{name} must be an integer ({what}), got {text!r}"
                ) from None
    return None


def _env_str(names: tuple[str, ...]) -> str | None:
    for name in names:
        text = os.environ.get(name, "").strip()
        if text:
            return text
    return None


def _timeout(value: float | None, env: str, default: int, what: str) -> int:
    if value is None:
        text = os.environ.get(env, "").strip()
        if not text:
            return default
        try:
            value = float(text)
        except ValueError:
            raise DistributedError(f"{env} must be a number of seconds, got {text!r}") from None
    if not (np.isfinite(value) and 1 <= value <= 86400):
        raise DistributedError(f"{what} must be in [1, 86400] s, got {value}")
    return int(round(value))


def check_timeout(value: float, what: str = "heartbeat timeout") -> int:
    """`value` (s) as an int if in [1, 86400]; DistributedError naming `what` otherwise."""
    return _timeout(value, "", DEFAULT_HEARTBEAT_TIMEOUT_S, what)


def _check_coordinator(address: str) -> str:
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise DistributedError(
            f"coordinator must be HOST:PORT with a port in [1, 65535], got {address!r}"
        )
    return address


def _check_resolvable(address: str) -> None:
    """One line when the coordinator's host name does not resolve (JAX would abort instead)."""
    host = address.rpartition(":")[0].strip("[]")  # "[::1]:1234" -> "::1"
    try:
        socket.getaddrinfo(host, None)
    except (socket.gaierror, UnicodeError) as err:
        reason = getattr(err, "strerror", None) or str(err)
        raise DistributedError(
            f"coordinator host {host!r} cannot be resolved ({reason}); give a host name or IP "
            "address of process 0 that every process can reach"
        ) from None


def _check_process_id(process_id: int, num_processes: int) -> None:
    if not 0 <= process_id < num_processes:
        raise DistributedError(
            f"process-id must be in [0, {num_processes - 1}] (num-processes {num_processes}), "
            f"got {process_id}"
        )


def settings(
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
) -> dict | None:
    """The multi-process settings from the arguments, else the environment (see the module).

    Returns:
      ``{"coordinator", "num_processes", "process_id", "source"}`` (values may be None when
      JAX's SLURM detection fills them in), or None for an ordinary single-process run
      (nothing asked for, or one process).

    Raises:
      DistributedError: a malformed or inconsistent setting, one line.
    """
    source = "arguments"
    if coordinator is None and num_processes is None and process_id is None:
        coordinator = _env_str(_ENV["coordinator"])
        num_processes = _env_int(_ENV["num_processes"], "the process count")
        process_id = _env_int(_ENV["process_id"], "this process's index")
        source = "environment"
        if coordinator is None and num_processes is None and process_id is None:
            ntasks = os.environ.get("SLURM_NTASKS", "").strip()
            if os.environ.get("SLURM_JOB_ID") and ntasks.isdigit() and int(ntasks) > 1:
                return {
                    "coordinator": None,
                    "num_processes": None,
                    "process_id": None,
                    "source": "slurm",
                }
            return None
        if num_processes is None and process_id is None and coordinator is not None:
            # JAX_COORDINATOR_ADDRESS alone: JAX's cluster detection (SLURM, Open MPI, ...)
            # supplies the rest, or initialize says what is missing.
            return {
                "coordinator": _check_coordinator(coordinator),
                "num_processes": None,
                "process_id": None,
                "source": "cluster",
            }
    if num_processes is not None and num_processes < 1:
        raise DistributedError(f"num-processes must be >= 1, got {num_processes}")
    if num_processes == 1 and process_id in (None, 0):
        return None  # one process: an ordinary run
    if num_processes is not None and process_id is not None:
        _check_process_id(process_id, num_processes)  # before "missing: ...", which misleads
    missing = [
        name
        for name, value in (
            ("coordinator (HOST:PORT)", coordinator),
            ("num-processes", num_processes),
            ("process-id", process_id),
        )
        if value is None
    ]
    if missing:
        raise DistributedError(
            f"a multi-process run needs all of --coordinator, --num-processes and --process-id "
            f"(or JAXFINGER_COORDINATOR / _NUM_PROCESSES / _PROCESS_ID); missing: "
            f"{', '.join(missing)}"
        )
    _check_process_id(process_id, num_processes)
    return {
        "coordinator": _check_coordinator(coordinator),
        "num_processes": int(num_processes),
        "process_id": int(process_id),
        "source": source,
    }


def initialize(
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    *,
    heartbeat_timeout: float | None = None,
    initialization_timeout: float | None = None,
    shutdown_timeout: float | None = None,
) -> dict:
    """Join (or start, on process 0) a multi-process run; call before any JAX computation.

    Settings: the arguments, else the environment (see the module docstring); none at all is
    an ordinary single-process run and initialises nothing. On CPU the collectives between
    processes use gloo (``jax_cpu_collectives_implementation="gloo"``). Calling it again
    with the same settings is a no-op.

    Args:
      coordinator: ``"HOST:PORT"`` of process 0 (it listens there).
      num_processes: number of processes, >= 1.
      process_id: this process's index in ``[0, num_processes)``; process 0 writes the files.
      heartbeat_timeout: s without a heartbeat before a process counts as dead and the others
        are ended (default 30, ``JAXFINGER_HEARTBEAT_TIMEOUT``).
      initialization_timeout: s to wait for every process to connect (default 120,
        ``JAXFINGER_INIT_TIMEOUT``); when one never comes, JAX ends this process itself
        (SIGABRT, its own message), which no Python code can catch.
      shutdown_timeout: s process 0 waits for the others at exit (default 30).

    Returns:
      :func:`layout` of the run.

    Raises:
      DistributedError: bad settings, JAX already used in this process, or another start-up
        failure that JAX reports as an exception (one line each).
    """
    wanted = settings(coordinator, num_processes, process_id)
    if _STATE.get("settings") is not None:
        if wanted is not None and wanted != _STATE["settings"]:
            raise DistributedError(
                f"jax.distributed is already initialised with {_STATE['settings']}; "
                f"cannot re-initialise with {wanted}"
            )
        return layout()
    if wanted is None:
        return layout()
    heartbeat = _timeout(
        heartbeat_timeout,
        "JAXFINGER_HEARTBEAT_TIMEOUT",
        DEFAULT_HEARTBEAT_TIMEOUT_S,
        "heartbeat timeout",
    )
    init_timeout = _timeout(
        initialization_timeout,
        "JAXFINGER_INIT_TIMEOUT",
        DEFAULT_INITIALIZATION_TIMEOUT_S,
        "initialization timeout",
    )
    shutdown = _timeout(
        shutdown_timeout,
        "JAXFINGER_SHUTDOWN_TIMEOUT",
        DEFAULT_SHUTDOWN_TIMEOUT_S,
        "shutdown timeout",
    )
    if jax.distributed.is_initialized():
        raise DistributedError(
            "jax.distributed was initialised outside jaxfinger; do not pass jaxfinger's "
            "multi-process settings as well"
        )
    # On CPU the cross-process collectives need an implementation; gloo ships with jaxlib.
    # Only the CPU backend reads this flag, so it is harmless on GPU and TPU.
    if jax.config.jax_cpu_collectives_implementation in (None, "", "none"):
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    kwargs = dict(
        coordinator_address=wanted["coordinator"],
        num_processes=wanted["num_processes"],
        process_id=wanted["process_id"],
        initialization_timeout=init_timeout,
        heartbeat_timeout_seconds=heartbeat,
        shutdown_timeout_seconds=shutdown,
    )
    if wanted["source"] == "slurm":
        kwargs["cluster_detection_method"] = "slurm"
    if wanted["coordinator"]:
        _check_resolvable(wanted["coordinator"])
    try:
        jax.distributed.initialize(**kwargs)
    except RuntimeError as err:
        text = " ".join(str(err).split())
        if "must be called before" in text:
            raise DistributedError(
                "the multi-process run must be set up before any JAX computation in this "
                "process (jax.devices(), an array, a jit call): call "
                "jaxfinger.distributed.initialize() first"
            ) from None
        raise DistributedError(_start_failure(wanted, init_timeout, text)) from None
    except Exception as err:  # noqa: BLE001 - XLA's connection errors have no common type
        raise DistributedError(
            _start_failure(wanted, init_timeout, " ".join(str(err).split()))
        ) from None
    _STATE["settings"] = wanted
    _STATE["heartbeat_timeout_s"] = heartbeat
    return layout()


def _start_failure(wanted: Mapping, timeout: int, text: str) -> str:
    where = wanted["coordinator"] or "the SLURM job's first node"
    who = (
        "this process"
        if wanted["process_id"] is None
        else f"process {wanted['process_id']} of {wanted['num_processes']}"
    )
    return (
        f"could not start the multi-process run ({who}, coordinator {where}, waited up to "
        f"{timeout} s for every process to connect): {text[:300]}"
    )


def process_index() -> int:
    """This process's index (0 in an ordinary run)."""
    return jax.process_index()


def process_count() -> int:
    """The number of processes of the run (1 in an ordinary run)."""
    return jax.process_count()


def is_writer() -> bool:
    """True on the process that writes files and prints progress (process 0)."""
    return files.is_writer()


def barrier(name: str) -> None:
    """Wait for every process at `barrier(name)` (no-op in an ordinary run)."""
    files.barrier(name)


def global_array(host: Any, sharding: jax.sharding.Sharding) -> Any:
    """A global array (a pytree of them) from host data that every process holds in full.

    Args:
      host: NumPy arrays (or a pytree), the same on every process (e.g. sweep points).
      sharding: where the result lives, e.g. ``NamedSharding(mesh, PartitionSpec("particles"))``
        on a mesh over all processes' devices; each process places only its own shards.

    Returns:
      ``jax.make_array_from_process_local_data(sharding, x, x.shape)`` for each leaf.
    """
    return jax.tree.map(
        lambda x: jax.make_array_from_process_local_data(sharding, np.asarray(x), np.shape(x)),
        host,
    )


_PEER_FAILURE_MARKERS = (
    "gloo",
    "connection reset by peer",
    "connection refused",
    "coordination service",
    "heartbeat",
    "barrier failed",
    "task is set to error",
    "unavailable:",
    "broken pipe",
)


def is_peer_failure(error: BaseException) -> bool:
    """True when `error` says another process of the run died or is unreachable.

    Only meaningful in a multi-process run (always False otherwise).
    """
    if not files.in_distributed_run() or jax.process_count() == 1:
        return False
    text = str(error).lower()
    return any(marker in text for marker in _PEER_FAILURE_MARKERS)


def peer_failure_message(error: BaseException) -> str:
    """One line for a run that lost a process: what happened and what to do."""
    text = " ".join(str(error).split())
    return (
        f"process {jax.process_index()} of {jax.process_count()}: the multi-process run lost "
        f"another process ({text[:200]}); checkpoints written by process 0 are kept: restart "
        "every process with --resume (any process count) to continue"
    )


def abandon(status: int = EXIT_PEER_FAILURE) -> None:
    """End this process at once with `status`, skipping JAX's exit barrier.

    After a peer died, JAX's normal shutdown would wait for it (``shutdown_timeout``) and then
    abort with a page of C++ logs; flush and leave instead.
    """
    exit_now(status)
