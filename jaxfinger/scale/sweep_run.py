"""How a sweep runs: its output folder (resumable), chunk size, progress line and callback.

    jf.sweep(axes, run=jf.SweepRun(out="sweep_out", resume=True))

Not `jf.RunControl` (a tuning run's stage checkpoints, a callback told the stage): a sweep's
folder holds its chunk files and its results (`sweep.csv`, `sweep.npz`), and its callback counts
chunks.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable

from . import sweep_checks

__all__ = ["SweepRun"]


@dataclasses.dataclass(frozen=True)
class SweepRun:
    """Output, chunking, progress and callback of `jf.sweep` (checked when built).

    Attributes:
      out: folder of the chunk files (`out/chunks/chunk_NNNNNN.npz`, one atomic file per
        finished chunk), `sweep.csv` and `sweep.npz`; None: nothing written.
      resume: continue the sweep in `out` from its finished chunks (needs `out`).
      chunk_size: rollouts per compiled call (>= 1; bounds the memory).
      progress: a progress line on stderr per chunk (None, the default: when stderr is a
        terminal or in Jupyter, never in pipes; True: always; False: never).
      callback: `callback(chunks_done, chunks_total)` after every chunk (e.g. to stop).
    """

    out: str | os.PathLike | None = None
    resume: bool = False
    chunk_size: int = 8192
    progress: bool | None = None
    callback: Callable[[int, int], None] | None = None

    def __post_init__(self):
        try:
            sweep_checks.check_run(self.out, self.resume, self.chunk_size)
        except (TypeError, ValueError) as err:
            raise type(err)(f"SweepRun: {err}") from None
        if self.progress not in (None, True, False):
            raise TypeError("SweepRun: progress must be None, True or False")
        if self.callback is not None and not callable(self.callback):
            raise TypeError("SweepRun: callback must be callable: callback(done, total)")
