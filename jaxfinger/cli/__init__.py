"""The `jaxfinger` command line (also `python -m jaxfinger`).

    jaxfinger simulate --list
    jaxfinger simulate --controller ndo_nftsm --scenario gaussian_noise --out run.npz --plot run.png
    jaxfinger reproduce --out results/ [--quick] [--plant finger] [--seed 0] [--seeds 10]
    jaxfinger tune --controller ndo_nftsm [--robust] [--particles 20] [--iterations 30] [--out DIR]
    jaxfinger identify --plant finger3 --data run.csv --free tendon_stiffness,tendon_damping
    jaxfinger export --plant finger3 --mjcf finger3.xml
    jaxfinger analyse --controller ndo_pid --at 0.3 [--gains FILE] [--out margins.json]

One module per subcommand (`simulate`, `reproduce`, `tune`, `sweep`, `identify`), each with
`add_parser(subparsers)` (setting `func`) and `run(args) -> int`; `common` holds what they
share. `main` parses, applies the common options, then calls `args.func(args)`.

Errors: every error a user can cause (bad name, malformed `--gains` JSON, unknown gain, gain out
of range, bad number, unwritable path, usage error) is a `CLIError`, printed as one line
`jaxfinger: error: ...` on stderr with exit status 2, never a traceback. Ctrl-C exits 130,
SIGTERM 143 (`tune` checkpoints first in both cases).

Precision: `--x64` (every subcommand; or the environment variable `JAX_ENABLE_X64=1`) runs in
float64; the dtype is recorded in every provenance record. It switches JAX's global flag for
the rest of the process, so it is applied right after parsing, before any array exists.

Several processes (`tune`, `sweep`; `--coordinator HOST:PORT --num-processes N --process-id I`
or the environment, see `common.apply_distributed_options` and docs/scaling.md):
`jax.distributed` is started right after parsing, before dispatch; process 0 writes the files
and prints. A run that loses one of its processes (killed, hung past `--heartbeat-timeout`)
ends every surviving process with one line and exit status 3; `--resume` then continues from
process 0's last checkpoint, with any process count.
"""

from __future__ import annotations

import argparse
import gc
import os
import signal
import sys
import threading
from collections.abc import Sequence

from .._process import exit_now
from .common import (
    PROG,
    CLIError,
    Parser,
    add_common_options,
    add_distributed_options,
    apply_common_options,
    apply_distributed_options,
    report,
)

__all__ = ["PROG", "CLIError", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The `jaxfinger` parser with every subcommand."""
    # Imported here, not at the top: `main` has its signal handlers in place by now, so a
    # Ctrl-C during these imports (numpy, about 0.2 s) is one line and 130, not a traceback.
    from .. import __version__
    from . import analyse, export, identify, reproduce, simulate, sweep, tune

    parser = Parser(
        prog=PROG,
        description="Simulate, reproduce and tune controllers of tendon-driven robot fingers.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in (simulate, reproduce, tune, sweep, identify, export, analyse):
        sub = command.add_parser(subparsers)
        add_common_options(sub)
        if command in (tune, sweep):
            add_distributed_options(sub)
    return parser


_IMPORT_MACHINERY = ("<frozen importlib._bootstrap>", "<frozen importlib._bootstrap_external>")


def _must_defer(frame) -> bool:
    """True when a KeyboardInterrupt raised at `frame` would do harm: inside a `gc.callbacks`
    function (e.g. JAX's `_xla_gc_callback`; Python prints and ignores the exception), or inside
    an import (a C extension's module initialisation, e.g. jaxlib's, aborts the process when
    Python code it calls raises; seen as SIGABRT 0.4 s into `jaxfinger simulate`). Only the
    frames below `main` count: whoever called `main` may itself be inside an import."""
    codes = {getattr(cb, "__code__", None) for cb in gc.callbacks}
    while frame is not None and frame.f_code is not main.__code__:
        if frame.f_code in codes or frame.f_code.co_filename in _IMPORT_MACHINERY:
            return True
        frame = frame.f_back
    return False


class _Signals:
    """SIGINT and SIGTERM raise KeyboardInterrupt (so runs checkpoint and exit cleanly), and are
    remembered: an interrupt that a library swallowed still ends the command with 128 + signal
    number. A signal that lands inside a garbage-collection callback or an import
    (`_must_defer`) is delivered again 10 ms later, until it lands outside them."""

    def __init__(self):
        self.received: int | None = None
        self._previous: dict = {}

    def _handle(self, signum, frame):
        self.received = signum
        if _must_defer(frame):
            threading.Timer(0.01, os.kill, (os.getpid(), signum)).start()
            return
        raise KeyboardInterrupt

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                if signal.getsignal(sig) is signal.SIG_IGN:
                    continue  # ignored by whoever started us (e.g. `nohup`, a background job)
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        return False

    def status(self) -> int:
        return 128 + (self.received or signal.SIGINT)


def _end_if_peer_failure(err: BaseException) -> None:
    """In a multi-process run, end at once (one line, exit status 3) when `err` says another
    process died; JAX's own exit would wait for the dead process and then abort."""
    from ..scale import distributed

    if distributed.is_peer_failure(err):
        print(f"{PROG}: error: {distributed.peer_failure_message(err)}", file=sys.stderr)
        distributed.abandon(distributed.EXIT_PEER_FAILURE)


def _interrupted(signals: _Signals, entry_point: bool) -> int:
    """The exit status of an interrupted command; from the `jaxfinger` entry point, leave at once.

    An XLA computation dispatched before the signal may still be running on XLA's threads (it
    cannot be cancelled). Interpreter finalisation under it can crash the process (SIGSEGV seen on
    a loaded machine), and a JAX timer thread started just before the signal would hold the exit
    for a minute; so the entry point flushes its streams and ends without finalisation. Every
    file was written or removed before this point (atomic writers, checkpoints).
    """
    status = signals.status()
    if entry_point:  # `exit_now` was imported with this module: the signal may cut an import
        exit_now(status)
    return status


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (`jaxfinger = "jaxfinger.cli:main"`): returns the exit status.

    Ctrl-C (SIGINT) and SIGTERM at any moment, the lazy imports of a subcommand included, end
    the run with one line on stderr and exit status 130 (SIGTERM: 143); `tune` checkpoints
    first, so `--resume` continues.

    Args:
      argv: arguments without the program name (default `sys.argv[1:]`). `None` means the
        `jaxfinger` entry point: an interrupted run then ends the process itself (`os._exit`,
        see `_interrupted`); with a list, `main` returns the status to its caller.
    """
    with _Signals() as signals:
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            args.argv = None if argv is None else list(argv)
            distributed = apply_distributed_options(args) is not None
            apply_common_options(args, entry_point=argv is None)
            try:
                rc = int(args.func(args) or 0)
            except Exception as err:  # noqa: BLE001 - only a lost process is handled here
                if distributed:
                    _end_if_peer_failure(err)
                raise
            if rc == 130:  # the subcommand handled the interrupt and said so
                return _interrupted(signals, entry_point=argv is None)
            if signals.received is not None:  # swallowed by a library: still an interrupt
                raise KeyboardInterrupt
            return rc
        except CLIError as err:
            return report(err)
        except KeyboardInterrupt:
            name = "terminated" if signals.received == signal.SIGTERM else "interrupted"
            print(f"{PROG}: {name}", file=sys.stderr)
            return _interrupted(signals, entry_point=argv is None)
