"""Gradient-safe elementary functions used by the control laws.

`|x|^a` with `0 < a < 1` has an infinite derivative at `x = 0`, and naive JAX returns NaN
there (`0 * inf`). The "double where" trick (equinox docs, "NaN discipline") evaluates the power
only on a safe argument, so both the value and every gradient stay finite.
"""

from __future__ import annotations

import jax.numpy as jnp


def safe_abs_pow(x, a):
    """`|x|^a`, with value 0 and gradient 0 at `x = 0` (finite for every `a > 0`).

    Args:
      x: array, any shape.
      a: exponent > 0, broadcastable to `x`.

    Returns:
      `|x|^a`, same shape as `x`.
    """
    ax = jnp.abs(x)
    # Smallest normal number: below it `ax**(a-1)` can overflow in float32 even though the
    # value is effectively 0.
    tiny = jnp.finfo(jnp.result_type(ax)).tiny
    positive = ax > tiny
    safe = jnp.where(positive, ax, 1.0)
    # exp(a log|x|) rather than `safe**a`: XLA:CPU's `power` also handles negative bases and
    # integer exponents and costs ~4.6x `exp(a log x)` per element (float32, measured in
    # docs/performance.md); the base is positive here. Same value to ~1 ulp per |a log x|.
    return jnp.where(positive, jnp.exp(a * jnp.log(safe)), 0.0)


def safe_abs_pow_pair(x, a, b):
    """`(|x|^a, |x|^b)` sharing one `log|x|` (both gradient-safe at 0, as `safe_abs_pow`).

    Args:
      x: array, any shape.
      a, b: exponents > 0, broadcastable to `x`.
    """
    ax = jnp.abs(x)
    tiny = jnp.finfo(jnp.result_type(ax)).tiny
    positive = ax > tiny
    log_ax = jnp.log(jnp.where(positive, ax, 1.0))
    return (
        jnp.where(positive, jnp.exp(a * log_ax), 0.0),
        jnp.where(positive, jnp.exp(b * log_ax), 0.0),
    )


def sig(x, a):
    """`sig(x)^a = |x|^a sign(x)` (paper eq. 16 notation), gradient-safe at 0.

    Args:
      x: array, any shape.
      a: exponent > 0.

    Returns:
      array like `x`.
    """
    return safe_abs_pow(x, a) * jnp.sign(x)


def smooth_sign(x, width):
    """`tanh(x / width)` for `width > 0`, the exact `sign(x)` for `width == 0`.

    The boundary-layer width is data (a gain), so it can be annealed during refinement.

    Args:
      x: array, any shape.
      width: boundary-layer width >= 0, broadcastable to `x`.
    """
    smooth = width > 0
    safe_width = jnp.where(smooth, width, 1.0)
    return jnp.where(smooth, jnp.tanh(x / safe_width), jnp.sign(x))


def sat(x):
    """Saturation `clip(x, -1, 1)` (the classical boundary-layer switching function)."""
    return jnp.clip(x, -1.0, 1.0)


def solve_spd(a, b):
    """`a^-1 b` for a symmetric positive definite `a` (n, n), `b` (n,), by unrolled Cholesky.

    `a = L L^T`, `L_jj = sqrt(a_jj - sum_k L_jk^2)`, `L_ij = (a_ij - sum_k L_ik L_jk) / L_jj`, then
    forward and back substitution: all elementwise on scalars (n static), so it fuses into the
    caller's kernel where a LAPACK call would not. n = 1 is `b / a`.
    """
    n = a.shape[-1]
    if n == 1:
        return b / a[..., 0]
    low = [[None] * n for _ in range(n)]
    for j in range(n):
        low[j][j] = jnp.sqrt(a[j, j] - sum(low[j][k] ** 2 for k in range(j)))
        for i in range(j + 1, n):
            low[i][j] = (a[i, j] - sum(low[i][k] * low[j][k] for k in range(j))) / low[j][j]
    y = []
    for i in range(n):
        y.append((b[i] - sum(low[i][k] * y[k] for k in range(i))) / low[i][i])
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(low[k][i] * x[k] for k in range(i + 1, n))) / low[i][i]
    return jnp.stack(x)
