"""Tuning stages: PSO, gradient refinement, and the protocol a user's own stage follows.

    stages = (jf.PSO(n_particles=20, n_iterations=30), jf.Refine(n_steps=30))
    jf.tune(problem, stages, key=key)

`jf.tune` hands each stage the gains the previous one chose (the first gets the problem's base
gains) and the stage returns a `StageReport`: the gains it hands on, what it did and why, and
its raw result. A stage is either

- an object with `name` and `run(context, start) -> StageReport` (PSO and Refine: each drives
  its own checkpointed loop through `jf.optim.driver.run_loop`), or
- an iterative stage with `name`, `max_steps` and four methods, which `run_stage` drives (the
  progress line, the callback, Ctrl-C), keeping the result only where it beats the start in
  float64 (`tests/test_stages.py` adds a random search in about 40 lines):

      init(context, x_start) -> state       # x_start: (dim,) tuned coordinates, user units
      step(context, state, k) -> state      # k = 0, 1, ...
      done(context, state, k) -> bool       # checked before step k
      best(context, state) -> x             # (dim,) the stage's best position

`context.evaluate(xs)` gives the (n,) training costs of positions (n, dim) in one compiled
program, split over the devices; `context.fitness(x, context.training.data)` is one position's
cost (pure, traceable: for a stage's own jitted code).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..io import progress as progress_lib
from . import driver
from . import holdout as holdout_lib
from . import pso as pso_lib
from .fitness import Evaluator
from .space import from_gains, on_faces, to_gains, to_user

__all__ = [
    "Auto",
    "Autodiff",
    "LBFGS",
    "PSO",
    "Refine",
    "Smoothed",
    "StageContext",
    "StageReport",
    "run_stage",
]

#: PSO hyperparameters of the `PSO` stage: the paper's (`jf.pso.PAPER_PARAMS`). Measured
#: (docs/tuning.md, "PSO as a general optimiser", 4 controllers x 8 seeds, 20 x 30): no
#: significant difference from the optimiser's general default (Wilcoxon p = 0.7).
DEFAULT_PSO_PARAMS = pso_lib.PAPER_PARAMS
#: PSO candidates re-evaluated alone in float64 to choose the stage's result.
DEFAULT_FINALISTS = 4
#: Adam's learning rate of the `Refine` stage (projected steps in the normalised box): measured
#: on the four controllers (docs/tuning.md, "Does refinement generalise?").
DEFAULT_LEARNING_RATE = 5e-2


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
      details: JSON-ready facts (gradient chosen, agreement, noise floor, box faces, ...).
    """

    name: str
    gains: Any
    accepted: bool
    message: str
    candidates: dict = dataclasses.field(default_factory=dict)
    result: Any = None
    details: dict = dataclasses.field(default_factory=dict)


def _key_list(key) -> list[int]:
    if jnp.issubdtype(jnp.asarray(key).dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    return [int(v) for v in np.asarray(key).ravel()]


def _sort_key(cost: float) -> float:
    """NaN sorts last (a failed rollout is never a good one)."""
    return float("inf") if not np.isfinite(cost) else float(cost)


def _positive_int(stage: str, name: str, value, minimum: int = 1) -> None:
    if isinstance(value, bool) or not (isinstance(value, int | np.integer) and value >= minimum):
        raise ValueError(f"{stage}: {name} must be an integer >= {minimum}, got {value!r}")


# --- PSO ----------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class PSO:
    """Particle swarm optimisation of the tuned gains (paper Sec. 4), then float64 finalists.

    Attributes:
      n_particles, n_iterations: the budget (paper: 20 x 30).
      params: `jf.pso.PSOParams` (default the paper's: inertia 0.9 -> 0.4, c1 0.8, c2 0.5).
      bounds: "reflect", "clip" or "random" (what a particle leaving the box does).
      start_candidate: particle 0 starts at the start gains (clipped into the box), so the
        result is never worse than the start.
      finalists: the PSO best and the next best distinct personal bests, up to this many, plus
        the start, re-evaluated alone in float64; the cheapest is the stage's result. 0: PSO's
        own best.
    """

    n_particles: int = 20
    n_iterations: int = 30
    params: pso_lib.PSOParams | None = None
    bounds: str = "reflect"
    start_candidate: bool = True
    finalists: int = DEFAULT_FINALISTS
    name = "pso"

    def __post_init__(self):
        _positive_int("PSO", "n_particles", self.n_particles)
        _positive_int("PSO", "n_iterations", self.n_iterations)
        _positive_int("PSO", "finalists", self.finalists, 0)
        pso_lib._check_bounds_mode(self.bounds)
        if self.params is not None:
            pso_lib._check_params(self.params)
        if not isinstance(self.start_candidate, bool):
            raise TypeError("PSO: start_candidate must be True or False")

    @property
    def pso_params(self) -> pso_lib.PSOParams:
        return DEFAULT_PSO_PARAMS if self.params is None else self.params

    def x_start(self, space, start) -> np.ndarray | None:
        """Particle 0's position: the start's tuned coordinates clipped into the box."""
        if not self.start_candidate:
            return None
        lower, upper = np.asarray(space.lower, float), np.asarray(space.upper, float)
        return np.clip(np.asarray(from_gains(space, start), dtype=float), lower, upper)

    def settings(self, space, start, key) -> dict:
        x0 = self.x_start(space, start)
        return {
            "n_particles": self.n_particles,
            "n_iterations": self.n_iterations,
            "params": {k: float(v) for k, v in self.pso_params._asdict().items()},
            "bounds": self.bounds,
            "key": _key_list(key),
            "x0": None if x0 is None else x0.tolist(),
        }

    def run(self, ctx: StageContext, start) -> StageReport:
        space, run = ctx.space, ctx.run
        callback = None if run.callback is None else (lambda it, s, row: run.callback("pso", it))
        path = run.checkpoint_path("pso")
        res = pso_lib.minimize(
            None,
            np.asarray(space.lower),
            np.asarray(space.upper),
            key=ctx.key,
            data=(ctx.training.data,),
            n_particles=self.n_particles,
            n_iterations=self.n_iterations,
            params=self.pso_params,
            scale=np.asarray(space.log, dtype=bool),
            bounds=self.bounds,
            progress=run.show_progress,
            checkpoint_path=path,
            checkpoint_every=run.every if path is not None else None,
            resume=run.resume,
            evaluate=ctx.swarm,
            callback=callback,
            x0=self.x_start(space, start),
            fingerprint=ctx.fingerprint(self.name),
        )
        gains_pso = to_gains(space, jnp.asarray(np.asarray(res.best_position)), start)
        gains, selected, finalists = gains_pso, "pso", ()
        if self.finalists > 0:
            run.phase(
                f"tune: judging up to {self.finalists} PSO finalists and the start alone in float64"
            )
            cands = _finalists(ctx.training, res, gains_pso, start, self.finalists)
            best = min(range(len(cands)), key=lambda i: _sort_key(cands[i]["cost_x64"]))
            gains, selected = cands[best]["gains"], cands[best]["label"]
            finalists = tuple({k: c[k] for k in ("label", "x", "cost_x64")} for c in cands)
        n_eval = res.n_iterations_run * self.n_particles
        message = (
            f"PSO: {res.n_iterations_run} iterations x {self.n_particles} particles "
            f"({n_eval} evaluations), best training cost {float(res.best_fitness):.6g}"
        )
        if finalists:
            message += (
                "; chosen among the finalists in float64: "
                + ", ".join(f"{c['label']} {c['cost_x64']:.6g}" for c in finalists)
                + f" -> {selected}"
            )
        return StageReport(
            name=self.name,
            gains=gains,
            accepted=selected != "start",
            message=message,
            candidates={"pso": gains_pso, "finalist": gains},
            result=res,
            details={"selected": selected, "finalists": finalists, "gains_pso": gains_pso},
        )


def _finalists(training: Evaluator, pso_res, gains_pso, start, n: int) -> list[dict]:
    """The PSO best, the next best distinct personal bests (up to `n` in all) and the start,
    each with its training cost evaluated alone in float64."""
    space = training.space
    state = pso_res.state
    fit = np.asarray(state.best_fitness, dtype=float)
    log = np.asarray(space.log, dtype=bool)
    z = np.asarray(state.best_position, dtype=float)
    xs = np.asarray(to_user(jnp.asarray(z), log, np.asarray(space.lower), np.asarray(space.upper)))
    out = [{"label": "pso", "x": np.asarray(pso_res.best_position, dtype=float).tolist()}]
    out[0]["gains"] = gains_pso
    seen = [np.asarray(out[0]["x"])]
    for i in np.argsort(np.where(np.isfinite(fit), fit, np.inf), kind="stable"):
        if len(out) >= n or not np.isfinite(fit[i]):
            break
        x = xs[i]
        if any(np.allclose(x, other, rtol=1e-6, atol=0.0) for other in seen):
            continue  # the same point (e.g. the particle that holds the global best)
        seen.append(x)
        gains = to_gains(space, jnp.asarray(x), start)
        out.append({"label": f"particle {int(i)}", "x": x.tolist(), "gains": gains})
    out.append({"label": "start", "x": None, "gains": start})
    for c in out:
        c["cost_x64"] = training.cost_of_x64(c["gains"])
    return out


# --- Refine ------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Autodiff:
    """The exact gradient through the rollout (`jf.value_and_grad`)."""

    kind = "autodiff"
    scale: float | None = None
    n_pairs: int | None = None


@dataclasses.dataclass(frozen=True)
class Smoothed:
    """A Gaussian-smoothed, antithetic zeroth-order estimate (`jf.optim.smoothing`).

    Attributes:
      scale: Gaussian scale in decades of each log-scaled gain (box fraction for linear ones).
      n_pairs: antithetic pairs per step, one vmapped batch.
    """

    scale: float | None = None
    n_pairs: int | None = None
    kind = "smoothed"

    def __post_init__(self):
        _gradient_options(self)


@dataclasses.dataclass(frozen=True)
class Auto:
    """Autodiff where it agrees with the smoothed estimate at the start (cosine >= 0.5), else
    the smoothed one; the choice and the cosine are reported."""

    scale: float | None = None
    n_pairs: int | None = None
    kind = "auto"

    def __post_init__(self):
        _gradient_options(self)


def _gradient_options(g) -> None:
    if g.scale is not None and not (
        isinstance(g.scale, int | float) and math.isfinite(g.scale) and g.scale > 0
    ):
        raise ValueError(f"{type(g).__name__}: scale must be a number > 0, got {g.scale!r}")
    if g.n_pairs is not None:
        _positive_int(type(g).__name__, "n_pairs", g.n_pairs)


@dataclasses.dataclass(frozen=True)
class LBFGS:
    """L-BFGS with a zoom line search (`jf.refine.LBFGS`), for smooth costs; falls back to
    Adam where `Auto` finds the cost rough."""

    name = "lbfgs"


GRADIENTS = {"auto": Auto, "autodiff": Autodiff, "smoothed": Smoothed}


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

        if isinstance(self.gradient, str):
            if self.gradient not in GRADIENTS:
                raise ValueError(
                    f"Refine: gradient must be jf.Auto(), jf.Autodiff(), jf.Smoothed() or one of "
                    f"{list(GRADIENTS)}, got {self.gradient!r}"
                )
            object.__setattr__(self, "gradient", GRADIENTS[self.gradient]())
        if not isinstance(self.gradient, Auto | Autodiff | Smoothed):
            raise TypeError(
                "Refine: gradient must be jf.Auto(), jf.Autodiff() or jf.Smoothed(scale, n_pairs)"
            )
        _positive_int("Refine", "n_steps", self.n_steps)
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
        callback = None if run.callback is None else (lambda k, info: run.callback("refine", k))
        judge = ctx.training if ctx.validation is None else ctx.validation
        path = run.checkpoint_path("refine")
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
            gradient=g.kind,
            parametrization=self.box,
            **({} if g.scale is None else {"smoothing_scale": g.scale}),
            **({} if g.n_pairs is None else {"n_pairs": g.n_pairs}),
            optimizer=self._optimizer,
            learning_rate=self._learning_rate,
            n_steps=self.n_steps,
            smoothing=self.smoothing,
            progress=run.show_progress,
            checkpoint_path=path,
            checkpoint_every=run.every if path is not None else None,
            resume=run.resume,
            callback=callback,
            fingerprint=ctx.fingerprint(self.name),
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

    The best and the worst finite PSO finalist (the start excluded) are evaluated on the
    validation batch (the training batch without one); when their paired difference is below
    `jf.optim.holdout.improvement_floor` (z = 2), the swarm's best points are one plateau within
    the noise, and refinement has nothing it can show. Without a PSO stage: False.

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
    agree = spread <= floor
    message = (
        f"skipped: PSO's {len(points)} finalists agree within the {batch} noise floor (spread "
        f"{spread:.3g} <= floor {floor:.3g}): PSO has converged for this problem, and "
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


# --- the driver of iterative stages ------------------------------------------------------------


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
    accepted = _sort_key(after) < _sort_key(before)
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
