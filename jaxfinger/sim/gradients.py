"""Gradients of a rollout cost: forward mode for few parameters, reverse mode for many.

A rollout is a `lax.scan` of thousands of small steps. Its forward pass runs as one kernel on
XLA:CPU's small-loop path; reverse mode adds a second, backward loop that reads each step's
stored residuals and falls off that path, so on a CPU a one-rollout `jax.value_and_grad` costs
tens to hundreds of forward passes (docs/performance.md, "Gradients"). Forward mode needs no
stored trajectory: the k directional derivatives of `k` parameters are k tangents pushed
through one forward scan, batched with `vmap`, which vectorises across them. For a few gains
this costs about two forward passes.

    vg = jf.value_and_grad(cost)            # forward mode up to FORWARD_MAX_LANES parameters
    value, grad = vg(gains, plant, scenario)
    vg = jf.value_and_grad(cost, batch=8)   # a cost over 8 rollouts: k x 8 tangent lanes

Forward mode's cost grows with `k x B` (k differentiated numbers, `B` rollouts inside the cost);
reverse mode's stays a fixed multiple of the `B`-rollout forward pass.

The gradient is exact in both modes (the same derivative, summed in another order: they agree
to float rounding, tests/test_gradients.py).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

__all__ = ["FORWARD_MAX_LANES", "MODES", "forward_value_and_grad", "value_and_grad"]

#: `mode="auto"` takes forward mode while `k x batch` (differentiated numbers times rollouts in
#: the cost) is at most this. Measured (`benchmarks/gradient_modes.py`, float64, 1 s,
#: docs/performance.md "Gradients"): forward mode is 1.3-2.5x cheaper than reverse mode at
#: 3 x 1 to 3 x 8 (`finger`, `finger3`); from 9 x 4 on `finger3` reverse mode is level or up to
#: 1.15x cheaper (12 x 8), and at 7 x 64 on `finger` 1.2x.
FORWARD_MAX_LANES = 24
MODES = ("auto", "forward", "reverse")


def forward_value_and_grad(f: Callable, argnums: int = 0) -> Callable:
    """`(f(*args), df/dargs[argnums])` by forward mode: one `jvp` per parameter, vmapped.

    Args:
      f: scalar function; argument `argnums` is a pytree of floating arrays (e.g. gains).
      argnums: the argument to differentiate (an int).

    Returns:
      `vg(*args) -> (value (), grad like args[argnums])`. Cost: one forward pass batched over
      `n` tangents, `n` the number of scalars in `args[argnums]`.
    """
    if not isinstance(argnums, int):
        raise TypeError(f"argnums must be an int, got {argnums!r}")

    def vg(*args):
        flat, unravel = ravel_pytree(args[argnums])

        def along(tangent):
            def g(z):
                return f(*args[:argnums], unravel(z), *args[argnums + 1 :])

            return jax.jvp(g, (flat,), (tangent,))

        values, slopes = jax.vmap(along)(jnp.eye(flat.size, dtype=flat.dtype))
        return values[0], unravel(slopes)

    return vg


def value_and_grad(f: Callable, argnums: int = 0, mode: str = "auto", batch: int = 1) -> Callable:
    """`jax.value_and_grad(f, argnums)` that takes forward mode when it is cheaper.

    Args:
      f: scalar function of pytrees.
      argnums: the argument to differentiate (an int).
      mode: "forward", "reverse" (`jax.value_and_grad`), or "auto": forward while
        `k x batch <= FORWARD_MAX_LANES`, `k` the scalars in `args[argnums]` (a static shape,
        decided at trace time).
      batch: rollouts one call of `f` runs (e.g. the seeds of a robust cost); only "auto"
        reads it.

    Returns:
      `vg(*args) -> (value, grad)`, traceable (jit, vmap).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if isinstance(batch, bool) or not (isinstance(batch, int) and batch >= 1):
        raise ValueError(f"batch must be an integer >= 1, got {batch!r}")
    forward = forward_value_and_grad(f, argnums)
    reverse = jax.value_and_grad(f, argnums)
    if mode == "forward":
        return forward
    if mode == "reverse":
        return reverse

    def vg(*args):
        size = sum(jnp.size(leaf) for leaf in jax.tree.leaves(args[argnums]))
        return (forward if size * batch <= FORWARD_MAX_LANES else reverse)(*args)

    return vg
