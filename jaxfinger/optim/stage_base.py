"""The stage protocol: the context a stage works with, its report, and the driver of
iterative stages (see `jaxfinger.optim.stages` for the protocol in full)."""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..io import progress as progress_lib
from . import driver
from .fitness import Evaluator
from .loop_control import LoopControl
from .space import from_gains, on_faces, to_gains

__all__ = ["StageContext", "StageReport", "check_count", "key_list", "run_stage", "sort_key"]


class StageContext(NamedTuple):
    """What a stage works with (built by `jf.tune`)."""

    problem: Any  # the jf.Problem
    training: Evaluator  # the fitness bound to the training batch
    validation: Evaluator | None  # bound to the validation batch (None: judge on training)
    key: jax.Array  # tune's key
    run: Any  # the jf.RunControl
    swarm: Callable  # swarm(xs, data): (n, dim) positions -> (n,) costs, split over devices
    fingerprint: Callable[[str], dict]  # the checkpoint fingerprint of a stage (by name)
    reports: dict  # {name: StageReport} of the stages run so far (filled in by `jf.tune`)

    @property
    def space(self):
        return self.training.space

    @property
    def fitness(self):
        return self.training.fitness

    def evaluate(self, xs) -> jax.Array:
        """(n,) training costs of positions `xs` (n, dim), in one compiled program."""
        return self.swarm(jnp.asarray(xs), self.training.data)


@dataclasses.dataclass(frozen=True, eq=False)
class StageReport:
    """What one stage did.

    Attributes:
      name: the stage's name ("pso", "refine", ...).
      gains: the gains it hands on (its result).
      accepted: whether it replaced the gains it was handed.
      message: what it did and why, in words.
      candidates: `{label: gains}` reported on the held-out seeds (e.g. "pso", "finalist").
      result: the raw result (`jf.pso.PSOResult`, `jf.refine.RefineResult`, a user state).
      details: facts (gradient chosen, agreement, noise floor, finalists, box faces, ...).
    """

    name: str
    gains: Any
    accepted: bool
    message: str
    candidates: dict = dataclasses.field(default_factory=dict)
    result: Any = None
    details: dict = dataclasses.field(default_factory=dict)


def key_list(key) -> list[int]:
    if jnp.issubdtype(jnp.asarray(key).dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    return [int(v) for v in np.asarray(key).ravel()]


def sort_key(cost: float) -> float:
    """NaN sorts last (a failed rollout is never a good one)."""
    return float("inf") if not np.isfinite(cost) else float(cost)


def check_count(stage: str, name: str, value, minimum: int = 1) -> None:
    if isinstance(value, bool) or not (isinstance(value, int | np.integer) and value >= minimum):
        raise ValueError(f"{stage}: {name} must be an integer >= {minimum}, got {value!r}")


def loop_control(ctx: StageContext, stage: str, callback) -> LoopControl:
    """The loop settings of one stage's run: the tune call's progress, its checkpoint for
    `stage` (saved every `run.every` steps, resumed if asked) and `callback`."""
    run = ctx.run
    path = run.checkpoint_path(stage)
    return LoopControl(
        progress=run.show_progress,
        callback=callback,
        checkpoint=path,
        every=run.every if path is not None else None,
        resume=run.resume,
        fingerprint=ctx.fingerprint(stage),
    )


def run_stage(stage, ctx: StageContext, start) -> StageReport:
    """Run one stage from `start` gains: its own `run`, or the iterative protocol driven here."""
    if hasattr(stage, "run"):
        return stage.run(ctx, start)
    for method in ("init", "step", "done", "best"):
        if not callable(getattr(stage, method, None)):
            raise TypeError(
                f"stage {stage!r} needs run(context, start), or init/step/done/best methods"
            )
    space, run = ctx.space, ctx.run
    lower, upper = np.asarray(space.lower, float), np.asarray(space.upper, float)
    x_start = np.clip(np.asarray(from_gains(space, start), dtype=float), lower, upper)
    total = int(getattr(stage, "max_steps", 0) or 0)
    bar = progress_lib.Progress(total or 1, desc=stage.name) if run.show_progress else None
    best_cost = getattr(stage, "best_cost", None)  # optional: (context, state) -> float
    holder = {"state": stage.init(ctx, x_start), "k": 0}

    def step(k):
        holder["state"], holder["k"] = stage.step(ctx, holder["state"], k), k + 1
        return False

    def report(k):
        if bar is not None:
            best = float("nan") if best_cost is None else float(best_cost(ctx, holder["state"]))
            bar.update(k, best, float("nan"))
        if run.callback is not None:
            run.callback(stage.name, k)

    try:
        k, _ = driver.run_loop(
            step,
            start=0,
            stop=total if total else sys.maxsize,
            report=report,
            should_stop=lambda: bool(stage.done(ctx, holder["state"], holder["k"])),
        )
    finally:
        if bar is not None:
            bar.close()
    x = np.asarray(stage.best(ctx, holder["state"]), dtype=float)
    gains = to_gains(space, jnp.asarray(x), start)
    before, after = ctx.training.cost_of_x64(start), ctx.training.cost_of_x64(gains)
    accepted = sort_key(after) < sort_key(before)
    message = (
        f"{stage.name}: {k} steps; training cost alone in float64 {before:.6g} -> {after:.6g}; "
        + ("accepted" if accepted else "not better than its start: the start is kept")
    )
    return StageReport(
        name=stage.name,
        gains=gains if accepted else start,
        accepted=accepted,
        message=message,
        candidates={stage.name: gains},
        result=holder["state"],
        details={
            "steps": k,
            "before_x64": before,
            "after_x64": after,
            "on_face": on_faces(space, x),
        },
    )
