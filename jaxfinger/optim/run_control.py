"""How a long run runs: checkpoints, resuming, progress, a callback, devices.

    jf.RunControl()                                   # progress on a terminal or in Jupyter
    jf.RunControl(checkpoint_dir="out/checkpoints", resume=True)
    jf.RunControl(progress=False)                     # quiet

Shared by `jf.tune` and its stages; validated once, when built.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from typing import Any

from ..io import progress as progress_lib

__all__ = ["RunControl"]


@dataclasses.dataclass(frozen=True)
class RunControl:
    """Checkpoints, resume, progress and callbacks of a long run.

    Attributes:
      checkpoint_dir: folder of the stages' checkpoints (`pso.npz`, `refine.npz`), written
        every `every` iterations, at the end of each stage and on Ctrl-C; None: none.
      every: checkpoint period in iterations/steps (None: only at stage ends and on Ctrl-C).
      resume: continue from the checkpoints (a fresh start where absent); the result equals the
        uninterrupted run's. Needs `checkpoint_dir`.
      progress: progress and phase lines on stderr. None (default): when stderr is a terminal
        or in Jupyter, never in pipes or logs; True: always; False: never.
      callback: `callback(stage_name, count)` after every iteration or step; raising
        `KeyboardInterrupt` in it acts like Ctrl-C.
      sharded: split swarm evaluations over all local devices (None: when there are several;
        the result is bit-identical either way).
    """

    checkpoint_dir: str | os.PathLike | None = None
    every: int | None = 5
    resume: bool = False
    progress: bool | None = None
    callback: Callable[[str, int], Any] | None = None
    sharded: bool | None = None

    def __post_init__(self):
        if self.every is not None and (
            isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 1
        ):
            raise ValueError(
                f"RunControl: every must be None or an integer >= 1, got {self.every!r}"
            )
        for name in ("resume",):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"RunControl: {name} must be True or False")
        for name in ("progress", "sharded"):
            if getattr(self, name) not in (None, True, False):
                raise TypeError(f"RunControl: {name} must be None, True or False")
        if self.callback is not None and not callable(self.callback):
            raise TypeError("RunControl: callback must be callable: callback(stage, count)")
        if self.resume and self.checkpoint_dir is None:
            raise ValueError("RunControl: resume=True requires checkpoint_dir")
        if self.checkpoint_dir is not None:
            path = os.fspath(self.checkpoint_dir)
            if path == "":
                raise ValueError("RunControl: checkpoint_dir must be a folder path, got ''")
            if os.path.exists(path) and not os.path.isdir(path):
                raise ValueError(
                    f"RunControl: checkpoint_dir {path!r} is a file, not a folder; remove it or "
                    "pass another folder"
                )

    @property
    def show_progress(self) -> bool:
        """Whether progress is printed: `progress`, or (None) a terminal or Jupyter."""
        return progress_lib.on_terminal() if self.progress is None else self.progress

    def checkpoint_path(self, stage_name: str) -> str | None:
        """`checkpoint_dir/<stage>.npz`, or None without checkpoints."""
        if self.checkpoint_dir is None:
            return None
        return os.path.join(os.fspath(self.checkpoint_dir), f"{stage_name}.npz")

    def phase(self, text: str) -> None:
        """One phase line on stderr (`tune: ...`) when progress is shown."""
        if self.show_progress:
            progress_lib.phase(text)
