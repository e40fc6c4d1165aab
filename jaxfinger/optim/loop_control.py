"""How one optimiser's host loop runs: a progress line, a callback, a checkpoint file.

    pso.minimize(f, lower, upper, key=key, run=jf.LoopControl(checkpoint="pso.npz", every=5))
    refine.refine(cost, gains0, space, run=jf.LoopControl(checkpoint="r.npz", resume=True))

`jf.LoopControl` is for one loop, `pso.minimize` or `refine.refine`: its checkpoint is one
`.npz` file and its callback sees that loop's own state. `jf.RunControl` is for `jf.tune`: a
folder holding each stage's checkpoint, and a callback told the stage's name.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from typing import Any

from ..io import checkpoint as checkpoint_lib

__all__ = ["LEGACY_KEYWORDS", "LoopControl"]

#: The keywords `pso.minimize` and `refine.refine` took before `LoopControl` (deprecated):
#: `{old keyword: field}`.
LEGACY_KEYWORDS = {
    "progress": "progress",
    "callback": "callback",
    "checkpoint_path": "checkpoint",
    "checkpoint_every": "every",
    "resume": "resume",
    "fingerprint": "fingerprint",
}


@dataclasses.dataclass(frozen=True)
class LoopControl:
    """Progress, callback and checkpointing of one optimiser's host loop (checked when built).

    Attributes:
      progress: a progress line per iteration on stderr.
      callback: called on the host after every iteration; its arguments are the loop's
        (`pso.minimize`: `(iteration, state, row)`, `refine.refine`: `(steps_done, info)`).
        Raising `KeyboardInterrupt` in it acts like Ctrl-C.
      checkpoint: `.npz` file of atomic checkpoints, written every `every` iterations, at the
        end and on Ctrl-C (then re-raised); None: none.
      every: checkpoint period in iterations (None: only at the end and on Ctrl-C).
      resume: continue from `checkpoint` where it exists (a fresh start where not); the result
        is bitwise the uninterrupted run's.
      fingerprint: optional `{component: digest}` of what defines the problem
        (`jf.io.fingerprint.of`), stored in the checkpoint; resuming with any component
        different is a ValueError naming it.
    """

    progress: bool = False
    callback: Callable[..., Any] | None = None
    checkpoint: str | os.PathLike | None = None
    every: int | None = None
    resume: bool = False
    fingerprint: dict | None = dataclasses.field(default=None, compare=False)

    def __post_init__(self):
        for name in ("progress", "resume"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"LoopControl: {name} must be True or False")
        if self.callback is not None and not callable(self.callback):
            raise TypeError("LoopControl: callback must be callable")
        if self.every is not None:
            if isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 1:
                raise ValueError(
                    f"LoopControl: every must be None or an integer >= 1, got {self.every!r}"
                )
            if self.checkpoint is None:
                raise ValueError("LoopControl: every requires checkpoint (a file path)")
        if self.resume and self.checkpoint is None:
            raise ValueError("LoopControl: resume=True requires checkpoint (a file path)")
        if self.checkpoint is not None:
            checkpoint_lib.check_path(self.checkpoint)  # a folder in its place fails at once
        if self.fingerprint is not None and not isinstance(self.fingerprint, dict):
            raise ValueError(
                f"LoopControl: fingerprint must be None or a dict, got "
                f"{type(self.fingerprint).__name__}"
            )
