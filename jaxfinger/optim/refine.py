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
"""

from __future__ import annotations

import functools
import math
import os
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..io import checkpoint as checkpoint_lib
from ..io import progress as progress_lib
from ..sim.batch import ScenarioBatch, batch_size
from ..sim.cost import BoundCost
from ..sim.gradients import value_and_grad
from . import driver
from . import holdout as holdout_lib
from . import smoothing as smoothing_lib
from .space import (
    SearchSpace,
    as_float_gains,
    check_inside,
    from_gains,
    to_gains,
    to_internal,
    to_user,
)

__all__ = [
    "DEFAULT_LEARNING_RATE",
    "DEFAULT_OPTIMIZER",
    "LBFGS",
    "OPTIMIZERS",
    "RefineHistory",
    "RefineResult",
    "Smoothing",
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

#: Adam in the logit space, its learning rate data (`optax.inject_hyperparams`): one compiled
#: step serves every learning rate. Default rate 1e-2 (about 1 % of a box per step at its
#: centre).
DEFAULT_OPTIMIZER = optax.inject_hyperparams(optax.adam)(learning_rate=1e-2)
DEFAULT_LEARNING_RATE = 1e-2

#: L-BFGS (memory 10) with optax's zoom line search (strong Wolfe, at most 20 trial steps,
#: first trial step 1): for smooth costs. Each refinement step is one L-BFGS update, its line
#: search evaluating value and gradient at every trial point.
LBFGS = optax.lbfgs(
    memory_size=10,
    linesearch=optax.scale_by_zoom_linesearch(
        max_linesearch_steps=20, initial_guess_strategy="one"
    ),
)

#: Optimizer names `refine(optimizer=...)` accepts besides an optax transformation.
OPTIMIZERS = ("adam", "lbfgs")

# Start points on (or within EDGE of) a box face are pulled inside: logit(0) is -inf.
_EDGE = 1e-6
_CHECKPOINT_FORMAT = "jaxfinger.refine/2"  # /2: a fifth history row (validation cost)


class Smoothing(NamedTuple):
    """Anneal one gain from `start` to its true value (the value in `gains0`) over the steps.

    Step `k` of `n_steps` uses, with `n_a = max(1, round(fraction n_steps))` and `u = k / n_a`:
    `"linear"`: `start + (true - start) u`; `"geometric"`: `start (floor/start)^u`, with
    `floor = max(true, 1e-3 start)`; and the true value for `k >= n_a`.
    """

    gain: str = "phi"  # name of the gain (NFTSM, NA-SMC: the reaching boundary layer, rad)
    start: float = 0.01  # initial value (for phi: a boundary-layer width in units of s)
    fraction: float = 0.7  # fraction of the steps spent annealing
    kind: str = "geometric"  # "linear" or "geometric"


def smoothing_value(smoothing: Smoothing, true_value: float, step: int, n_steps: int) -> float:
    """The smoothed gain's value at `step` (host-side; passed to the jitted step as data)."""
    n_anneal = max(1, int(round(smoothing.fraction * n_steps)))
    if step >= n_anneal:
        return float(true_value)
    u = step / n_anneal
    if smoothing.kind == "linear":
        return float(smoothing.start + (true_value - smoothing.start) * u)
    floor = max(float(true_value), 1e-3 * smoothing.start)
    return float(smoothing.start * (floor / smoothing.start) ** u)


class RefineHistory(NamedTuple):
    """Per step `k` (leading axis), values at the iterate before update `k`."""

    cost: np.ndarray  # (n,) the optimised (smoothed) cost
    true_cost: np.ndarray  # (n,) the true, unsmoothed cost
    grad_norm: np.ndarray  # (n,) |d cost / d y|, unconstrained space
    smoothing: np.ndarray  # (n,) value of the smoothed gain (NaN: no smoothing)
    validation_cost: np.ndarray | None = None  # (n,) true cost on the validation data (NaN: none)


class RefineResult(NamedTuple):
    """Result of `refine`. Costs are Python floats; `true_cost_after <= true_cost_before`."""

    gains: Any  # the best gains by true cost (the start itself if nothing beat it)
    x: np.ndarray  # (dim,) their tuned coordinates
    true_cost_before: float  # true cost of gains0
    true_cost_after: float  # true cost of `gains`, same compiled program as the one before
    improved: bool
    best_step: int  # -1: the start; k: the iterate before update k (n_steps: the last iterate)
    history: RefineHistory
    y: np.ndarray  # (dim,) last unconstrained iterate (to continue)
    opt_state: Any  # optimiser state after the last step
    n_steps_run: int
    message: str  # what happened, in words
    compile_time_s: float
    run_time_s: float
    noise_floor: float = 0.0  # the decrease `improved` had to exceed (cost units)
    validation_cost_before: float = float("nan")  # on `validation` (NaN: no validation data)
    validation_cost_after: float = float("nan")
    criterion: str = "training"  # what selected the iterate: "training" or "validation"
    gradient: str = "autodiff"  # the gradient used: "autodiff" or "smoothed"
    gradient_cosine: float = float("nan")  # cos(autodiff, smoothed) at the start ("auto" only)
    gradient_reason: str = ""  # why that gradient
    parametrization: str = "logit"  # "logit" (saturating) or "box" (projected steps)
    optimizer: str = "adam"  # "adam", "lbfgs" or "custom" (an optax transformation passed in)


# --- reparametrisation ---------------------------------------------------------------------------


def _internal_box(space: SearchSpace):
    """The box in search coordinates, host-side NumPy (constants of the compiled step)."""
    log = np.asarray(space.log, dtype=bool)
    lo, hi = np.asarray(space.lower, dtype=float), np.asarray(space.upper, dtype=float)
    lo_z = np.where(log, np.log10(np.where(log, lo, 1.0)), lo)
    hi_z = np.where(log, np.log10(np.where(log, hi, 1.0)), hi)
    return lo_z, hi_z, log


def to_unconstrained(space: SearchSpace, x):
    """`y = logit(u)` (dim,) of gains `x` (dim,) inside the box (faces pulled in by 1e-6)."""
    lo_z, hi_z, log = _internal_box(space)
    z = to_internal(jnp.asarray(x), log)
    u = jnp.clip((z - lo_z) / (hi_z - lo_z), _EDGE, 1.0 - _EDGE)
    return jnp.log(u) - jnp.log1p(-u)


def from_unconstrained(space: SearchSpace, y):
    """Gains `x` (dim,) of an unconstrained `y` (dim,): always inside `[lower, upper]`."""
    lo_z, hi_z, log = _internal_box(space)
    y = jnp.asarray(y)
    z = (lo_z + (hi_z - lo_z) * jax.nn.sigmoid(y)).astype(y.dtype)
    return to_user(z, log, np.asarray(space.lower), np.asarray(space.upper)).astype(y.dtype)


#: How refinement keeps the gains in their box: "logit" (y = logit(u), every y inside; the
#: gradient vanishes near a face, so an optimum on a face freezes) or "box" (y = u in [0, 1],
#: projected after every step: moves along a face, leaves it when the gradient says so).
PARAMETRIZATIONS = ("logit", "box")


def to_box(space: SearchSpace, x):
    """`u` (dim,) in [0, 1]: normalised search coordinates of gains `x` (log10 where flagged)."""
    lo_z, hi_z, log = _internal_box(space)
    z = to_internal(jnp.asarray(x), log)
    return jnp.clip((z - lo_z) / (hi_z - lo_z), 0.0, 1.0)


def from_box(space: SearchSpace, u):
    """Gains `x` (dim,) of normalised coordinates `u` (clipped into [0, 1] first)."""
    lo_z, hi_z, log = _internal_box(space)
    u = jnp.clip(jnp.asarray(u), 0.0, 1.0)
    z = (lo_z + (hi_z - lo_z) * u).astype(u.dtype)
    return to_user(z, log, np.asarray(space.lower), np.asarray(space.upper)).astype(u.dtype)


def _to_y(space, x, param):
    return to_box(space, x) if param == "box" else to_unconstrained(space, x)


def _from_y(space, y, param):
    return from_box(space, y) if param == "box" else from_unconstrained(space, y)


def reparametrize(cost: Callable, space: SearchSpace, base_gains, data: tuple = ()) -> Callable:
    """`y -> cost(to_gains(space, from_unconstrained(space, y), base_gains), *data)` (checks)."""

    def f(y):
        return cost(to_gains(space, from_unconstrained(space, y), base_gains), *data)

    return f


# --- the compiled pieces -----------------------------------------------------------------------


def _loss(y, smooth_value, base, data, cost, space, smooth_gain, param="logit"):
    gains = to_gains(space, _from_y(space, y, param), base)
    if smooth_gain is not None:
        gains = gains._replace(**{smooth_gain: smooth_value})
    return cost(gains, *data)


def _sigma_y(y, sigma_u, param):
    """The smoothing scale in `y` of a scale `sigma_u` in `u` (logit: du = u (1 - u) dy)."""
    if param == "box":
        return sigma_u
    u = jax.nn.sigmoid(y)
    return sigma_u / jnp.maximum(u * (1.0 - u), 1e-6)


def _gradient(loss, y, smooth_value, base, data, key, sigma_u, gradient, param, n_pairs):
    if gradient == "smoothed":
        f = lambda yy: loss(yy, smooth_value, base, data)  # noqa: E731
        return smoothing_lib.smoothed_value_and_grad(
            f, y, key, _sigma_y(y, sigma_u, param), n_pairs
        )
    # Forward mode for few tuned coordinates x rollouts (about 2 forward passes), reverse beyond.
    return value_and_grad(loss, batch=_rollouts(data))(y, smooth_value, base, data)


_STATIC = ("cost", "space", "optimizer", "smooth_gain", "param", "gradient", "n_pairs")


@functools.partial(jax.jit, static_argnames=_STATIC)
def _step(
    y,
    opt_state,
    smooth_value,
    base,
    data,
    key,
    sigma_u,
    *,
    cost,
    space,
    optimizer,
    smooth_gain,
    param="logit",
    gradient="autodiff",
    n_pairs=smoothing_lib.DEFAULT_PAIRS,
):
    loss = functools.partial(_loss, cost=cost, space=space, smooth_gain=smooth_gain, param=param)
    value, grad = _gradient(
        loss, y, smooth_value, base, data, key, sigma_u, gradient, param, n_pairs
    )
    if smooth_gain is None and gradient == "autodiff":
        true_value = value
    else:
        true_value = _loss(y, smooth_value, base, data, cost, space, None, param)
    finite = jnp.isfinite(value) & jnp.all(jnp.isfinite(grad))
    # A non-finite gradient (e.g. a diverged rollout, cost inf) must not poison the state.
    safe_grad = jnp.where(finite, grad, 0.0)
    updates, new_state = optimizer.update(safe_grad, opt_state, y)
    moved = optax.apply_updates(y, updates)
    if param == "box":
        moved = jnp.clip(moved, 0.0, 1.0)  # projected step: stays on (and moves along) a face
    new_y = jnp.where(finite, moved, y)
    new_state = jax.tree.map(lambda a, b: jnp.where(finite, a, b), new_state, opt_state)
    return new_y, new_state, value, true_value, jnp.linalg.norm(grad), finite


def _rollouts(data) -> int:
    """Rollouts one cost evaluation runs: the sizes of the `ScenarioBatch`es in `data` (static
    shapes), 1 without one; `jf.value_and_grad` weighs forward mode's tangents by it."""
    sizes = [batch_size(d) for d in data if isinstance(d, ScenarioBatch)]
    return max(1, math.prod(sizes))


def _forward_fn(loss, smooth_value, base, data):
    """`y -> loss(y, ...)` whose reverse-mode derivative `jf.value_and_grad` computes.

    optax's zoom line search differentiates its `value_fn` with `jax.value_and_grad`; this
    `custom_vjp` differentiates with `jf.value_and_grad(mode="auto")`: one forward pass over
    the tuned coordinates where they are few, a backward pass otherwise.
    """

    def f(y):
        return loss(y, smooth_value, base, data)

    @jax.custom_vjp
    def fn(y):
        return f(y)

    def fwd(y):
        return value_and_grad(f, batch=_rollouts(data))(y)

    def bwd(grad, ct):
        return (ct * grad,)

    fn.defvjp(fwd, bwd)
    return fn


@functools.partial(jax.jit, static_argnames=_STATIC)
def _lbfgs_step(
    y,
    opt_state,
    smooth_value,
    base,
    data,
    key,
    sigma_u,
    *,
    cost,
    space,
    optimizer,
    smooth_gain,
    param="logit",
    gradient="autodiff",
    n_pairs=smoothing_lib.DEFAULT_PAIRS,
):
    """One L-BFGS update with its line search; the signature of `_step` (`key`, `sigma_u`,
    `gradient`, `n_pairs` unused: the line search needs the exact, autodiff gradient).

    Box handling: "logit" is unconstrained, L-BFGS as is. "box": the loss reads the gains at
    the projection `clip(y, 0, 1)` (`from_box`), so the line search runs along the projected
    path `P(y + t d)` (its gradient is zero in a coordinate pushed beyond a face), and the
    accepted point is projected; a projection that moved `y` voids the line search's stored
    value, so the next step evaluates the cost at the projected point.
    """
    loss = functools.partial(_loss, cost=cost, space=space, smooth_gain=smooth_gain, param=param)
    fn = _forward_fn(loss, smooth_value, base, data)
    # The line search's last trial is the new iterate: its value and gradient are reused.
    value, grad = optax.value_and_grad_from_state(fn)(y, state=opt_state)
    if smooth_gain is None:
        true_value = value
    else:
        true_value = _loss(y, smooth_value, base, data, cost, space, None, param)
    finite = jnp.isfinite(value) & jnp.all(jnp.isfinite(grad))
    safe_grad = jnp.where(finite, grad, 0.0)
    updates, new_state = optimizer.update(
        safe_grad, opt_state, y, value=jnp.where(finite, value, 0.0), grad=safe_grad, value_fn=fn
    )
    moved = optax.apply_updates(y, updates)
    stale = jnp.asarray(smooth_gain is not None)  # an annealed gain changes the cost each step
    if param == "box":
        projected = jnp.clip(moved, 0.0, 1.0)
        stale = stale | jnp.any(projected != moved)
        moved = projected
    value_new = optax.tree.get(new_state, "value")
    new_state = optax.tree.set(new_state, value=jnp.where(stale, jnp.inf, value_new))
    finite = finite & jnp.all(jnp.isfinite(moved))
    new_y = jnp.where(finite, moved, y)
    new_state = jax.tree.map(lambda a, b: jnp.where(finite, a, b), new_state, opt_state)
    return new_y, new_state, value, true_value, jnp.linalg.norm(grad), finite


def check_optimizer(optimizer, learning_rate=None, gradient: str = "autodiff") -> str:
    """Validate `refine`'s `optimizer`; its kind: "adam" (None or "adam"), "lbfgs", "custom".

    Raises:
      ValueError: an unknown name, a learning rate with a custom optax optimizer, or
        `gradient="smoothed"` with L-BFGS.
    """
    if optimizer is None or (isinstance(optimizer, str) and optimizer == "adam"):
        return "adam"
    if isinstance(optimizer, str):
        if optimizer == "lbfgs":
            if gradient == "smoothed":
                raise ValueError(
                    "gradient='smoothed' does not work with optimizer='lbfgs' (its line search "
                    "needs the exact gradient); use 'autodiff' or 'auto' (Adam where smoothed)"
                )
            return "lbfgs"
        raise ValueError(
            f"optimizer must be one of {list(OPTIMIZERS)} or an optax GradientTransformation, "
            f"got {optimizer!r}"
        )
    if not (hasattr(optimizer, "init") and hasattr(optimizer, "update")):
        raise ValueError(
            f"optimizer must be one of {list(OPTIMIZERS)} or an optax GradientTransformation, "
            f"got {type(optimizer).__name__}"
        )
    if learning_rate is not None:
        raise ValueError("learning_rate sets the default optimizer's rate; not with optimizer")
    return "custom"


@functools.partial(jax.jit, static_argnames=("cost", "space", "smooth_gain", "param", "n_pairs"))
def _probe(y, smooth_value, base, data, key, sigma_u, *, cost, space, smooth_gain, param, n_pairs):
    """Both gradient estimates at `y` (autodiff, smoothed) for `choose_gradient`."""
    loss = functools.partial(_loss, cost=cost, space=space, smooth_gain=smooth_gain, param=param)
    _, g_ad = value_and_grad(loss, batch=_rollouts(data))(y, smooth_value, base, data)
    _, g_s = _gradient(loss, y, smooth_value, base, data, key, sigma_u, "smoothed", param, n_pairs)
    return g_ad, g_s


@functools.partial(jax.jit, static_argnames=("cost", "space"))
def _true_cost_x(x, base, data, *, cost, space):
    return cost(to_gains(space, x, base), *data)


class _RefineProgress(progress_lib.Progress):
    """The PSO progress line, labelled for refinement (best and current true cost)."""

    def line(self, iteration: int, best: float, mean: float) -> str:
        return super().line(iteration, best, mean).replace("  mean ", "  current ", 1)


# --- refine --------------------------------------------------------------------------------------


def refine(
    cost: Callable,
    gains0,
    space: SearchSpace,
    *,
    data: tuple = (),
    optimizer: optax.GradientTransformation | None = None,
    learning_rate: float | None = None,
    n_steps: int = 100,
    smoothing: Smoothing | None = None,
    progress: bool = False,
    checkpoint_path: str | os.PathLike | None = None,
    checkpoint_every: int | None = None,
    resume: bool = False,
    callback: Callable[[int, dict], Any] | None = None,
    fingerprint: dict | None = None,
    validation: tuple | None = None,
    noise_floor: float | Callable[[Any, Any], float] | None = None,
    parametrization: str = "logit",
    gradient: str = "autodiff",
    smoothing_scale: float = smoothing_lib.DEFAULT_SCALE,
    n_pairs: int = smoothing_lib.DEFAULT_PAIRS,
    key=None,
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
      optimizer: "adam" (or None: `DEFAULT_OPTIMIZER`, Adam with its learning rate as data),
        "lbfgs" (`LBFGS`: L-BFGS with a zoom line search, one update with its line search per
        step, `jf.value_and_grad` gradients; for smooth costs; with `gradient="auto"` choosing the
        smoothed gradient it falls back to Adam, reported in `optimizer`), or any optax
        `GradientTransformation` acting on `y`. L-BFGS and the box: "logit" is unconstrained;
        "box" line-searches along the projected path `clip(y + t d, 0, 1)` and projects the
        accepted point (a projection voids the stored value: the next step re-evaluates).
      learning_rate: Adam's learning rate (default 1e-2; with "lbfgs": its Adam fallback's);
        not with a custom `optimizer`.
      n_steps: gradient steps (>= 1).
      smoothing: optional `Smoothing` schedule of one untuned gain (e.g. `phi`).
      progress: a progress line per step on stderr.
      checkpoint_path: `.npz` file for atomic checkpoints of the iterate, optimiser state, best
        iterate and history (every `checkpoint_every` steps, at the end, on Ctrl-C).
      checkpoint_every: period in steps (None: at the end and on interrupt only).
      resume: continue from `checkpoint_path` when it exists; the result equals the
        uninterrupted run's.
      callback: `callback(steps_done, info)` after each step, `info` a dict of this step's
        `cost`, `true_cost`, `grad_norm`, `best`; raising `KeyboardInterrupt` acts like Ctrl-C.
      fingerprint: optional `{component: digest}` of what defines the problem
        (`jf.io.fingerprint.of`), stored in the checkpoint; resuming with a different component
        is a ValueError naming it.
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
      parametrization: "logit" (default: `y = logit(u)`, saturates on a face) or "box"
        (`y = u` in [0, 1], projected after each step: moves along a face of the box).
      gradient: "autodiff" (default: exact `value_and_grad` through the rollout), "smoothed"
        (antithetic Gaussian smoothing, `jf.optim.smoothing`, `n_pairs` pairs in one vmapped
        batch per step, scale `smoothing_scale` decades for log gains, box fraction for linear
        ones), or "auto": both estimates at the start, autodiff when their cosine is >= 0.5
        (`smoothing.choose_gradient`), reported in `gradient`, `gradient_cosine`.
      key: PRNG key of the smoothed estimates (default `PRNGKey(0)`; step `k` uses
        `fold_in(key, k)`, so a resumed run draws the same perturbations).

    Returns:
      `RefineResult`; without `validation`, `true_cost_after <= true_cost_before` always; with
      it, `validation_cost_after <= validation_cost_before` (the training cost may rise).

    Raises:
      ValueError: bad `n_steps`, a start outside the box, a smoothed gain that is tuned or
        unknown, or a checkpoint from another run.
    """
    if isinstance(cost, BoundCost):
        if data:
            raise ValueError("a BoundCost carries its data; pass data only with a pure cost")
        cost, data = cost.cost, cost.data
    if not isinstance(data, tuple):
        raise ValueError(
            f"data must be a tuple of cost's extra arguments, got {type(data).__name__}"
        )
    kind = check_optimizer(optimizer, learning_rate, gradient)
    learning_rate = DEFAULT_LEARNING_RATE if learning_rate is None else learning_rate
    optimizer = {"adam": DEFAULT_OPTIMIZER, "lbfgs": LBFGS}.get(kind, optimizer)
    if not (isinstance(learning_rate, int | float) and 0 < learning_rate < float("inf")):
        raise ValueError(f"learning_rate must be a finite number > 0, got {learning_rate!r}")
    if not (isinstance(n_steps, int | np.integer) and n_steps >= 1):
        raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
    n_steps = int(n_steps)
    if checkpoint_every is not None and not (
        isinstance(checkpoint_every, int) and checkpoint_every >= 1
    ):
        raise ValueError(
            f"checkpoint_every must be None or an integer >= 1, got {checkpoint_every}"
        )
    if parametrization not in PARAMETRIZATIONS:
        raise ValueError(
            f"parametrization must be one of {list(PARAMETRIZATIONS)}, got {parametrization!r}"
        )
    if gradient not in smoothing_lib.GRADIENTS:
        raise ValueError(
            f"gradient must be one of {list(smoothing_lib.GRADIENTS)}, got {gradient!r}"
        )
    if not (isinstance(smoothing_scale, int | float) and 0 < smoothing_scale < float("inf")):
        raise ValueError(f"smoothing_scale must be a finite number > 0, got {smoothing_scale!r}")
    if isinstance(n_pairs, bool) or not (isinstance(n_pairs, int) and n_pairs >= 1):
        raise ValueError(f"n_pairs must be an integer >= 1, got {n_pairs!r}")
    if resume and checkpoint_path is None:
        raise ValueError("resume=True requires checkpoint_path")
    if checkpoint_path is not None:
        checkpoint_lib.check_path(checkpoint_path)  # a folder in its place fails before any work
    if fingerprint is not None and not isinstance(fingerprint, dict):
        raise ValueError(f"fingerprint must be None or a dict, got {type(fingerprint).__name__}")
    smooth_gain = None
    if smoothing is not None:
        smooth_gain = smoothing.gain
        if smooth_gain not in gains0._fields:
            raise ValueError(
                f"smoothing gain {smooth_gain!r} is not a gain of {type(gains0).__name__} "
                f"({list(gains0._fields)})"
            )
        if smooth_gain in space.gain_names:
            raise ValueError(f"smoothing gain {smooth_gain!r} is also tuned; pick an untuned gain")
        if smoothing.kind not in ("linear", "geometric"):
            raise ValueError(
                f"smoothing.kind must be 'linear' or 'geometric', got {smoothing.kind!r}"
            )
        if not (0.0 < smoothing.fraction <= 1.0):
            raise ValueError(f"smoothing.fraction must be in (0, 1], got {smoothing.fraction}")
        if not smoothing.start > 0:
            raise ValueError(f"smoothing.start must be > 0, got {smoothing.start}")

    dtype = jnp.result_type(float)
    base = as_float_gains(gains0)
    x0 = np.asarray(from_gains(space, base))
    check_inside(space, x0, "refine: start")
    true_smooth = None if smooth_gain is None else float(np.asarray(getattr(base, smooth_gain)))
    param = parametrization
    zo_key = jax.random.PRNGKey(0) if key is None else key
    sigma_u = jnp.asarray(smoothing_lib.scale_in_box(space, smoothing_scale), dtype)

    def schedule(k):
        if smoothing is None:
            return jnp.asarray(np.nan, dtype)  # unused by the step; fixed abstract signature
        return jnp.asarray(smoothing_value(smoothing, true_smooth, k, n_steps), dtype)

    meta = {
        "format": _CHECKPOINT_FORMAT,
        "n_steps": n_steps,
        "space": space.as_dict(),
        "x0": x0.tolist(),
        "smoothing": None if smoothing is None else dict(smoothing._asdict()),
        "dtype": str(np.dtype(dtype)),
        "learning_rate": learning_rate if kind != "custom" else None,
        "validation": validation is not None,
        "parametrization": parametrization,
        "gradient": gradient,
        "smoothing_scale": float(smoothing_scale),
        "n_pairs": int(n_pairs),
    }
    if kind == "lbfgs":
        meta["optimizer"] = kind  # absent for Adam: checkpoints from before L-BFGS still resume
    if fingerprint is not None:
        meta["fingerprint"] = dict(fingerprint)
    # A checkpoint of another run fails before anything is compiled.
    saved_meta = None
    if resume and os.path.exists(checkpoint_path):
        saved_meta = driver.check_resume(checkpoint_path, meta, "refine")
        if saved_meta.get("optimizer", "adam") != meta.get("optimizer", "adam"):
            raise ValueError(
                f"refine checkpoint {os.fspath(checkpoint_path)!r} does not match this run: "
                f"optimizer: checkpoint {saved_meta.get('optimizer', 'adam')!r} vs now "
                f"{meta.get('optimizer', 'adam')!r}; pass the same optimizer or remove the file"
            )
    t0 = time.perf_counter()
    y0 = _to_y(space, jnp.asarray(x0, dtype), param)
    probe_static = dict(cost=cost, space=space, smooth_gain=smooth_gain, param=param)
    if gradient == "auto":
        g_ad, g_s = _probe(
            y0,
            schedule(0),
            base,
            data,
            jax.random.fold_in(zo_key, 0x7072),
            sigma_u,
            n_pairs=int(n_pairs),
            **probe_static,
        )
        choice = smoothing_lib.choose_gradient("auto", g_ad, g_s)
    else:
        choice = smoothing_lib.choose_gradient(gradient, np.nan, np.nan)
    if kind == "lbfgs" and choice.gradient == "smoothed":
        # The cost is rough here (autodiff disagrees with the smoothed gradient): a line search
        # on it is pointless; Adam with the smoothed gradient instead, reported.
        kind, optimizer = "adam", DEFAULT_OPTIMIZER
        choice = choice._replace(reason=choice.reason + "; L-BFGS replaced by Adam (rough cost)")
    step_fn = _lbfgs_step if kind == "lbfgs" else _step
    static = dict(
        cost=cost,
        space=space,
        optimizer=optimizer,
        smooth_gain=smooth_gain,
        param=param,
        gradient=choice.gradient,
        n_pairs=int(n_pairs),
    )
    opt_state = optimizer.init(y0)
    if optimizer is DEFAULT_OPTIMIZER:
        opt_state.hyperparams["learning_rate"] = jnp.asarray(learning_rate, dtype)
    # Strong (not weak) scalar types, as the update returns them: one compilation, not two.
    opt_state = jax.tree.map(lambda a: jnp.asarray(a, dtype=jnp.asarray(a).dtype), opt_state)
    true_cost_x = functools.partial(_true_cost_x, cost=cost, space=space)
    if validation is not None and not isinstance(validation, tuple):
        raise ValueError(
            f"validation must be None or a tuple like data, got {type(validation).__name__}"
        )
    true_before = float(true_cost_x(jnp.asarray(x0, dtype), base, data))
    val_before = (
        float("nan")
        if validation is None
        else float(true_cost_x(jnp.asarray(x0, dtype), base, validation))
    )
    select_before = true_before if validation is None else val_before
    step_fn.lower(y0, opt_state, schedule(0), base, data, zo_key, sigma_u, **static).compile()
    compile_time_s = time.perf_counter() - t0

    hist = np.full((5, n_steps), np.nan)
    y = y0
    best_cost, best_y, best_step = select_before, y0, -1
    start = 0
    message = ""

    def tree(step):
        return {
            "y": y,
            "opt_state": opt_state,
            "best_y": best_y,
            "best_cost": jnp.asarray(best_cost, dtype),
            "best_step": jnp.asarray(best_step, jnp.int32),
            "history": jnp.asarray(hist, dtype),
            "step": jnp.asarray(step, jnp.int32),
        }

    def save(step):
        extra = {"step": step, "stopped": message}
        checkpoint_lib.save(checkpoint_path, tree(step), metadata={**meta, **extra})

    if saved_meta is not None:
        saved = saved_meta
        loaded, _ = checkpoint_lib.load(checkpoint_path, tree(0))
        y, opt_state, best_y = loaded["y"], loaded["opt_state"], loaded["best_y"]
        best_cost = float(loaded["best_cost"])
        best_step = int(loaded["best_step"])
        hist = np.array(loaded["history"], dtype=float)  # writable copy
        start = int(loaded["step"])
        message = saved.get("stopped", "")  # a run stopped on a non-finite step stays stopped

    bar = _RefineProgress(total=n_steps, desc="refine", start=start) if progress else None
    done = start  # steps completed; what a checkpoint records
    last_info: dict = {}

    def step(k: int) -> bool:
        nonlocal y, opt_state, best_cost, best_y, best_step, message, done
        s_val = schedule(k)
        new_y, new_state, value, true_value, gnorm, finite = step_fn(
            y, opt_state, s_val, base, data, jax.random.fold_in(zo_key, k), sigma_u, **static
        )
        value, true_value, gnorm = float(value), float(true_value), float(gnorm)
        val_value = (
            float("nan")
            if validation is None
            else float(true_cost_x(_from_y(space, y, param), base, validation))
        )
        hist[:, k] = (value, true_value, gnorm, float(s_val), val_value)
        select = true_value if validation is None else val_value
        if select < best_cost:  # NaN compares False: never a best
            best_cost, best_y, best_step = select, y, k
        if not bool(finite):
            message = (
                f"stopped at step {k}: non-finite cost or gradient (cost {value:.6g}, "
                f"|grad| {gnorm:.6g}); "
            )
            done = k + 1
            return True
        y, opt_state = new_y, new_state
        done = k + 1
        last_info.update(cost=value, true_cost=true_value, grad_norm=gnorm, best=best_cost)
        return False

    def report(k: int) -> None:
        if bar is not None:
            bar.update(k, best_cost, last_info["true_cost"])
        if callback is not None:
            callback(k, dict(last_info))

    t0 = time.perf_counter()
    try:
        driver.run_loop(
            step,
            start=start,
            stop=n_steps,
            save=None if checkpoint_path is None else lambda: save(done),
            every=checkpoint_every,
            report=report if (progress or callback is not None) else None,
            should_stop=lambda: bool(message),
        )
        if not message:
            # The last iterate has no step of its own: evaluate it too.
            last = float(
                true_cost_x(
                    _from_y(space, y, param), base, data if validation is None else validation
                )
            )
            if last < best_cost:
                best_cost, best_y, best_step = last, y, n_steps
    finally:
        if bar is not None:
            bar.close()
    k = done
    if checkpoint_path is not None:
        save(k)
    run_time_s = time.perf_counter() - t0

    # Recompute the winner with the program that gave `true_before`, so that both reported
    # numbers are comparable to the last bit, and fall back to the start if it is not better.
    floor = 0.0
    rejected = None  # the best iterate's selection cost when the floor rejected it
    val_after = val_before
    if best_step >= 0:
        x_best = _from_y(space, best_y, param)
        after = float(true_cost_x(x_best, base, data))
        if validation is not None:
            val_after = float(true_cost_x(x_best, base, validation))
        select_after = after if validation is None else val_after
        if callable(noise_floor):
            floor = float(noise_floor(gains0, to_gains(space, x_best, base)))
        elif noise_floor is not None:
            floor = float(noise_floor)
        else:
            # Two compiled programs (the step's value_and_grad and the forward pass) evaluated
            # the start: their disagreement is rounding, measured.
            measured = (
                hist[1, 0] - true_before if validation is None and _first_step_ran(hist) else 0.0
            )
            floor = holdout_lib.rounding_floor(select_before, dtype, measured)
        if not (select_before - select_after > floor):
            best_step = -1
            rejected = select_after
    if best_step < 0:
        gains, x_out, after, val_after = gains0, x0, true_before, val_before
    else:
        gains, x_out = to_gains(space, x_best, base), np.asarray(x_best)
    improved = best_step >= 0
    n_run = k
    smoothed = (
        "" if smoothing is None else f" (smoothing {smoothing.gain} from {smoothing.start:g})"
    )
    row = 1 if validation is None else 4
    what = "true cost" if validation is None else "validation cost"
    if improved:
        message += (
            f"true cost {true_before:.6g} -> {after:.6g} "
            f"({100 * (after - true_before) / abs(true_before):+.3g} %)"
            + (
                ""
                if validation is None
                else f", validation cost {val_before:.6g} -> {val_after:.6g} "
                f"({100 * (val_after - val_before) / abs(val_before):+.3g} %)"
            )
            + f", best at step {best_step} of {n_steps}{smoothed}; noise floor {floor:.3g}"
        )
    else:
        finite_hist = hist[row, :n_run][np.isfinite(hist[row, :n_run])]
        lowest = float(np.min(finite_hist)) if finite_hist.size else float("nan")
        if rejected is None:
            message += (
                f"no iterate beat the start's {what} {select_before:.6g} (lowest seen "
                f"{lowest:.6g}){smoothed}; returned the start unchanged"
            )
        else:
            message += (
                f"the best iterate's {what} {rejected:.6g} does not beat the start's "
                f"{select_before:.6g} by more than the noise floor {floor:.3g}{smoothed}; "
                "returned the start unchanged"
            )
    return RefineResult(
        gains=gains,
        x=np.asarray(x_out),
        true_cost_before=true_before,
        true_cost_after=after,
        improved=improved,
        best_step=best_step,
        history=RefineHistory(*(hist[i, :n_run].copy() for i in range(5))),
        y=np.asarray(y),
        opt_state=opt_state,
        n_steps_run=n_run,
        message=message,
        compile_time_s=compile_time_s,
        run_time_s=run_time_s,
        noise_floor=floor,
        validation_cost_before=val_before,
        validation_cost_after=val_after,
        criterion="training" if validation is None else "validation",
        gradient=choice.gradient,
        gradient_cosine=choice.cosine,
        gradient_reason=choice.reason,
        parametrization=param,
        optimizer=kind,
    )


def _first_step_ran(hist: np.ndarray) -> bool:
    """Whether the first step ran and recorded a finite true cost (the measured rounding)."""
    return bool(hist.shape[1] > 0 and np.isfinite(hist[1, 0]))
