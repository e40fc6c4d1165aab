"""The PSO stage: particle swarm optimisation of the tuned gains, then float64 finalists."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from . import pso as pso_lib
from .fitness import Evaluator
from .space import from_gains, to_gains, to_user
from .stage_base import StageContext, StageReport, check_count, key_list, loop_control, sort_key

__all__ = ["DEFAULT_FINALISTS", "DEFAULT_PSO_PARAMS", "PSO"]

#: PSO hyperparameters of the `PSO` stage: the paper's (`jf.pso.PAPER_PARAMS`). Measured
#: (docs/tuning.md, "PSO as a general optimiser", 4 controllers x 8 seeds, 20 x 30): no
#: significant difference from the optimiser's general default (Wilcoxon p = 0.7).
DEFAULT_PSO_PARAMS = pso_lib.PAPER_PARAMS
#: PSO candidates re-evaluated alone in float64 to choose the stage's result.
DEFAULT_FINALISTS = 4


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
        check_count("PSO", "n_particles", self.n_particles)
        check_count("PSO", "n_iterations", self.n_iterations)
        check_count("PSO", "finalists", self.finalists, 0)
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
            "key": key_list(key),
            "x0": None if x0 is None else x0.tolist(),
        }

    def run(self, ctx: StageContext, start) -> StageReport:
        space, run = ctx.space, ctx.run
        callback = None if run.callback is None else (lambda it, s, row: run.callback("pso", it))
        res = pso_lib.minimize(
            None,
            np.asarray(space.lower),
            np.asarray(space.upper),
            key=ctx.key,
            data=(ctx.training.data,),
            swarm=pso_lib.Swarm(self.n_particles, self.n_iterations, self.pso_params, self.bounds),
            scale=np.asarray(space.log, dtype=bool),
            x0=self.x_start(space, start),
            evaluate=ctx.swarm,
            run=loop_control(ctx, self.name, callback),
        )
        gains_pso = to_gains(space, jnp.asarray(np.asarray(res.best_position)), start)
        gains, selected, finalists = gains_pso, "pso", ()
        if self.finalists > 0:
            run.phase(
                f"tune: judging up to {self.finalists} PSO finalists and the start alone in float64"
            )
            cands = _finalists(ctx.training, res, gains_pso, start, self.finalists)
            best = min(range(len(cands)), key=lambda i: sort_key(cands[i]["cost_x64"]))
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
