"""The compiled pieces of refinement: the loss of `y`, its gradient (autodiff or Gaussian-
smoothed), one jitted Adam-like step and one L-BFGS step (same signature, compiled once per
cost, space, optimiser and smoothing gain), the start's gradient probe, and the true cost.
Imports optax.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from ..sim.batch import ScenarioBatch, batch_size
from ..sim.gradients import value_and_grad
from . import smoothing as smoothing_lib
from .reparam import _from_y
from .space import SearchSpace, to_gains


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


class TrueCost(NamedTuple):
    """The true, unsmoothed cost of an iterate, on the training data and on the validation
    data, each one call of the compiled `_true_cost_x` (the program that gave the start's)."""

    true_cost_x: Callable  # `_true_cost_x` with its cost and space bound
    space: SearchSpace
    param: str
    base: Any
    data: tuple
    validation: tuple | None

    def x_of(self, y):
        """The gains' coordinates of the iterate `y` (eager)."""
        return _from_y(self.space, y, self.param)

    def training(self, x) -> float:
        return float(self.true_cost_x(x, self.base, self.data))

    def on_validation(self, x) -> float:
        """On the validation data (NaN without)."""
        if self.validation is None:
            return float("nan")
        return float(self.true_cost_x(x, self.base, self.validation))

    def selection(self, x) -> float:
        """On what selects the best iterate: the validation data if any, else the training."""
        return float(
            self.true_cost_x(
                x, self.base, self.data if self.validation is None else self.validation
            )
        )
