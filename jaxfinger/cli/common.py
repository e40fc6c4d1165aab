"""What every subcommand shares: the program name, the user-error type, the parser class and the
common options (`--x64`, `--no-cache`).

Compilation cache: `import jaxfinger` keeps JAX's persistent compilation cache in a per-user
folder (`jaxfinger.io.compile_cache`: `$JAXFINGER_CACHE_DIR`, else
`$XDG_CACHE_HOME/jaxfinger/jax`, else `~/.cache/jaxfinger/jax`), so a second run of the same
command loads its compiled programs instead of compiling them again. Opt out with `--no-cache`
or `JAXFINGER_NO_CACHE=1`. `cli.main(argv)` called from Python (tests, notebooks) leaves JAX's
process-wide configuration as `import jaxfinger` set it (`--no-cache` then changes nothing).

Several processes (`tune`, `sweep`): `--coordinator HOST:PORT --num-processes N --process-id I`
(or `JAXFINGER_COORDINATOR` / `JAXFINGER_NUM_PROCESSES` / `JAXFINGER_PROCESS_ID`, JAX's
`JAX_COORDINATOR_ADDRESS` / `JAX_NUM_PROCESSES` / `JAX_PROCESS_ID`, or a SLURM job step of
several tasks) start `jax.distributed` before any other JAX call (`apply_distributed_options`,
`jaxfinger.scale.distributed`). The swarm (`tune` is then always `--sharded`) or the sweep
points are split over every process's devices; process 0 writes every file and prints; the
other processes print nothing on stdout.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from typing import Any

from ..io import compile_cache

PROG = "jaxfinger"

__all__ = [
    "PROG",
    "CLIError",
    "Parser",
    "add_common_options",
    "add_distributed_options",
    "apply_common_options",
    "apply_distributed_options",
    "report",
    "require_positive",
]


class CLIError(Exception):
    """An error the user caused: reported on one line `jaxfinger: error: ...`, exit status 2."""


class Parser(argparse.ArgumentParser):
    """`ArgumentParser` whose usage errors become `CLIError` (one line, no usage dump).

    Subparsers inherit the class, so a subcommand's usage errors do too.
    """

    def error(self, message):
        raise CLIError(f"{message} (see '{self.prog} --help')")


def report(error: CLIError) -> int:
    """Print `error` as one line on stderr; return the exit status 2."""
    print(f"{PROG}: error: {' '.join(str(error).split())}", file=sys.stderr)
    return 2


def require_positive(value: float, option: str, unit: str = "") -> None:
    """Raise `CLIError` unless `value` (of the option `option`, e.g. `--t-final`) is finite > 0."""
    if not (math.isfinite(value) and value > 0):
        unit = f" {unit}" if unit else ""
        raise CLIError(f"{option} must be a finite number > 0{unit}, got {value}")


def add_common_options(parser: argparse.ArgumentParser) -> None:
    """Add the options every subcommand takes (`--x64`)."""
    parser.add_argument(
        "--x64",
        action="store_true",
        help="float64 (also: environment variable JAX_ENABLE_X64=1); the dtype is recorded "
        "in the provenance",
    )
    parser.add_argument(
        "--no-cache",
        action="store_true",
        help="do not use the persistent compilation cache (also: JAXFINGER_NO_CACHE=1; "
        "default folder ~/.cache/jaxfinger/jax, or $JAXFINGER_CACHE_DIR)",
    )


def apply_common_options(args: Any, *, entry_point: bool = True) -> None:
    """Apply the common options; call right after parsing, before any array exists.

    `--x64` switches JAX's global flag for the rest of the process. The compilation cache is
    on from `import jaxfinger` (`jaxfinger.io.compile_cache`); `--no-cache` /
    `JAXFINGER_NO_CACHE=1` turn it off at the process entry point only (`entry_point`).
    """
    if args.x64:
        import jax

        jax.config.update("jax_enable_x64", True)
    if getattr(args, "no_cache", False) or compile_cache.opted_out():
        if entry_point:
            compile_cache.disable()
    else:
        compile_cache.enable()  # already done by `import jaxfinger`: idempotent


def add_distributed_options(parser: argparse.ArgumentParser) -> None:
    """Add `--coordinator`, `--num-processes`, `--process-id`, `--heartbeat-timeout`."""
    group = parser.add_argument_group(
        "several processes (jax.distributed; also from the environment, see docs/scaling.md)"
    )
    group.add_argument(
        "--coordinator",
        default=None,
        metavar="HOST:PORT",
        help="address of process 0 (it listens there); also JAXFINGER_COORDINATOR",
    )
    group.add_argument(
        "--num-processes",
        type=int,
        default=None,
        metavar="N",
        help="processes in the run; also JAXFINGER_NUM_PROCESSES",
    )
    group.add_argument(
        "--process-id",
        type=int,
        default=None,
        metavar="I",
        help="this process, 0..N-1 (0 writes the files); also JAXFINGER_PROCESS_ID",
    )
    group.add_argument(
        "--heartbeat-timeout",
        type=float,
        default=None,
        metavar="S",
        help="s after which a silent process counts as dead and the run ends (default 30; "
        "also JAXFINGER_HEARTBEAT_TIMEOUT)",
    )


def apply_distributed_options(args: Any) -> dict | None:
    """Start `jax.distributed` when the options or the environment ask for several processes.

    Call before anything touches JAX's devices. In a multi-process run, `tune` is made
    `--sharded` (the swarm is split over every process's devices) and stdout of every process
    but 0 is discarded (its results and progress are printed once, by process 0).

    Returns:
      The process layout, or None for an ordinary single-process run.

    Raises:
      CLIError: a malformed setting or a failed start-up (one line).
    """
    if not hasattr(args, "coordinator"):
        return None  # a subcommand without multi-process support
    if (args.num_processes or 1) > 1:
        _one_host_device_per_process()
    from ..scale import distributed

    try:
        if args.heartbeat_timeout is not None:  # checked in a one-process run too
            distributed.check_timeout(args.heartbeat_timeout, "--heartbeat-timeout")
        wanted = distributed.settings(args.coordinator, args.num_processes, args.process_id)
        if wanted is None:
            return None
        layout = distributed.initialize(
            args.coordinator,
            args.num_processes,
            args.process_id,
            heartbeat_timeout=args.heartbeat_timeout,
        )
    except distributed.DistributedError as err:
        raise CLIError(_option_names(str(err))) from None
    if hasattr(args, "sharded"):
        args.sharded = True
    if not distributed.is_writer():  # for the rest of the process, C++ libraries' lines too
        sys.stdout.flush()
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    return layout


def _option_names(message: str) -> str:
    """`num-processes` and `process-id` in a message spelled as the options (once: a message
    that already says `--num-processes` stays so)."""
    return re.sub(r"(?<![-\w])(num-processes|process-id)\b", r"--\1", message)


def _one_host_device_per_process() -> None:
    """Several processes asked for on the command line: one host device each.

    `import jaxfinger` gives a process one host device per core unless a multi-process
    launcher's environment says otherwise; options on the command line come too late for it,
    but still before JAX's CPU backend starts (several local devices per process would bring
    XLA:CPU's in-process collectives back into the program; `jaxfinger/scale/sharding.py`).
    """
    from .. import runtime

    runtime.set_host_devices(1)
