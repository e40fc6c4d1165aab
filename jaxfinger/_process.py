"""Ending the process at once: flush stdout and stderr, then `os._exit`, skipping finalisation.

For the two moments when Python's normal exit does harm: after a peer of a multi-process run
died (JAX's shutdown would wait for it, then abort with a page of C++ logs), and after Ctrl-C or
SIGTERM while an XLA computation is still running on XLA's threads (finalisation under it can
crash the process). Nothing here imports anything beyond `os` and `sys`, so it can run after a
signal has cut an import short.
"""

from __future__ import annotations

import os
import sys


def exit_now(status: int) -> None:
    """Flush stdout and stderr and end the process with `status`, without finalisation."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(status)
