"""The `jaxfinger` command line (also `python -m jaxfinger`).

    jaxfinger simulate --list
    jaxfinger simulate --controller ndo_nftsm --scenario gaussian_noise --out run.npz --plot run.png
    jaxfinger reproduce --out results/ [--quick] [--plant finger] [--seed 0] [--seeds 10]
    jaxfinger tune --controller ndo_nftsm [--robust] [--particles 20] [--iterations 30] [--out DIR]

One module per subcommand (`simulate`, `reproduce`, `tune`), each with `add_parser(subparsers)`
(setting `func`) and `run(args) -> int`; `common` holds what they share. `main` parses, applies
the common options, then calls `args.func(args)`.

Errors: every error a user can cause (bad name, malformed `--gains` JSON, unknown gain, gain out
of range, bad number, unwritable path, usage error) is a `CLIError`, printed as one line
`jaxfinger: error: ...` on stderr with exit status 2, never a traceback. Ctrl-C exits 130
(`tune` checkpoints first).

Precision: `--x64` (every subcommand; or the environment variable `JAX_ENABLE_X64=1`) runs in
float64; the dtype is recorded in every provenance record. It switches JAX's global flag for
the rest of the process, so it is applied right after parsing, before any array exists.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from . import reproduce, simulate, tune
from .common import PROG, CLIError, Parser, add_common_options, apply_common_options, report

__all__ = ["PROG", "CLIError", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The `jaxfinger` parser with every subcommand."""
    from .. import __version__

    parser = Parser(
        prog=PROG,
        description="Simulate, reproduce and tune controllers of tendon-driven robot fingers.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in (simulate, reproduce, tune):
        add_common_options(command.add_parser(subparsers))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (`jaxfinger = "jaxfinger.cli:main"`): returns the exit status.

    Args:
      argv: arguments without the program name (default `sys.argv[1:]`).
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        args.argv = None if argv is None else list(argv)
        apply_common_options(args)
        return int(args.func(args) or 0)
    except CLIError as err:
        return report(err)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
