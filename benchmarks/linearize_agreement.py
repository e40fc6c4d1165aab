"""Agreement figures of `jf.linearize` (imported by `benchmarks/margins.py`, float64).

For a plant at posture `q` and a controller (Table 1 gains):

- `open_fd_A`, `open_fd_B`: max |autodiff - central differences| / max |entry| of the open-loop
  `A`, `B` (steps 1e-6 max(|x|, 1)); the differences are of the rollout's own step map for a
  tendon plant (`tendon_rollout.open_loop`), of `linearize.plant_step` for a joint plant;
- `open_control_A`, `open_control_B`: the same against python-control's `linearize` of that map
  (`eps = 1e-6`; null without python-control);
- `closed_fd_A`: the closed loop's `A` against central differences of its step map (the scan
  body of `tendon_rollout.closed_loop` with a constant reference; `linearize.closed_loop_step`);
- `decay_error`: max |nonlinear - A^k dx0| / max |nonlinear| over 400 periods after a 10 urad
  perturbation of `q`, and `decay_rate`, `pole_modulus`: the measured rate of the dominant modal
  coordinate (periods 100 to 400) and the modulus of that pole.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

import jaxfinger as jf
from jaxfinger.dynamics import models, tendons
from jaxfinger.sim import linearize as lin
from jaxfinger.sim import scenarios, tendon_rollout


def _central(f, x, eps):
    cols = []
    for i in range(x.size):
        dx = np.zeros(x.size)
        dx[i] = eps[i]
        cols.append((np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * eps[i]))
    return np.stack(cols, axis=1)


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(a)))


def _open_map(plant, cfg, q):
    act = lin.actuated(plant, cfg)
    _, unravel = ravel_pytree(act.keep(act.rest(jnp.full(jf.plants.n_joints(plant), q))))
    if models.is_tendon(plant):
        n, m = plant.routing.shape
        sizes = np.cumsum([n, n, m])

        def f(x, u):
            st = tendons.TendonState(*np.split(np.asarray(x), sizes))
            states, _ = tendon_rollout.open_loop(
                plant, st, jnp.asarray(u)[None], cfg.dt, cfg.substeps, cfg.integrator
            )
            return np.concatenate([np.asarray(a[-1]) for a in states])

        return f
    step = jax.jit(lambda x, u: ravel_pytree(act.keep(act.step(act.full(unravel(x)), u)))[0])
    return lambda x, u: np.asarray(step(jnp.asarray(x), jnp.asarray(u)))


def _closed_map(plant, cfg, ctrl, gains, q):
    n = jf.plants.n_joints(plant)
    qv = jnp.full(n, q)
    if models.is_tendon(plant):
        scen = scenarios.scenario(reference=scenarios.Reference(offset=q))
        carry0, body, _ = tendon_rollout.closed_loop(plant, ctrl, gains, scen, cfg)
        _, unravel = ravel_pytree((tuple(carry0.state), carry0.ctrl_state))

        def f(x):
            parts, cs = unravel(x)
            new, _ = body(carry0._replace(state=tendons.TendonState(*parts), ctrl_state=cs), 0)
            return ravel_pytree((tuple(new.state), new.ctrl_state))[0]

        return jax.jit(f)
    act = lin.actuated(plant, cfg)
    ps0, cs0, _ = lin.equilibrium(plant, ctrl, gains, qv, cfg)
    _, unravel = ravel_pytree((act.keep(ps0), cs0))
    step = lin.closed_loop_step(plant, ctrl, gains, qv, cfg)

    def f(x):
        parts, cs = unravel(x)
        ps1, cs1, _ = step(act.full(parts), cs, jnp.zeros(n))
        return ravel_pytree((act.keep(ps1), cs1))[0]

    return jax.jit(f)


def agreement(plant, controller: str, q: float) -> dict:
    """The figures of the module docstring for `plant` (one joint) at `q` rad."""
    cfg = lin.resolve_config(plant)
    out = {}
    m = jf.linearize(plant, at=q)
    f = _open_map(plant, cfg, q)
    eps = 1e-6 * np.maximum(np.abs(m.x0), 1.0)
    out["open_fixed_point"] = float(np.max(np.abs(f(m.x0, m.u0) - m.x0)))
    out["open_fd_A"] = _rel(m.A, _central(lambda x: f(x, m.u0), m.x0, eps))
    out["open_fd_B"] = _rel(m.B, _central(lambda u: f(m.x0, u), m.u0, [1e-6] * m.u0.size))
    try:
        import control

        sys_nl = control.nlsys(
            lambda t, x, u, params: f(x, u), lambda t, x, u, params: x[:1],
            states=m.x0.size, inputs=m.u0.size, outputs=1, dt=cfg.dt,
        )  # fmt: skip
        theirs = control.linearize(sys_nl, m.x0, m.u0, eps=1e-6)
        out["open_control_A"] = _rel(m.A, np.asarray(theirs.A))
        out["open_control_B"] = _rel(m.B, np.asarray(theirs.B))
    except ImportError:
        out["open_control_A"] = out["open_control_B"] = None
    ctrl = jf.controllers.get(controller)
    gains = jax.tree_util.tree_map(jnp.asarray, ctrl.default_gains)
    cl = jf.linearize(plant, ctrl, gains, at=q)
    g = _closed_map(plant, cfg, ctrl, gains, q)
    x_eq = jnp.asarray(cl.x0)
    out["closed_fixed_point"] = float(np.max(np.abs(np.asarray(g(x_eq)) - cl.x0)))
    eps = 1e-6 * np.maximum(np.abs(cl.x0), 1.0)
    out["closed_fd_A"] = _rel(cl.A, _central(lambda x: g(jnp.asarray(x)), cl.x0, eps))
    z, v = np.linalg.eig(cl.A)
    i = int(np.argmax(np.abs(z)))
    dx0 = np.zeros(cl.x0.size)
    dx0[0] = 1e-5

    def step(x, _):
        x1 = g(x)
        return x1, x1 - x_eq

    _, dx = jax.lax.scan(step, x_eq + dx0, None, length=400)
    dx = np.asarray(dx)
    linear = [dx0]
    for _ in range(400):
        linear.append(cl.A @ linear[-1])
    out["decay_error"] = float(np.max(np.abs(dx - np.asarray(linear[1:]))) / np.max(np.abs(dx)))
    modal = np.abs(np.linalg.solve(v, dx.T)[i])
    out["decay_rate"] = float((modal[-1] / modal[99]) ** (1 / 300))
    out["pole_modulus"] = float(abs(z[i]))
    return out
