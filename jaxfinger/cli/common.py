"""What every subcommand shares: the program name, the user-error type, the parser class and the
common options (`--x64`)."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

PROG = "jaxfinger"

__all__ = [
    "PROG",
    "CLIError",
    "Parser",
    "add_common_options",
    "apply_common_options",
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


def apply_common_options(args: Any) -> None:
    """Apply the common options; call right after parsing, before any array exists.

    `--x64` switches JAX's global flag for the rest of the process.
    """
    if args.x64:
        import jax

        jax.config.update("jax_enable_x64", True)
