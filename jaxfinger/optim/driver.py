"""One host-loop driver for the iterative optimisers (PSO, gradient refinement).

An optimiser supplies one compiled step; the driver runs it from the host with what every long
run needs, the same way for every optimiser:

- a stop rule checked before each step (e.g. stall stopping) and a step that may end the run
  (e.g. a non-finite gradient);
- a progress line and a user callback after each step;
- atomic checkpoints every `every` steps and on Ctrl-C (`KeyboardInterrupt`, re-raised after
  saving); the caller saves once more at the end, after its own wrap-up, so a resumed run
  continues exactly;
- the check that a checkpoint belongs to the run being resumed (`check_resume`).
"""

from __future__ import annotations

import os
from collections.abc import Callable

from ..io import checkpoint, fingerprint

__all__ = ["check_resume", "run_loop"]


def run_loop(
    step: Callable[[int], bool],
    *,
    start: int,
    stop: int,
    save: Callable[[], None] | None = None,
    every: int | None = None,
    report: Callable[[int], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> tuple[int, bool]:
    """Run `step(k)` for `k = start, start + 1, ...` until `stop`.

    Args:
      step: advances the optimiser's state by one step `k` (0-based); returns True when the
        run must end after this step (the step still counts; no report or cadence save).
      start: steps already done (resumed from a checkpoint).
      stop: the step count to reach.
      save: writes a checkpoint of the current state (None: no checkpoints); called every
        `every` steps and on Ctrl-C.
      every: checkpoint period in steps (None: only at the end and on Ctrl-C).
      report: called with the step count after each step (progress line, user callback).
      should_stop: checked before each step; True ends the run early (e.g. stalled).

    Returns:
      `(steps_done, stopped_early)`: the step count reached, and whether `should_stop` ended
      the run.
    """
    k = start
    stopped_early = False
    try:
        while k < stop:
            if should_stop is not None and should_stop():
                stopped_early = True
                break
            end = step(k)
            k += 1
            if end:
                break
            if report is not None:
                report(k)
            if save is not None and every is not None and k % every == 0:
                save()
    except KeyboardInterrupt:
        if save is not None:
            save()
        raise
    return k, stopped_early


def check_resume(path: str | os.PathLike, expected: dict, what: str) -> dict:
    """The metadata of the checkpoint at `path`, checked against this run's `expected` values.

    Args:
      path: an existing checkpoint file.
      expected: `{name: value}` that must equal the saved metadata (JSON-comparable). A
        `"fingerprint"` entry (`{component: digest}`, `jf.io.fingerprint.of`) is compared per
        component, so the message names the component that differs (e.g. `objective`).
      what: the optimiser, for the message (e.g. "PSO").

    Returns:
      The saved metadata dict.

    Raises:
      ValueError: one line naming every setting that differs, and what to do; also
        `jf.io.checkpoint.CheckpointError` (a ValueError) for a damaged file.
    """
    saved = checkpoint.load_metadata(path)
    details = []
    if "fingerprint" in expected and saved.get("fingerprint") != expected["fingerprint"]:
        details += fingerprint.differences(saved.get("fingerprint"), expected["fingerprint"])
    details += [
        f"{k}: checkpoint {saved.get(k)!r} vs now {v!r}"
        for k, v in expected.items()
        if k != "fingerprint" and saved.get(k) != v
    ]
    if details:
        details = ", ".join(details)
        raise ValueError(
            f"{what} checkpoint {os.fspath(path)!r} does not match this run ({details}); resume "
            "with the same settings, or remove the file to start over"
        )
    return saved
