"""The `jaxfinger` command line."""

from .main import PROG, CLIError, build_parser, load_gains, main

__all__ = ["PROG", "CLIError", "build_parser", "load_gains", "main"]
