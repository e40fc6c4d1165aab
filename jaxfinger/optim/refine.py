"""Gradient refinement of tuned gains with any optax optimiser, inside the search box.

PSO finds a good basin; a gradient method then walks to the bottom of it, differentiating the
rollout (`jax.value_and_grad` through the `lax.scan`). Gains must stay inside their search box,
so the optimiser works on an unconstrained vector `y` (dim,):

    z = log10(g) (log-flagged gains) or g;   u = (z - z_lo) / (z_hi - z_lo) in (0, 1)
    y = logit(u),        g = inverse(z_lo + (z_hi - z_lo) sigmoid(y))

so every `y` in R^dim maps inside the box, and a log-flagged gain moves by factors, not steps.
Near a face `du/dy = u (1 - u)` vanishes, which freezes an optimum on a face; the alternative
`parametrization="box"` (`tune`'s default) optimises `y = u` in [0, 1] directly and projects
each step back into the box (projected steps in log space: moves along a face). The gradient
is autodiff, a Gaussian-smoothed estimate (`jf.optim.smoothing`), or chosen at the start
(`gradient="auto"`); `improved` means a decrease above the noise floor (`noise_floor`).
`optimizer="lbfgs"`: L-BFGS with optax's zoom line search (strong Wolfe) for smooth costs, its
gradients from `jf.value_and_grad` (`_forward_fn`); in the "box" parametrisation it
line-searches along the projected path `clip(y + t d, 0, 1)`.

Non-smooth costs. The control laws use gradient-safe powers (`jaxfinger._math`), so the
gradients are finite; but a sign reaching term (NDO-NFTSM with `phi = 0`) makes the cost rough
(the gradient is the derivative of one chattering realisation). An optional `Smoothing`
schedule replaces one gain (by default the reaching boundary layer `phi`) by an annealed value
during the early steps, from a width down to the gain's true value; the last steps optimise the
true cost itself. Whatever the schedule, the true, unsmoothed cost is computed at every iterate,
the best iterate by true cost is kept, and `refine` never returns anything worse than its start
(`true_cost_after <= true_cost_before`, both from the same compiled program).

One jitted `value_and_grad` step (compiled once per cost, space, optimiser and smoothing gain;
gains, optimiser state and smoothing value are data), driven by a host loop that checkpoints
atomically (`jf.checkpoint`) and resumes exactly. Reverse-mode memory over long horizons is
bounded by the `jax.checkpoint` on the rollout's scan body (`jf.make_cost` and
`jf.tuning.make_objective` default): the backward pass stores one carry per control step.

The pieces, one concept a module: `reparam` (the logit and box maps), `refine_anneal`
(`Smoothing`), `refine_optimizers` (Adam, L-BFGS), `refine_options` (the checked settings),
`refine_step` (the compiled steps), `refine_loop` (the host loop), `refine_checkpoint`,
`refine_select` (the noise floor and the choice of the returned iterate) and `refine_result`;
import their public names from here.
"""

from __future__ import annotations

import functools
import os
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .. import _legacy
from ..sim.cost import BoundCost
from . import smoothing as smoothing_lib
from .loop_control import LEGACY_KEYWORDS, LoopControl
from .refine_anneal import Smoothing, schedule_fn, smoothing_value
from .refine_checkpoint import check_resume, run_meta
from .refine_gradients import Auto, Autodiff, Smoothed, as_gradient
from .refine_loop import Program, RefineLoop
from .refine_optimizers import (
    DEFAULT_LEARNING_RATE,
    DEFAULT_OPTIMIZER,
    LBFGS,
    OPTIMIZERS,
    check_optimizer,
    init_opt_state,
)
from .refine_options import RefineOptions, check_options
from .refine_result import RefineHistory, RefineResult, outcome_message
from .refine_select import Selection, select
from .refine_step import TrueCost, _lbfgs_step, _probe, _step, _true_cost_x
from .refine_step import _forward_fn as _forward_fn  # used by tests from this path
from .refine_stepping import Stepping
from .reparam import (
    PARAMETRIZATIONS,
    _to_y,
    from_box,
    from_unconstrained,
    reparametrize,
    to_box,
    to_unconstrained,
)
from .space import SearchSpace, as_float_gains, check_inside, from_gains

__all__ = [
    "DEFAULT_LEARNING_RATE",
    "DEFAULT_OPTIMIZER",
    "LBFGS",
    "OPTIMIZERS",
    "RefineHistory",
    "RefineResult",
    "Smoothing",
    "Stepping",
    "PARAMETRIZATIONS",
    "from_box",
    "from_unconstrained",
    "reparametrize",
    "refine",
    "check_optimizer",
    "smoothing_value",
    "to_box",
    "to_unconstrained",
]


def refine(
    cost: Callable,
    gains0,
    space: SearchSpace,
    *,
    data: tuple = (),
    n_steps: int = 100,
    stepping: Stepping | None = None,
    gradient: str | Autodiff | Smoothed | Auto = "autodiff",
    smoothing: Smoothing | None = None,
    validation: tuple | None = None,
    noise_floor: float | Callable[[Any, Any], float] | None = None,
    run: LoopControl | None = None,
    **legacy,
) -> RefineResult:
    """Refine the tuned gains of `gains0` by gradient descent on `cost` inside the box.

    Args:
      cost: `cost(gains, *data) -> ()`, differentiable: a pure `jf.make_cost(ctrl, config)`
        with `data=(plant, scenario)`, a tuning problem's `fitness.gains_cost` with
        `data=(batch,)`, or a `BoundCost` (`jf.make_cost(plant, ctrl, scen)`, its data taken
        from it). It is a static argument of the compiled step, the data are arguments: one
        compilation serves every plant and scenario of the same shapes.
      gains0: start (e.g. the PSO optimum); its tuned gains must lie in the box; its untuned
        gains, and the true value of a smoothed gain, stay fixed.
      space: the search space (`jf.tuning.search_space`).
      data: extra arguments of `cost` (a tuple of pytrees).
      n_steps: gradient steps (>= 1).
      stepping: `Stepping(optimizer, learning_rate, parametrization)` (default `Stepping()`:
        Adam at 1e-2 in the "logit" coordinates).
      gradient: `jf.Autodiff()` or "autodiff" (default: exact `value_and_grad` through the
        rollout), `jf.Smoothed(scale, n_pairs, key)` or "smoothed" (antithetic Gaussian
        smoothing, `jf.optim.smoothing`, `n_pairs` pairs in one vmapped batch per step, scale
        in decades for log gains, box fraction for linear ones; step `k` draws with
        `fold_in(key, k)`), or `jf.Auto()` / "auto": both estimates at the start, autodiff
        when their cosine is >= 0.5 (`smoothing.choose_gradient`), reported in `gradient`,
        `gradient_cosine`.
      smoothing: optional `Smoothing` schedule of one untuned gain (e.g. `phi`).
      validation: optional other data of `cost` (e.g. `(batch,)` of other noise seeds): the
        best iterate is then chosen by its cost on this data (one extra forward evaluation per
        step), not on the training realisation it was differentiated on.
      noise_floor: the decrease of the selection cost that counts as an improvement: a number
        (cost units), or `noise_floor(gains0, gains_best) -> float` (e.g. twice the standard
        error of the paired per-scenario difference over a batch,
        `jf.optim.holdout.improvement_floor`); None: the float rounding floor,
        `max(64 eps |cost|, |disagreement of the forward and value_and_grad programs at the
        start|)`. A best iterate that does not beat the start by more than the floor is not an
        improvement: the start comes back (`improved=False`).
      run: `jf.LoopControl`: progress line, `callback(steps_done, info)` (`info` a dict of this
        step's `cost`, `true_cost`, `grad_norm`, `best`), a checkpoint file of the iterate,
        optimiser state, best iterate and history, `resume` (the result equals the
        uninterrupted run's) and a `fingerprint`.
      **legacy: the previous version's keywords (`optimizer`, `learning_rate`,
        `parametrization`; `smoothing_scale`, `n_pairs`, `key`; `progress`, `checkpoint_path`,
        `checkpoint_every`, `resume`, `callback`, `fingerprint`), deprecated: each group
        becomes its object with a `DeprecationWarning`.

    Returns:
      `RefineResult`; without `validation`, `true_cost_after <= true_cost_before` always; with
      it, `validation_cost_after <= validation_cost_before` (the training cost may rise).

    Raises:
      ValueError: bad `n_steps`, a start outside the box, a smoothed gain that is tuned or
        unknown, or a checkpoint from another run.
      TypeError: an unknown keyword.
    """
    stepping, gradient, run = _options(stepping, gradient, run, legacy)
    checkpoint_path, resume, fingerprint = run.checkpoint, run.resume, run.fingerprint
    cost, data = _unbind(cost, data)
    opts = check_options(gains0, space, stepping, gradient, run, n_steps, smoothing)
    dtype = jnp.result_type(float)
    base = as_float_gains(gains0)
    x0 = np.asarray(from_gains(space, base))
    check_inside(space, x0, "refine: start")
    meta = run_meta(
        space, x0, opts, dtype=dtype, validated=validation is not None, fingerprint=fingerprint
    )
    # A checkpoint of another run fails before anything is compiled.
    saved_meta = None
    if resume and os.path.exists(checkpoint_path):
        saved_meta = check_resume(checkpoint_path, meta)
    prog = _compile(cost, space, base, x0, data, validation, opts, dtype)
    loop = RefineLoop(prog)
    if saved_meta is not None:
        loop.restore(checkpoint_path, saved_meta)
    run_time_s = loop.run(
        progress=run.progress,
        callback=run.callback,
        path=checkpoint_path,
        every=run.every,
        meta=meta,
    )
    sel = select(
        prog.ev,
        loop.best_y,
        loop.best_step,
        gains0=gains0,
        x0=x0,
        hist=loop.hist,
        noise_floor=noise_floor,
        true_before=prog.true_before,
        val_before=prog.val_before,
        select_before=prog.select_before,
        dtype=dtype,
    )
    return _result(prog, loop, sel, opts.smoothing, run_time_s)


#: The previous version's keywords of `Stepping` and of the gradient objects: `{old: field}`.
_STEPPING = {k: k for k in ("optimizer", "learning_rate", "parametrization")}
_GRADIENT = {"smoothing_scale": "scale", "n_pairs": "n_pairs", "key": "key"}


def _options(stepping, gradient, run, legacy: dict) -> tuple[Stepping, Any, LoopControl]:
    """The option objects (built from the deprecated keywords where given), checked."""
    name = "refine.refine"
    stepping = _legacy.group(name, legacy, "stepping", stepping, Stepping, "refine.Stepping",
                             _STEPPING)  # fmt: skip
    if isinstance(gradient, str):
        kind = type(as_gradient(gradient, name))
        gradient = _legacy.group(name, legacy, "gradient", None, kind, f"jf.{kind.__name__}",
                                 _GRADIENT) or kind()  # fmt: skip
    else:
        gradient = _legacy.group(name, legacy, "gradient", gradient, None, "jf.Smoothed", _GRADIENT)
    gradient = as_gradient(gradient, name)
    run = _legacy.group(name, legacy, "run", run, LoopControl, "jf.LoopControl", LEGACY_KEYWORDS)
    _legacy.refuse_rest(name, legacy)
    if not isinstance(stepping, Stepping | None):
        raise TypeError(f"stepping must be a refine.Stepping, got {type(stepping).__name__}")
    if not isinstance(run, LoopControl | None):
        raise TypeError(f"run must be a jf.LoopControl, got {type(run).__name__}")
    return stepping or Stepping(), gradient, run or LoopControl()


def _unbind(cost, data: tuple):
    """A `BoundCost`'s pure cost and data (or `cost, data` as given), `data` checked."""
    if isinstance(cost, BoundCost):
        if data:
            raise ValueError("a BoundCost carries its data; pass data only with a pure cost")
        cost, data = cost.cost, cost.data
    if not isinstance(data, tuple):
        raise ValueError(
            f"data must be a tuple of cost's extra arguments, got {type(data).__name__}"
        )
    return cost, data


def _compile(cost, space, base, x0, data, validation, opts: RefineOptions, dtype) -> Program:
    """Chooses the gradient, compiles the step, and evaluates the start's true costs."""
    smooth_gain, param = opts.smooth_gain, opts.param
    true_smooth = None if smooth_gain is None else float(np.asarray(getattr(base, smooth_gain)))
    zo_key = jax.random.PRNGKey(0) if opts.key is None else opts.key
    sigma_u = jnp.asarray(smoothing_lib.scale_in_box(space, opts.smoothing_scale), dtype)
    schedule = schedule_fn(opts.smoothing, true_smooth, opts.n_steps, dtype)
    t0 = time.perf_counter()
    y0 = _to_y(space, jnp.asarray(x0, dtype), param)
    probe_static = dict(cost=cost, space=space, smooth_gain=smooth_gain, param=param)

    def probe():  # both gradient estimates at the start (only for gradient="auto")
        args = (y0, schedule(0), base, data, jax.random.fold_in(zo_key, 0x7072), sigma_u)
        return _probe(*args, n_pairs=int(opts.n_pairs), **probe_static)

    choice, kind, optimizer = _choose_gradient(opts, probe)
    step_fn = _lbfgs_step if kind == "lbfgs" else _step
    static = dict(
        cost=cost,
        space=space,
        optimizer=optimizer,
        smooth_gain=smooth_gain,
        param=param,
        gradient=choice.gradient,
        n_pairs=int(opts.n_pairs),
    )
    opt_state = init_opt_state(optimizer, y0, opts.learning_rate, dtype)
    true_cost_x = functools.partial(_true_cost_x, cost=cost, space=space)
    if validation is not None and not isinstance(validation, tuple):
        raise ValueError(
            f"validation must be None or a tuple like data, got {type(validation).__name__}"
        )
    ev = TrueCost(true_cost_x, space, param, base, data, validation)
    true_before = ev.training(jnp.asarray(x0, dtype))
    val_before = float("nan") if validation is None else ev.on_validation(jnp.asarray(x0, dtype))
    select_before = true_before if validation is None else val_before
    step_fn.lower(y0, opt_state, schedule(0), base, data, zo_key, sigma_u, **static).compile()
    compile_time_s = time.perf_counter() - t0
    return Program(
        step_fn,
        static,
        ev,
        y0,
        opt_state,
        schedule,
        zo_key,
        sigma_u,
        opts.n_steps,
        dtype,
        choice,
        kind,
        true_before,
        val_before,
        select_before,
        compile_time_s,
    )


def _choose_gradient(opts: RefineOptions, probe: Callable):
    """The gradient (`gradient="auto"`: from both estimates at the start, `probe()`), and the
    optimiser: L-BFGS falls back to Adam where the smoothed gradient is chosen."""
    kind, optimizer = opts.kind, opts.optimizer
    if opts.gradient == "auto":
        g_ad, g_s = probe()
        choice = smoothing_lib.choose_gradient("auto", g_ad, g_s)
    else:
        choice = smoothing_lib.choose_gradient(opts.gradient, np.nan, np.nan)
    if kind == "lbfgs" and choice.gradient == "smoothed":
        # The cost is rough here (autodiff disagrees with the smoothed gradient): a line search
        # on it is pointless; Adam with the smoothed gradient instead, reported.
        kind, optimizer = "adam", DEFAULT_OPTIMIZER
        choice = choice._replace(reason=choice.reason + "; L-BFGS replaced by Adam (rough cost)")
    return choice, kind, optimizer


def _result(prog: Program, loop: RefineLoop, sel: Selection, smoothing, run_time_s) -> RefineResult:
    validated = prog.ev.validation is not None
    n_run = loop.done
    message = outcome_message(
        loop.message,
        loop.hist,
        n_run,
        sel,
        true_before=prog.true_before,
        val_before=prog.val_before,
        select_before=prog.select_before,
        n_steps=prog.n_steps,
        smoothing=smoothing,
        validated=validated,
    )
    return RefineResult(
        gains=sel.gains,
        x=np.asarray(sel.x),
        true_cost_before=prog.true_before,
        true_cost_after=sel.after,
        improved=sel.improved,
        best_step=sel.best_step,
        history=RefineHistory(*(loop.hist[i, :n_run].copy() for i in range(5))),
        y=np.asarray(loop.y),
        opt_state=loop.opt_state,
        n_steps_run=n_run,
        message=message,
        compile_time_s=prog.compile_time_s,
        run_time_s=run_time_s,
        noise_floor=sel.floor,
        validation_cost_before=prog.val_before,
        validation_cost_after=sel.val_after,
        criterion="training" if not validated else "validation",
        gradient=prog.choice.gradient,
        gradient_cosine=prog.choice.cosine,
        gradient_reason=prog.choice.reason,
        parametrization=prog.ev.param,
        optimizer=prog.kind,
    )
