"""Several starts of the fit in one vmapped program: `Solver(starts=..., key=...)`.

The start values (physical part of `z`; the initial states as single shooting's) are drawn
(`draw`) or given, then every start runs the same Levenberg–Marquardt as `identify.lm` (the
same step, box projection, gain ratio, Nielsen damping and stopping rules) written as a
`lax.while_loop` on device, `jax.vmap`-ed over the starts and compiled once: one program for
all runs. A run evaluates the Jacobian at each trial point (under vmap both branches of an
accept/refuse would be computed anyway), so a refused step costs one Jacobian here where the
host loop pays one residual. `identify` then takes the best run (lowest cost among the
converged ones, else the lowest) and finishes it with the host loop (`lm.solve`: its history,
message and the covariance at that point); the others are summarised in `ident.starts`.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from . import parameters
from .lm import Options

__all__ = ["draw", "run", "summary"]


def draw(lay: parameters.Layout, z_start, lower, upper, n: int, key, spread: float):
    """(n, n_physical) start values of the physical part of `z`: row 0 is `z_start`, the others
    uniform in the box where it is finite (in `z`: log-uniform for positive fields), else
    around the start (`z + spread N(0, 1)` for log fields, `z + spread max(|z|, 1) N(0, 1)`)."""
    p = lay.n_physical
    z_start = np.asarray(z_start[:p], float)
    lo, hi = np.asarray(lower[:p]), np.asarray(upper[:p])
    k1, k2 = jax.random.split(key)
    u = np.asarray(jax.random.uniform(k1, (n - 1, p)))
    g = np.asarray(jax.random.normal(k2, (n - 1, p)))
    log = np.concatenate([np.full(b.size, b.log) for b in lay.blocks]) if p else np.zeros(0)
    width = np.where(log, 1.0, np.maximum(np.abs(z_start), 1.0))
    around = np.clip(z_start + spread * width * g, lo, hi)
    boxed = np.isfinite(lo) & np.isfinite(hi)
    inside = np.where(boxed, lo + u * np.where(boxed, hi - lo, 0.0), around)
    return np.concatenate([z_start[None], inside], axis=0)


def _step(jac, options, lower, upper, carry):
    """One LM iteration of `identify.lm.solve` on device (see its docstring)."""
    z, J, r, cost, lam, nu, d, it, done, conv, code = carry
    A, g = J.T @ J, J.T @ r
    d = jnp.maximum(d, jnp.diag(A))
    d = jnp.maximum(d, 1e-12 * jnp.max(d))
    cosine = jnp.abs(g) / (
        jnp.sqrt(jnp.maximum(jnp.diag(A), 1e-300)) * jnp.maximum(jnp.sqrt(2 * cost), 1e-300)
    )
    orth = jnp.max(cosine) <= options["gtol"]
    dz = -jnp.linalg.solve(A + lam * jnp.diag(d), g)
    ok = jnp.all(jnp.isfinite(dz))
    z_new = jnp.clip(z + jnp.where(ok, dz, 0.0), lower, upper)
    step = z_new - z
    J_new, r_new = jac(z_new)
    finite = jnp.all(jnp.isfinite(r_new)) & jnp.all(jnp.isfinite(J_new))
    cost_new = jnp.where(finite, 0.5 * jnp.sum(jnp.where(finite, r_new, 0.0) ** 2), jnp.inf)
    predicted = -(g @ step + 0.5 * step @ A @ step)
    rho = jnp.where(predicted > 0, (cost - cost_new) / jnp.where(predicted > 0, predicted, 1), -1)
    accept = ok & (rho > 1e-4) & ~orth
    small_step = jnp.linalg.norm(step) <= options["xtol"] * (jnp.linalg.norm(z) + options["xtol"])
    small_gain = cost - cost_new <= options["ftol"] * cost
    lam_acc = lam * jnp.maximum(options["shrink"], 1 - (2 * rho - 1) ** 3)
    lam_rej = lam * nu
    exhausted = ~accept & ~orth & (lam_rej > 1e16)
    stop = orth | (accept & (small_step | small_gain)) | exhausted
    pick = lambda a, b: jnp.where(accept, a, b)  # noqa: E731
    code_new = jnp.where(orth, 1, jnp.where(accept & small_gain, 2, jnp.where(accept, 3, 4)))
    return (
        pick(z_new, z),
        pick(J_new, J),
        pick(r_new, r),
        pick(cost_new, cost),
        jnp.where(orth, lam, pick(lam_acc, lam_rej)),
        jnp.where(accept, 2.0, nu * 2),
        d,
        it + 1,
        stop,
        stop,
        jnp.where(stop, code_new, code),
    )


@functools.lru_cache(maxsize=16)
def _program(jac_fn):
    """`jit(vmap(LM))` over the starts for this compiled `jac_fn(z, plant, data, *extra)`."""

    def one(z0, lower, upper, options, plant, data, extra):
        def jac(z):
            return jac_fn(z, plant, data, *extra)

        z0 = jnp.clip(z0, lower, upper)
        J, r = jac(z0)
        d = jnp.maximum(jnp.einsum("ij,ij->j", J, J), 1e-300)
        cost = 0.5 * jnp.sum(r**2)
        carry = (z0, J, r, cost, options["lambda0"], 2.0, d, 0, False, False, 0)

        def cond(c):
            return ~c[8] & (c[7] < options["max_iterations"])

        out = jax.lax.while_loop(cond, lambda c: _step(jac, options, lower, upper, c), carry)
        return out[0], out[3], out[9], out[7]

    return jax.jit(jax.vmap(one, (0, None, None, None, None, None, None)))


def run(jac_fn, Z0, lower, upper, options: Options, plant, data, extra=()):
    """All starts `Z0` (k, P) at once: `(z (k, P), cost (k,), converged (k,), iterations (k,))`."""
    opts = {
        "max_iterations": jnp.asarray(options.max_iterations),
        **{f: jnp.asarray(float(getattr(options, f))) for f in
           ("ftol", "xtol", "gtol", "lambda0", "shrink")},
    }  # fmt: skip
    out = _program(jac_fn)(
        jnp.asarray(Z0), jnp.asarray(lower), jnp.asarray(upper), opts, plant, data, tuple(extra)
    )
    return tuple(np.asarray(a) for a in out)


def best(cost, converged) -> int:
    """The index of the lowest cost among the converged runs (all runs if none converged)."""
    cost = np.where(np.isfinite(cost), cost, np.inf)
    pool = np.where(converged, cost, np.inf) if np.any(converged & np.isfinite(cost)) else cost
    return int(np.argmin(pool))


def summary(lay, Z0, z, cost, converged, iterations, chosen: int) -> tuple:
    """Per start: `{"start", "value", "cost", "converged", "iterations", "best"}` (physical
    values, log undone, in `lay.labels()` order)."""
    p = lay.n_physical
    log = np.concatenate([np.full(b.size, b.log) for b in lay.blocks]) if p else np.zeros(0)

    def phys(v):
        return np.where(log, np.exp(v[:p]), v[:p]).tolist()

    return tuple(
        {
            "start": phys(Z0[i]),
            "value": phys(z[i]),
            "cost": float(cost[i]),
            "converged": bool(converged[i]),
            "iterations": int(iterations[i]),
            "best": i == chosen,
        }
        for i in range(len(cost))
    )
