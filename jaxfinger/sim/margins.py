"""Control analysis of the sampled closed loop: poles, damping, margins at the actuator, Ms.

    res = jf.sim.margins.analyse(plant, "ndo_pid", at=0.3)
    res.gain_margin, res.phase_margin, res.ms, res.poles, res.damping

Everything here is numpy on the host, from the autodiff linearisations of
`jaxfinger.sim.linearize` about the closed-loop equilibrium at posture `q`:

- the plant `P`: `x+ = Ap x + Bp tau`, measured `y = (q, q') = Cm x` (no feedthrough: the
  controller measures at the start of the period and the torque acts over it); for a tendon
  plant `tau` is the joint-torque command, and `P` includes the tension distribution and the
  motor command (`jaxfinger.sim.tendon_linearize`, every tendon taut);
- the controller `K`: `xc+ = Ac xc + Bc y`, `tau = Cc xc + Dc y` (observer, integrator or RBF
  weights in `xc`), the Jacobian of `controller.step`.

With `z = exp(j w T)` (`T` the control period, `0 < w < pi / T`):

    P(z) = Cm (zI - Ap)^-1 Bp,    K(z) = Cc (zI - Ac)^-1 Bc + Dc,    L(z) = -K(z) P(z)   (n x n)

`L` is the return ratio of the loop broken at the actuator (negative-feedback convention: the
closed loop is stable iff `det(I + L)` encircles the origin correctly, the critical point is
`L = -1`). For one joint:

- gain margins from the phase crossovers `w180` (`L` real and negative): `1 / |L(w180)|`;
  the upper margin is the smallest of them above 1 (the factor the loop gain may grow by;
  `inf` if none), the lower margin the largest below 1 (the factor it may shrink by, where
  the low-frequency loop gain of the observer and integrators is large; 0 if none);
- phase margin `PM = 180 deg + arg L(wc)` at the gain crossover `|L(wc)| = 1` (the smallest);
- sensitivity peak `Ms = max_w |1 / (1 + L)|` (`1/Ms` is the distance of `L` to -1).

For `n` joints, each joint's loop is broken in turn with the others closed (loop-at-a-time
margins): `l_i = -(G_ii + G_io (I - G_oo)^-1 G_oi)` with `G = K P`; `Ms` is the peak of the
largest singular value of `(I + L)^-1`.

Closed-loop poles are the eigenvalues `z_i` of the linearised closed loop's `A`, with the
continuous equivalents `s_i = ln(z_i) / T`: natural frequency `wn = |s_i|` rad/s, damping
`zeta = -Re(s_i) / |s_i|` (poles at `z = 0`, the observer's one-period delays: `wn = inf`,
`zeta = 1`; poles at `z = 1`, neutral directions such as NA-SMC's RBF weights: `zeta = nan`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from ..controllers.base import Nominal, Observation
from ..dynamics import plants
from . import linearize as lin
from .config import SimConfig

__all__ = ["Analysis", "Loop", "analyse", "continuous_poles", "frequency_response", "loop"]


class Loop(NamedTuple):
    """The plant and controller linearised about the closed-loop equilibrium."""

    plant: lin.LinearModel  # input tau (N m), outputs (q, q') (rad, rad/s)
    controller: lin.LinearModel  # inputs (q, q'), output tau
    closed: lin.LinearModel  # their interconnection: `jf.linearize(plant, controller, gains, at=q)`


class Analysis(NamedTuple):
    """Poles and margins of one closed loop (see the module docstring for the definitions)."""

    poles: np.ndarray  # (nx,) complex, discrete closed-loop poles
    wn: np.ndarray  # (nx,) rad/s, natural frequencies of ln(z) / T
    damping: np.ndarray  # (nx,) damping ratios
    spectral_radius: float  # max |z|: < 1 is asymptotically stable
    stable: bool  # spectral_radius < 1 (margins of an unstable loop mean nothing)
    gain_margin: np.ndarray  # (n,) upper: factor > 1 the gain may grow by (inf: none)
    gain_margin_freq: np.ndarray  # (n,) rad/s (nan: none)
    gain_margin_lower: np.ndarray  # (n,) lower: factor < 1 it may shrink by (0: none)
    gain_margin_lower_freq: np.ndarray  # (n,) rad/s (nan: none)
    phase_margin: np.ndarray  # (n,) deg (inf: no gain crossover)
    phase_margin_freq: np.ndarray  # (n,) rad/s
    ms: float  # sensitivity peak
    ms_freq: float  # rad/s
    freq: np.ndarray  # (n_freq,) rad/s, the frequency grid
    loop_gain: np.ndarray  # (n_freq, n) complex, each joint's loop l_i(exp(j w dt))
    dt: float  # s, control period


def loop(plant, controller, gains=None, *, at, config: SimConfig | None = None) -> Loop:
    """Linearise plant and controller separately about the closed-loop equilibrium at `at`."""
    if isinstance(controller, str):
        from ..controllers import get

        controller = get(controller)
    gains = controller.default_gains if gains is None else gains
    lin.check_linearisable(controller, gains)
    cfg = lin.resolve_config(plant, config)
    dtype = jnp.result_type(plant.jbar)
    n = plants.n_joints(plant)
    q = jnp.broadcast_to(jnp.asarray(at, dtype), (n,))
    gains = jax.tree_util.tree_map(lambda g: jnp.asarray(g, dtype), gains)
    ps0, cs0, tau0 = lin.equilibrium(plant, controller, gains, q, cfg)
    act = lin.actuated(plant, cfg)
    xp0, unravel_p = ravel_pytree(act.keep(ps0))
    xc0, unravel_c = ravel_pytree(cs0)
    nominal = Nominal(plant.jbar, plant.torque_limit, jnp.asarray(cfg.dt, dtype))
    zero = jnp.zeros_like(q)

    def f_plant(x, tau):
        return ravel_pytree(act.keep(act.step(act.full(unravel_p(x)), tau)))[0]

    def f_ctrl(xc, y):
        obs = Observation(jnp.zeros((), dtype), y[:n], y[n:], q, zero, zero)
        out, cs1 = controller.step(gains, nominal, unravel_c(xc), obs)
        return ravel_pytree(cs1)[0], out.tau

    ap, bp = jax.jacfwd(f_plant, argnums=(0, 1))(xp0, tau0)
    y0 = jnp.concatenate([ps0.q, ps0.qd])
    (ac, bc), (cc, dc) = jax.jacfwd(f_ctrl, argnums=(0, 1))(xc0, y0)
    cm = np.zeros((2 * n, xp0.size))
    cm[:, : 2 * n] = np.eye(2 * n)
    states = lin.state_names(act, ps0) + tuple(lin.names("ctrl", cs0))
    taus = tuple(f"tau[{i}]" for i in range(n))
    ys = tuple(f"q[{i}]" for i in range(n)) + tuple(f"qd[{i}]" for i in range(n))
    p_model = lin.LinearModel(
        np.asarray(ap), np.asarray(bp), cm, np.zeros((2 * n, n)), cfg.dt,
        states[: xp0.size], taus, ys, np.asarray(xp0), np.asarray(tau0),
    )  # fmt: skip
    c_model = lin.LinearModel(
        np.asarray(ac), np.asarray(bc), np.asarray(cc), np.asarray(dc), cfg.dt,
        states[xp0.size :], ys, taus, np.asarray(xc0), np.asarray(y0),
    )  # fmt: skip
    return Loop(p_model, c_model, _interconnect(p_model, c_model))


def _interconnect(p: lin.LinearModel, k: lin.LinearModel) -> lin.LinearModel:
    """The closed loop of `jf.linearize(plant, controller, gains, at=q)` from its two parts:
    `A = [[Ap + Bp Dc Cm, Bp Cc], [Bc Cm, Ac]]`, the actuator input entering the plant only
    (the controller's observer records its own torque), output `q`."""
    n = p.B.shape[1]
    a = np.block([[p.A + p.B @ k.D @ p.C, p.B @ k.C], [k.B @ p.C, k.A]])
    b = np.concatenate([p.B, np.zeros((k.A.shape[0], n))])
    c = np.zeros((n, a.shape[0]))
    c[:, :n] = np.eye(n)
    return lin.LinearModel(
        a, b, c, np.zeros((n, n)), p.dt, p.states + k.states,
        tuple(f"u[{i}]" for i in range(n)), tuple(f"q[{i}]" for i in range(n)),
        np.concatenate([p.x0, k.x0]), np.zeros(n),
    )  # fmt: skip


def frequency_response(model: lin.LinearModel, w) -> np.ndarray:
    """`C (zI - A)^-1 B + D` at `z = exp(j w dt)`: (len(w), ny, nu) complex."""
    z = np.exp(1j * np.asarray(w) * model.dt)
    eye = np.eye(model.A.shape[0])
    resolvent = np.linalg.solve(z[:, None, None] * eye - model.A, model.B[None].astype(complex))
    return model.C @ resolvent + model.D


def continuous_poles(z, dt: float):
    """`(wn, zeta)` of `s = ln(z) / dt`. Poles at the origin `z = 0`: `wn = inf`, `zeta = 1`;
    poles at `z = 1` (`|s| < 1e-9` rad/s: integrators, neutral directions): `wn = |s|`,
    `zeta = nan` (undefined)."""
    z = np.asarray(z, complex)
    at_origin = np.abs(z) < 1e-12
    s = np.log(np.where(at_origin, 1.0, z)) / dt
    wn = np.where(at_origin, np.inf, np.abs(s))
    neutral = ~at_origin & (np.abs(s) < 1e-9)
    safe = np.where(neutral | at_origin, 1.0, np.abs(s))
    zeta = np.where(at_origin, 1.0, np.where(neutral, np.nan, -s.real / safe))
    return wn, zeta


def _crossings(w, values):
    """Indices `k` where `values` changes sign between `w[k]` and `w[k+1]`, and the linearly
    interpolated fractions."""
    k = np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)[0]
    frac = values[k] / (values[k] - values[k + 1])
    return k, frac


def _margins(w, l):
    """Upper GM and its frequency, lower GM and its frequency, PM (deg) and its frequency of one
    loop `l(w)` (complex, (len(w),))."""
    gm, wgm, gm_low, wgm_low, pm, wpm = np.inf, np.nan, 0.0, np.nan, np.inf, np.nan
    k, frac = _crossings(w, l.imag)
    for ki, fi in zip(k, frac, strict=True):
        re = l.real[ki] + fi * (l.real[ki + 1] - l.real[ki])
        if re >= 0:
            continue
        wi = w[ki] + fi * (w[ki + 1] - w[ki])
        if 1.0 < 1.0 / -re < gm:
            gm, wgm = 1.0 / -re, wi
        elif gm_low < 1.0 / -re <= 1.0:
            gm_low, wgm_low = 1.0 / -re, wi
    k, frac = _crossings(w, np.log(np.abs(l)))
    for ki, fi in zip(k, frac, strict=True):
        li = l[ki] + fi * (l[ki + 1] - l[ki])
        phase = 180.0 + np.degrees(np.angle(li))  # angle in (-180, 180]: PM in (0, 360]
        phase = phase - 360.0 if phase > 180.0 else phase
        if abs(phase) < abs(pm):
            pm, wpm = phase, w[ki] + fi * (w[ki + 1] - w[ki])
    return gm, wgm, gm_low, wgm_low, pm, wpm


def analyse(plant, controller, gains=None, *, at, config=None, n_freq: int = 20000) -> Analysis:
    """Closed-loop poles, damping, loop-at-a-time margins at the actuator and `Ms`.

    Args:
      plant, controller, gains, at, config: as `jf.linearize`.
      n_freq: frequencies on a log grid from 1e-3 rad/s to just below Nyquist `pi / dt`.
    """
    lp = loop(plant, controller, gains, at=at, config=config)
    dt = lp.plant.dt
    w = np.logspace(-3, np.log10(np.pi / dt * (1 - 1e-6)), n_freq)
    g = frequency_response(lp.controller, w) @ frequency_response(lp.plant, w)  # K P, (w, n, n)
    n = g.shape[-1]
    eye = np.eye(n)
    sens = np.linalg.svd(np.linalg.inv(eye - g), compute_uv=False)[:, 0]  # (I + L)^-1, L = -G
    out = np.full((6, n), np.nan)
    loops = np.empty((w.size, n), complex)
    for i in range(n):
        o = [j for j in range(n) if j != i]
        li = g[:, i, i]
        if o:
            inner = np.linalg.solve(eye[np.ix_(o, o)] - g[:, o][:, :, o], g[:, o, i][..., None])
            li = li + (g[:, i, o][:, None, :] @ inner)[:, 0, 0]
        loops[:, i] = -li
        out[:, i] = _margins(w, -li)
    z = lp.closed.poles()
    wn, zeta = continuous_poles(z, dt)
    order = np.argsort(-np.abs(z))
    return Analysis(
        z[order], wn[order], zeta[order], float(np.max(np.abs(z))),
        bool(np.max(np.abs(z)) < 1), *out, float(np.max(sens)), float(w[np.argmax(sens)]),
        w, loops, dt,
    )  # fmt: skip
