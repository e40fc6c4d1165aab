"""The Refine stage: gradient refinement through the simulation, accepted on validation seeds
above the noise floor, and the rule that skips it where it cannot pay (`converged`)."""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import jax.numpy as jnp
import numpy as np

from . import holdout as holdout_lib
from .fitness import Evaluator
from .refine_gradients import GRADIENTS, Auto, Autodiff, Smoothed, as_gradient
from .space import to_gains
from .stage_base import StageContext, StageReport, check_count, key_list, loop_control

__all__ = [
    "Auto",
    "Autodiff",
    "DEFAULT_LEARNING_RATE",
    "GRADIENTS",
    "LBFGS",
    "Refine",
    "Smoothed",
    "converged",
]

#: Adam's learning rate of the `Refine` stage (projected steps in the normalised box): measured
#: on the four controllers (docs/tuning.md, "Does refinement generalise?").
DEFAULT_LEARNING_RATE = 5e-2


@dataclasses.dataclass(frozen=True)
class LBFGS:
    """L-BFGS with a zoom line search (`jf.refine.LBFGS`), for smooth costs; falls back to
    Adam where `Auto` finds the cost rough."""

    name = "lbfgs"


@dataclasses.dataclass(frozen=True)
class Refine:
    """Gradient refinement through the simulation, accepted on validation seeds.

    The iterate is the best of `n_steps + 1` on the validation batch (the training batch
    without one); it replaces the start only when it beats it by more than the paired noise
    floor (`jf.optim.holdout.improvement_floor`, z corrected for the number of candidates).

    Attributes:
      optimizer: "adam" (Adam at `learning_rate`), `jf.LBFGS()` (or "lbfgs"), or any optax
        `GradientTransformation` acting on the normalised coordinates.
      n_steps: gradient steps (>= 1).
      gradient: `jf.Auto()` (default), `jf.Autodiff()` or `jf.Smoothed(scale, n_pairs)`.
      box: "box" (projected steps in the normalised box, can move along a face) or "logit"
        (the saturating reparametrisation).
      learning_rate: Adam's rate (default 5e-2; with L-BFGS: its Adam fallback's); not with
        an optax optimizer.
      smoothing: an optional `jf.refine.Smoothing` schedule of one untuned gain (e.g. anneal
        the boundary layer `phi`).
      when: "auto" (default): skip, saying why, when a PSO stage ran before and its finalists
        already agree within the validation noise floor (`converged`: refinement cannot show
        an improvement there; docs/tuning.md "When refinement pays"); "always": refine.
    """

    optimizer: Any = "adam"
    n_steps: int = 30
    gradient: Any = dataclasses.field(default_factory=Auto)
    box: str = "box"
    learning_rate: float | None = None
    smoothing: Any = None
    when: str = "auto"
    name = "refine"

    def __post_init__(self):
        from . import refine as refine_lib  # optax, loaded only for refinement

        object.__setattr__(self, "gradient", as_gradient(self.gradient, "Refine"))
        check_count("Refine", "n_steps", self.n_steps)
        if self.when not in ("auto", "always"):
            raise ValueError(f"Refine: when must be 'auto' or 'always', got {self.when!r}")
        if self.box not in refine_lib.PARAMETRIZATIONS:
            raise ValueError(
                f"Refine: box must be one of {list(refine_lib.PARAMETRIZATIONS)}, got {self.box!r}"
            )
        if self.learning_rate is not None and not (
            isinstance(self.learning_rate, int | float)
            and math.isfinite(self.learning_rate)
            and self.learning_rate > 0
        ):
            raise ValueError(
                f"Refine: learning_rate must be a number > 0, got {self.learning_rate!r}"
            )
        refine_lib.check_optimizer(self._optimizer, self.learning_rate, self.gradient.kind)

    @property
    def _optimizer(self):
        return "lbfgs" if isinstance(self.optimizer, LBFGS) else self.optimizer

    @property
    def _learning_rate(self):
        if self.learning_rate is None and (
            self._optimizer is None or isinstance(self._optimizer, str)
        ):
            return DEFAULT_LEARNING_RATE
        return self.learning_rate

    def settings(self, space, n_validation: int) -> dict:
        return {
            "refine_steps": self.n_steps,
            "learning_rate": self._learning_rate,
            "optimizer": _optimizer_id(self._optimizer, space.dim),
            "smoothing": None if self.smoothing is None else dict(self.smoothing._asdict()),
            "validation_seeds": int(n_validation),
            "gradient": self.gradient.kind,
            "parametrization": self.box,
            "smoothing_scale": self.gradient.scale,
            "n_pairs": self.gradient.n_pairs,
            **({} if self.gradient.key is None else {"gradient_key": key_list(self.gradient.key)}),
            **({} if self.when == "always" else {"when": self.when}),
        }

    def run(self, ctx: StageContext, start) -> StageReport:
        from . import refine as refine_lib

        run, g = ctx.run, self.gradient
        if self.when == "auto":
            skip, facts = converged(ctx, start)
            if skip:
                return StageReport(
                    name=self.name,
                    gains=start,
                    accepted=False,
                    message=facts["message"],
                    details={"skipped": True, **facts},
                )
        run.phase("tune: refinement (compiling the gradient; choosing the gradient estimate)")
        callback = None if run.callback is None else (lambda k, info: run.callback("refine", k))
        judge = ctx.training if ctx.validation is None else ctx.validation
        res = refine_lib.refine(
            _gains_cost(ctx.training.fitness),
            start,
            ctx.space,
            data=(ctx.training.batch,),
            validation=None if ctx.validation is None else (ctx.validation.batch,),
            # The iterate is the best of n_steps + 1 on the judging batch: correct the z.
            noise_floor=functools.partial(
                _paired_floor, judge, z=holdout_lib.multiple_z(self.n_steps + 1)
            ),
            n_steps=self.n_steps,
            stepping=refine_lib.Stepping(self._optimizer, self._learning_rate, self.box),
            gradient=g,
            smoothing=self.smoothing,
            run=loop_control(ctx, self.name, callback),
        )
        return StageReport(
            name=self.name,
            gains=res.gains if res.improved else start,
            accepted=bool(res.improved),
            message=res.message,
            candidates={},
            result=res,
            details={
                "gradient": res.gradient,
                "gradient_cosine": res.gradient_cosine,
                "gradient_reason": res.gradient_reason,
                "noise_floor": res.noise_floor,
                "criterion": res.criterion,
                "optimizer": res.optimizer,
            },
        )


def converged(ctx: StageContext, start) -> tuple[bool, dict]:
    """Whether the PSO finalists before this stage agree within the judging noise floor.

    The best and the worst finite PSO finalist by float64 training cost (the start excluded)
    are evaluated on the validation batch (the training batch without one); when their paired
    difference, in either direction, is below `jf.optim.holdout.improvement_floor` (z = 2), the
    swarm's best points are one plateau within the noise, and refinement has nothing it can
    show. Without a PSO stage: False.

    Returns:
      `(converged, facts)`; `facts` has `message`, `spread`, `floor`, `n_finalists`.
    """
    pso_report = next((r for r in ctx.reports.values() if r.name == "pso"), None)
    finalists = () if pso_report is None else pso_report.details.get("finalists", ())
    points = [c for c in finalists if c["label"] != "start" and np.isfinite(c["cost_x64"])]
    if len(points) < 2:
        return False, {"message": "", "n_finalists": len(points)}
    points = sorted(points, key=lambda c: c["cost_x64"])
    best, worst = (to_gains(ctx.space, jnp.asarray(c["x"]), start) for c in (points[0], points[-1]))
    judge = ctx.training if ctx.validation is None else ctx.validation
    b, w = judge.evaluate(best), judge.evaluate(worst)
    f = judge.fitness
    from .robust import aggregate_costs

    spread = float(
        aggregate_costs(w, f.aggregate, f.alpha) - aggregate_costs(b, f.aggregate, f.alpha)
    )
    floor = _paired_floor(judge, worst, best)
    batch = "validation" if ctx.validation is not None else "training"
    agree = abs(spread) <= floor  # either order: ranked by training, judged on validation
    message = (
        f"skipped: PSO's {len(points)} finalists agree within the {batch} noise floor (|spread| "
        f"{abs(spread):.3g} <= floor {floor:.3g}): PSO has converged for this problem, and "
        "refinement could not show an improvement (Refine(when='always') refines anyway)"
    )
    return agree, {
        "message": message if agree else "",
        "spread": spread,
        "floor": floor,
        "n_finalists": len(points),
    }


def _optimizer_id(optimizer, dim: int) -> Any:
    """What identifies an optax optimizer: its functions' names and its initial state."""
    from ..io import fingerprint as fingerprint_lib

    if optimizer is None or optimizer == "adam":
        return "default"
    if isinstance(optimizer, str):
        return optimizer
    state = optimizer.init(jnp.zeros((dim,)))
    names = [getattr(fn, "__qualname__", repr(fn)) for fn in (optimizer.init, optimizer.update)]
    return {"functions": names, "state": fingerprint_lib.digest(state)}


@functools.cache
def _gains_cost(fitness) -> Callable:
    """`fitness.gains_cost`, one bound method per fitness value (a static argument of refine):
    equal fitnesses get the same method object, so refine's compiled step is reused."""
    return fitness.gains_cost


def _paired_floor(judge: Evaluator, gains_before, gains_after, z: float = holdout_lib.Z) -> float:
    """`jf.optim.holdout.improvement_floor` of two gain sets on `judge`'s batch."""
    f = judge.fitness
    before, after = judge.evaluate(gains_before), judge.evaluate(gains_after)
    independent = len(holdout_lib.noise_keys(judge.batch)) >= 2
    return holdout_lib.improvement_floor(
        before, after, f.aggregate, f.alpha, independent=independent, z=z
    )
