"""A small, dependency-free progress reporter for iterative optimisers.

On a terminal one status line is rewritten in place (carriage return); in Jupyter (which
renders carriage returns) likewise; anywhere else (log files, CI, pipes) each update is a plain
line, so logs stay readable. Output goes to ``sys.stderr`` by default so that a program's
stdout (e.g. JSON results) stays clean. In a run of several processes (``jax.distributed``)
only the writer, process 0, prints (``jaxfinger.io.files.is_writer``).

Example:
    >>> bar = Progress(total=30)
    >>> for i in range(30):
    ...     bar.update(i + 1, best=..., mean=...)
    >>> bar.close()
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO

from . import files

__all__ = ["Progress", "format_duration", "in_jupyter", "on_terminal", "phase"]


def format_duration(seconds: float) -> str:
    """Formats seconds as ``H:MM:SS`` (or ``M:SS`` under an hour); ``?`` if unknown."""
    if seconds is None or not math.isfinite(seconds) or seconds < 0:
        return "?"
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def in_jupyter() -> bool:
    """Whether this runs in a Jupyter kernel (whose streams are not TTYs, but whose front end
    honours "\\r", so a status line can be rewritten in place)."""
    ipython = sys.modules.get("IPython")
    if ipython is None:
        return False
    shell = ipython.get_ipython()
    return shell is not None and type(shell).__name__ == "ZMQInteractiveShell"


def on_terminal(stream: TextIO | None = None) -> bool:
    """Whether a person watches `stream` (default stderr): a terminal, or a Jupyter kernel.

    Long calls show progress by default only then, never in pipes or log files.
    """
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty()) or in_jupyter()


def phase(text: str, stream: TextIO | None = None) -> None:
    """Writes one phase line (e.g. ``tune: compiling PSO``) and flushes; only process 0 writes."""
    if not files.is_writer():
        return
    stream = sys.stderr if stream is None else stream
    stream.write(text + "\n")
    stream.flush()


class _Discard:
    """A text stream that drops everything (the progress of a process other than the writer)."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass


class Progress:
    """Reports ``iteration/total``, best and mean fitness, elapsed time and ETA.

    Args:
        total: total number of iterations (for the percentage and the ETA).
        stream: text stream to write to; ``None`` means ``sys.stderr`` at construction time.
        desc: short label printed at the start of the line.
        start: iterations already done before this reporter started (e.g. when resuming from
            a checkpoint); the ETA is extrapolated from the iterations done since.
        in_place: rewrite one line with ``\\r`` (``True``), print one line per update
            (``False``), or decide from the stream (``None``: in place on a TTY or in Jupyter).
    """

    def __init__(
        self,
        total: int,
        *,
        stream: TextIO | None = None,
        desc: str = "PSO",
        start: int = 0,
        in_place: bool | None = None,
    ):
        self.total = int(total)
        self.stream = sys.stderr if stream is None else stream
        if not files.is_writer():
            self.stream, in_place = _Discard(), False  # progress is printed once, by process 0
        self.desc = desc
        self.start = int(start)
        if in_place is None:
            isatty = getattr(self.stream, "isatty", None)
            in_place = bool(isatty and isatty()) or in_jupyter()
        self.in_place = in_place
        self._t0 = time.perf_counter()
        self._width = 0
        self._open = False

    def line(self, iteration: int, best: float, mean: float) -> str:
        """Returns the status text for one update (without line ending)."""
        elapsed = time.perf_counter() - self._t0
        done = iteration - self.start
        remaining = self.total - iteration
        eta = elapsed / done * remaining if done > 0 else float("nan")
        digits = len(str(self.total))
        pct = 100.0 * iteration / self.total if self.total else 100.0
        return (
            f"{self.desc} {iteration:>{digits}d}/{self.total} [{pct:3.0f}%] "
            f"best {best:.6g}  mean {mean:.6g}  "
            f"elapsed {format_duration(elapsed)}  ETA {format_duration(eta)}"
        )

    def update(self, iteration: int, best: float, mean: float) -> None:
        """Writes the status after ``iteration`` iterations (1-based count) and flushes.

        Args:
            iteration: iterations completed so far, including ``start``.
            best: best fitness found so far.
            mean: mean fitness of the current swarm.
        """
        text = self.line(iteration, best, mean)
        if self.in_place:
            # Pad with spaces so a shorter line fully overwrites a longer previous one.
            pad = max(self._width - len(text), 0)
            self.stream.write("\r" + text + " " * pad)
            self._width = len(text)
            self._open = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """Ends the in-place line with a newline (no-op for line-by-line output)."""
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
