"""The host loop of `refine`: one compiled step per iteration, the best iterate by true (or
validation) cost, a progress line, a callback, and atomic checkpoints that resume exactly.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import numpy as np

from ..io import checkpoint as checkpoint_lib
from ..io import progress as progress_lib
from . import driver
from .refine_checkpoint import state_tree
from .refine_step import TrueCost
from .smoothing import GradientChoice


class Program(NamedTuple):
    """The compiled refinement of one start: its step and the data the step is called on."""

    step_fn: Callable  # `_step` or `_lbfgs_step`, compiled for `static`
    static: dict  # the step's static arguments
    ev: TrueCost  # the true cost of an iterate
    y0: Any  # (dim,) the start, unconstrained
    opt_state: Any  # the optimiser's state at the start
    schedule: Callable  # step -> value of the smoothed gain (NaN: none)
    zo_key: Any  # key of the smoothed estimates (`fold_in(zo_key, k)` at step k)
    sigma_u: Any  # smoothing scale, box units
    n_steps: int
    dtype: Any
    choice: GradientChoice  # the gradient used, and why
    kind: str  # the optimiser: "adam", "lbfgs" or "custom"
    true_before: float  # true cost of the start
    val_before: float  # its validation cost (NaN: no validation data)
    select_before: float  # what selects the best iterate, at the start
    compile_time_s: float


class _RefineProgress(progress_lib.Progress):
    """The PSO progress line, labelled for refinement: the best and the current iterate's true
    cost on the batch that selects the iterate (validation, or training without one)."""

    def __init__(self, *args, criterion: str = "training", **kwargs):
        super().__init__(*args, **kwargs)
        self.criterion = criterion

    def line(self, iteration: int, best: float, mean: float) -> str:
        text = super().line(iteration, best, mean)
        return text.replace(" best ", f" best {self.criterion} ", 1).replace(
            "  mean ", "  current ", 1
        )


class RefineLoop:
    """The iterate, the optimiser state, the best iterate so far and the history (rows: cost,
    true cost, gradient norm, smoothed gain, validation cost) of one refinement."""

    def __init__(self, prog: Program):
        self.prog = prog
        self.hist = np.full((5, prog.n_steps), np.nan)
        self.y = prog.y0
        self.opt_state = prog.opt_state
        self.best_cost, self.best_y, self.best_step = prog.select_before, prog.y0, -1
        self.start = 0
        self.message = ""
        self.done = 0  # steps completed; what a checkpoint records
        self.last_info: dict = {}

    def tree(self, step: int) -> dict:
        return state_tree(
            self.y,
            self.opt_state,
            self.best_y,
            self.best_cost,
            self.best_step,
            self.hist,
            step,
            self.prog.dtype,
        )

    def save(self, path, meta: dict, step: int) -> None:
        extra = {"step": step, "stopped": self.message}
        checkpoint_lib.save(path, self.tree(step), metadata={**meta, **extra})

    def restore(self, path, saved: dict) -> None:
        """Continues from the checkpoint at `path` (its metadata `saved`, already checked)."""
        loaded, _ = checkpoint_lib.load(path, self.tree(0))
        self.y, self.opt_state, self.best_y = loaded["y"], loaded["opt_state"], loaded["best_y"]
        self.best_cost = float(loaded["best_cost"])
        self.best_step = int(loaded["best_step"])
        self.hist = np.array(loaded["history"], dtype=float)  # writable copy
        self.start = int(loaded["step"])
        self.message = saved.get("stopped", "")  # a run stopped on a non-finite step stays stopped

    def step(self, k: int) -> bool:
        """Step `k`; True to stop (a non-finite cost or gradient)."""
        prog, ev = self.prog, self.prog.ev
        s_val = prog.schedule(k)
        new_y, new_state, value, true_value, gnorm, finite = prog.step_fn(
            self.y,
            self.opt_state,
            s_val,
            ev.base,
            ev.data,
            jax.random.fold_in(prog.zo_key, k),
            prog.sigma_u,
            **prog.static,
        )
        value, true_value, gnorm = float(value), float(true_value), float(gnorm)
        val_value = float("nan") if ev.validation is None else ev.on_validation(ev.x_of(self.y))
        self.hist[:, k] = (value, true_value, gnorm, float(s_val), val_value)
        select = true_value if ev.validation is None else val_value
        if select < self.best_cost:  # NaN compares False: never a best
            self.best_cost, self.best_y, self.best_step = select, self.y, k
        if not bool(finite):
            self.message = (
                f"stopped at step {k}: non-finite cost or gradient (cost {value:.6g}, "
                f"|grad| {gnorm:.6g}); "
            )
            self.done = k + 1
            return True
        self.y, self.opt_state = new_y, new_state
        self.done = k + 1
        self.last_info.update(
            cost=value, true_cost=true_value, grad_norm=gnorm, best=self.best_cost, selection=select
        )
        return False

    def run(self, *, progress: bool, callback, path, every, meta: dict) -> float:
        """Runs the steps from `start` (checkpoints at `path`, if any, every `every` steps and
        at the end), then evaluates the last iterate; the seconds it took."""
        n_steps = self.prog.n_steps
        criterion = "training" if self.prog.ev.validation is None else "validation"
        bar = (
            _RefineProgress(total=n_steps, desc="refine", start=self.start, criterion=criterion)
            if progress
            else None
        )
        self.done = self.start

        def report(k: int) -> None:
            if bar is not None:
                bar.update(k, self.best_cost, self.last_info["selection"])
            if callback is not None:
                callback(k, dict(self.last_info))

        t0 = time.perf_counter()
        try:
            driver.run_loop(
                self.step,
                start=self.start,
                stop=n_steps,
                save=None if path is None else lambda: self.save(path, meta, self.done),
                every=every,
                report=report if (progress or callback is not None) else None,
                should_stop=lambda: bool(self.message),
            )
            if not self.message:
                # The last iterate has no step of its own: evaluate it too.
                last = self.prog.ev.selection(self.prog.ev.x_of(self.y))
                if last < self.best_cost:
                    self.best_cost, self.best_y, self.best_step = last, self.y, n_steps
        finally:
            if bar is not None:
                bar.close()
        if path is not None:
            self.save(path, meta, self.done)
        return time.perf_counter() - t0
