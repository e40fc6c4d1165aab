"""The reference workload re-implemented the ways a user would otherwise write it.

Three baselines compute the same paper cost (eq. 38) of the same closed loop as
`jf.make_cost` on the reference workload (see `workload.py`):

- `python_loop`: a per-particle loop over a pure-Python scalar rollout (`math`, Python floats,
  hence float64), the way a pyswarms objective `f(x: (n_particles, dim)) -> (n_particles,)` is
  usually written;
- `numpy_vectorised`: one Python loop over time, NumPy arrays across the swarm (any dtype);
- `numba_parallel`: the scalar rollout of `python_loop` compiled by Numba, `prange` across
  particles (`@njit(parallel=True)`), in the workload dtype.

What they share with jaxfinger, equation by equation (files in `jaxfinger/`):

- plant (`plants.py`, eqs. 1-2 with `n = 1`): `J q'' = Ks (th - q) + Kd (th' - q') - G(q)
  - b q' - k_r (q - q_rest) - tau_d`, `M th'' = tau - D th' - Ks (th - q) - Kd (th' - q')`,
  `J = I + m c^2`, `G = g m c cos q` (the closed forms `plants.py` uses for one joint);
- initial state: `rest_state` (`th = q + passive(q, q') / Ks`, `th' = q'`) at `q = q_r(0)`,
  `q' = q_r'(0)`;
- integrator (`integrators.py`): classical RK4 over `(q, th, q', th')`, `substeps` steps of
  `h = dt / substeps` per control period, torque and disturbance held over a substep (ZOH);
- observer (`observer.py`): `d_hat += (1 - exp(-K dt)) (tau_prev - Jbar (q'_k - q'_{k-1}) / dt
  - d_hat)`, starting from `d_hat = 0`, `tau_prev = 0`, `q'_{-1} = q'(0)`;
- controller (`controllers/ndo_nftsm.py`, `_math.py`): `s = e + beta sig(e')^gamma`,
  `tau = sat(Jbar (q_r'' + sig(e')^(2-gamma) / (beta gamma)) + d_hat + Jbar (k1 s + k2 |s|^p
  sgn_phi(s)))`, with `|x|^a = 0` for `|x| <=` the dtype's smallest normal (the safe power);
- scenario (`scenarios.py`): the reference and the deterministic disturbance are evaluated on
  the host once per call (they do not depend on the particle: jaxfinger computes them once
  per step for the whole swarm as well); the Gaussian noise is jaxfinger's own array
  (`scenarios.noise_samples`, i.e. `jax.random.normal(key, (n_steps, 1))`), sample
  `k // hold_steps` applied during step `k`;
- cost (`rollout.py`): rectangle rule over the metric window (`w_k = dt` where
  `t0 - 1e-12 <= t_k <= t1 + 1e-12`), `J = w1 sum w_k |e_k| + w2 sum w_k |tau_k|` with `e_k`
  the error at the control instant; a rollout with a non-finite state, `|q| > 100 rad` or
  `|q'| > 1e4 rad/s` costs `inf`.

Only the one-joint flexible plant and the NDO-NFTSM with its `sig` surface are implemented
(that is the reference workload); `problem()` raises on anything else.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import jaxfinger as jf

# Indices into the constants vector `c` (all in the rollout dtype; the literals live here too,
# so that Numba keeps float32 arithmetic in float32).
(
    C_JQ,  # kg m^2, link inertia about the joint I + m c^2
    C_GRAV,  # N m, g m c
    C_B,  # N m s/rad, link damping
    C_KR,  # N m/rad, return spring
    C_QREST,  # rad
    C_M,  # kg m^2, motor inertia
    C_D,  # N m s/rad, motor damping
    C_KS,  # N m/rad, tendon stiffness
    C_KD,  # N m s/rad, tendon damping
    C_LIM,  # N m, torque limit
    C_JBAR,  # kg m^2, nominal inertia
    C_DT,  # s, control period
    C_H,  # s, substep
    C_H2,  # s, h / 2
    C_H6,  # s, h / 6
    C_Q0,  # rad
    C_QD0,  # rad/s
    C_TH0,  # rad
    C_THD0,  # rad/s
    C_W1,
    C_W2,
    C_TINY,  # smallest normal number of the dtype (safe power threshold)
    C_QLIM,  # rad, divergence threshold on |q|
    C_QDLIM,  # rad/s, divergence threshold on |q'|
    C_ZERO,
    C_ONE,
    C_TWO,
    N_CONSTS,
) = range(28)

GAIN_FIELDS = ("beta", "gamma", "p", "k1", "k2", "K", "phi")


class Problem(NamedTuple):
    """The workload as plain NumPy data (one dtype), shared by the three baselines."""

    c: np.ndarray  # (N_CONSTS,) constants, see C_*
    q_ref: np.ndarray  # (n_steps,) rad, reference at t_k
    qd_ref: np.ndarray  # (n_steps,) rad/s
    qdd_ref: np.ndarray  # (n_steps,) rad/s^2
    tau_d: np.ndarray  # (n_steps * substeps,) N m, disturbance over each substep (flat)
    weight: np.ndarray  # (n_steps,) s, rectangle-rule weight dt inside the window, else 0
    substeps: int
    base_gains: np.ndarray  # (7,) Table 1 gains in GAIN_FIELDS order

    @property
    def dtype(self):
        return self.c.dtype


def problem(workload, window=(0.0, None), weights=(0.999, 0.001)) -> Problem:
    """Build the NumPy problem of a `workload.Workload` (dtype of the workload).

    The noise samples are jaxfinger's own (`jf.scenarios.noise_samples` with the scenario's
    key), so the baselines see exactly the disturbance jaxfinger integrates.
    """
    plant, scen, cfg = workload.plant, workload.scenario, workload.config
    dtype = np.dtype(workload.dtype)
    if jf.plants.n_joints(plant) != 1 or cfg.rigid or cfg.integrator != "rk4":
        raise ValueError("baselines implement the one-joint flexible plant with RK4 only")
    if workload.controller.name != "ndo_nftsm":
        raise ValueError("baselines implement the ndo_nftsm controller (sig surface) only")
    if float(np.asarray(scen.inertia_scale)) != 1.0:
        raise ValueError("baselines assume inertia_scale = 1")
    f = lambda x: dtype.type(np.asarray(x, dtype=dtype).reshape(-1)[0])  # noqa: E731
    n_steps, dt, substeps = cfg.n_steps, cfg.dt, cfg.substeps
    h = dt / substeps
    p = {k: f(v) for k, v in plant._asdict().items()}
    # Same operation order as plants.py, in the dtype.
    jq = p["link_inertia"] + p["mass"] * (p["com"] * p["com"])
    grav = p["gravity"] * p["mass"] * p["com"]

    # Time, reference and disturbance at the control instants (scenarios.py), in the dtype.
    t = np.arange(n_steps).astype(dtype) * dtype.type(dt)
    ref = {k: f(v) for k, v in scen.reference._asdict().items()}
    arg = ref["frequency"] * t + ref["phase"]
    q_ref = ref["offset"] + ref["amplitude"] * np.sin(arg)
    qd_ref = ref["amplitude"] * ref["frequency"] * np.cos(arg)
    qdd_ref = -ref["amplitude"] * ref["frequency"] ** 2 * np.sin(arg)
    q_ref = q_ref + ref["step"] * (t >= ref["step_time"])
    u = np.clip((t - ref["grasp_start"]) / ref["grasp_duration"], 0, 1).astype(dtype)
    q_ref = q_ref + ref["grasp"] * (10 * u**3 - 15 * u**4 + 6 * u**5)
    qd_ref = qd_ref + ref["grasp"] * (30 * u**2 - 60 * u**3 + 30 * u**4) / ref["grasp_duration"]
    qdd_ref = (
        qdd_ref + ref["grasp"] * (60 * u - 180 * u**2 + 120 * u**3) / ref["grasp_duration"] ** 2
    )

    dist = {k: f(v) for k, v in scen.disturbance._asdict().items()}
    dist_b = jf.scenarios.Disturbance(**{k: jnp.full((1,), v) for k, v in dist.items()})
    key = jax.random.PRNGKey(0) if scen.key is None else scen.key
    samples = np.asarray(jf.scenarios.noise_samples(dist_b, key, n_steps, 1, dtype))[:, 0]
    hold_steps = max(int(np.round(dist["noise_hold"] / dtype.type(dt))), 1)
    noise = samples[np.arange(n_steps) // hold_steps]
    t_sub = (t[:, None] + np.arange(substeps).astype(dtype)[None, :] * dtype.type(h)).astype(dtype)
    deterministic = dist["constant"] * (t_sub >= dist["constant_time"]) + dist[
        "sine_amplitude"
    ] * np.sin(dist["sine_frequency"] * t_sub + dist["sine_phase"])
    tau_d = (deterministic + noise[:, None]).astype(dtype).reshape(-1)

    t0, t1 = window
    mask = t >= t0 - 1e-12
    if t1 is not None:
        mask &= t <= t1 + 1e-12
    weight = (mask * dtype.type(dt)).astype(dtype)

    # rest_state at q = q_r(0) - e0, q' = q_r'(0) - e0'.
    q0 = q_ref[0] - f(scen.initial_error)
    qd0 = qd_ref[0] - f(scen.initial_velocity_error)
    passive = (
        grav * np.cos(q0)
        + p["link_damping"] * qd0
        + p["spring_stiffness"] * (q0 - p["spring_rest"])
    )
    th0 = q0 + passive / p["tendon_stiffness"]

    c = np.zeros(N_CONSTS, dtype=dtype)
    values = {
        C_JQ: jq,
        C_GRAV: grav,
        C_B: p["link_damping"],
        C_KR: p["spring_stiffness"],
        C_QREST: p["spring_rest"],
        C_M: p["motor_inertia"],
        C_D: p["motor_damping"],
        C_KS: p["tendon_stiffness"],
        C_KD: p["tendon_damping"],
        C_LIM: p["torque_limit"],
        C_JBAR: p["jbar"],
        C_DT: dt,
        C_H: h,
        C_H2: h / 2,
        C_H6: h / 6,
        C_Q0: q0,
        C_QD0: qd0,
        C_TH0: th0,
        C_THD0: qd0,
        C_W1: weights[0],
        C_W2: weights[1],
        C_TINY: np.finfo(dtype).tiny,
        C_QLIM: jf.sim.scan.Q_LIMIT,
        C_QDLIM: jf.sim.scan.QD_LIMIT,
        C_ZERO: 0.0,
        C_ONE: 1.0,
        C_TWO: 2.0,
    }
    for i, v in values.items():
        c[i] = v
    base = workload.controller.default_gains
    base_gains = np.array([float(getattr(base, k)) for k in GAIN_FIELDS], dtype=dtype)
    return Problem(
        c,
        q_ref.astype(dtype),
        qd_ref.astype(dtype),
        qdd_ref.astype(dtype),
        tau_d,
        weight,
        int(substeps),
        base_gains,
    )


def gains_matrix(prob: Problem, tuned: np.ndarray) -> np.ndarray:
    """(n, 7) gains in GAIN_FIELDS order from (n, 3) `[beta, k1, K]`, the rest Table 1."""
    tuned = np.atleast_2d(np.asarray(tuned, dtype=float))
    g = np.tile(prob.base_gains, (tuned.shape[0], 1))
    for j, name in enumerate(("beta", "k1", "K")):
        g[:, GAIN_FIELDS.index(name)] = tuned[:, j]
    return g


# --- the scalar rollout: executed as pure Python (python_loop) and compiled by Numba ----------


def _accel(c, q, th, qd, thd, tau, tau_d):
    """`(q'', th'')` of the one-joint flexible plant (plants.acceleration)."""
    passive = c[C_GRAV] * math.cos(q) + c[C_B] * qd + c[C_KR] * (q - c[C_QREST])
    tendon = c[C_KS] * (th - q) + c[C_KD] * (thd - qd)
    qdd = (tendon - passive - tau_d) / c[C_JQ]
    thdd = (tau - c[C_D] * thd - tendon) / c[C_M]
    return qdd, thdd


def _safe_pow(ax, a, c):
    """`|x|^a` given `ax = |x|`, 0 at/below the smallest normal (_math.safe_abs_pow)."""
    if ax > c[C_TINY]:
        return ax**a
    return c[C_ZERO]


def _sign(x, c):
    if x > c[C_ZERO]:
        return c[C_ONE]
    if x < c[C_ZERO]:
        return -c[C_ONE]
    return c[C_ZERO]


def _rollout_one(g, c, q_ref, qd_ref, qdd_ref, tau_d, weight, substeps):
    """Paper cost of one rollout for gains `g` (GAIN_FIELDS order); `inf` if it diverges."""
    beta, gamma, p, k1, k2, kobs, phi = g[0], g[1], g[2], g[3], g[4], g[5], g[6]
    zero, two = c[C_ZERO], c[C_TWO]
    jbar, dt, lim, h, h2, h6 = c[C_JBAR], c[C_DT], c[C_LIM], c[C_H], c[C_H2], c[C_H6]
    q, qd, th, thd = c[C_Q0], c[C_QD0], c[C_TH0], c[C_THD0]
    d_hat, qd_prev, tau_prev = zero, qd, zero
    alpha = -math.expm1(-kobs * dt)
    beta_gamma = beta * gamma
    iae, effort = zero, zero
    for k in range(len(q_ref)):
        # Observer (observer.update), then the control law (ndo_nftsm.control_law).
        d_meas = tau_prev - jbar * (qd - qd_prev) / dt
        d_hat = d_hat + alpha * (d_meas - d_hat)
        qd_prev = qd
        e = q_ref[k] - q
        ed = qd_ref[k] - qd
        sgn_ed = _sign(ed, c)
        a_ed = abs(ed)
        s = e + beta * (_safe_pow(a_ed, gamma, c) * sgn_ed)
        u_eq = jbar * (qdd_ref[k] + _safe_pow(a_ed, two - gamma, c) * sgn_ed / beta_gamma) + d_hat
        switch = math.tanh(s / phi) if phi > zero else _sign(s, c)
        reaching = k1 * s + k2 * _safe_pow(abs(s), p, c) * switch
        tau = u_eq + jbar * reaching
        # Comparisons rather than min/max: a NaN torque stays NaN (as jnp.clip), so a blown-up
        # rollout is flagged the same way in every implementation.
        tau = lim if tau > lim else (-lim if tau < -lim else tau)
        tau_prev = tau
        iae = iae + weight[k] * abs(e)
        effort = effort + weight[k] * abs(tau)
        for j in range(substeps):
            w = tau_d[k * substeps + j]
            a1q, a1t = _accel(c, q, th, qd, thd, tau, w)
            x2q, x2t, v2q, v2t = q + h2 * qd, th + h2 * thd, qd + h2 * a1q, thd + h2 * a1t
            a2q, a2t = _accel(c, x2q, x2t, v2q, v2t, tau, w)
            x3q, x3t, v3q, v3t = q + h2 * v2q, th + h2 * v2t, qd + h2 * a2q, thd + h2 * a2t
            a3q, a3t = _accel(c, x3q, x3t, v3q, v3t, tau, w)
            x4q, x4t, v4q, v4t = q + h * v3q, th + h * v3t, qd + h * a3q, thd + h * a3t
            a4q, a4t = _accel(c, x4q, x4t, v4q, v4t, tau, w)
            q = q + h6 * (qd + two * v2q + two * v3q + v4q)
            th = th + h6 * (thd + two * v2t + two * v3t + v4t)
            qd = qd + h6 * (a1q + two * a2q + two * a3q + a4q)
            thd = thd + h6 * (a1t + two * a2t + two * a3t + a4t)
        finite = math.isfinite(q) and math.isfinite(qd) and math.isfinite(th)
        if not (finite and math.isfinite(thd)) or abs(q) > c[C_QLIM] or abs(qd) > c[C_QDLIM]:
            return math.inf
    return c[C_W1] * iae + c[C_W2] * effort


def python_loop(prob: Problem, gains: np.ndarray) -> np.ndarray:
    """(n,) costs, one pure-Python float64 rollout per particle (a typical pyswarms objective).

    Args:
      prob: from `problem()` (its arrays are converted to Python floats, i.e. float64).
      gains: (n, 7) gains in GAIN_FIELDS order.
    """
    c = [float(x) for x in prob.c]
    arrays = [a.astype(float).tolist() for a in (prob.q_ref, prob.qd_ref, prob.qdd_ref)]
    tau_d = prob.tau_d.astype(float).tolist()
    weight = prob.weight.astype(float).tolist()
    out = np.empty(len(gains))
    for i, g in enumerate(np.asarray(gains, dtype=float).tolist()):
        out[i] = _rollout_one(g, c, *arrays, tau_d, weight, prob.substeps)
    return out


# --- NumPy, vectorised across the swarm -------------------------------------------------------


def _np_safe_pow(ax, a, tiny):
    positive = ax > tiny
    return np.where(positive, np.where(positive, ax, 1) ** a, 0)


def numpy_vectorised(prob: Problem, gains: np.ndarray) -> np.ndarray:
    """(n,) costs: one Python loop over time, NumPy arrays of the problem dtype across particles.

    A diverged particle is frozen (as in `rollout.py`) and costs `inf`.
    """
    dt_ = prob.dtype
    c = prob.c
    g = np.asarray(gains, dtype=dt_).T  # (7, n)
    beta, gamma, p, k1, k2, kobs, phi = g
    n = g.shape[1]
    jbar, dt, lim, h, h2, h6, two = c[C_JBAR], c[C_DT], c[C_LIM], c[C_H], c[C_H2], c[C_H6], c[C_TWO]
    tiny = c[C_TINY]
    q, qd = np.full(n, c[C_Q0]), np.full(n, c[C_QD0])
    th, thd = np.full(n, c[C_TH0]), np.full(n, c[C_THD0])
    d_hat, qd_prev, tau_prev = np.zeros(n, dt_), qd.copy(), np.zeros(n, dt_)
    alpha = -np.expm1(-kobs * dt)
    beta_gamma = beta * gamma
    two_minus_gamma = two - gamma
    smooth = phi > 0
    safe_phi = np.where(smooth, phi, 1)
    iae, effort = np.zeros(n, dt_), np.zeros(n, dt_)
    diverged = np.zeros(n, bool)

    def accel(q, th, qd, thd, tau, w):
        passive = c[C_GRAV] * np.cos(q) + c[C_B] * qd + c[C_KR] * (q - c[C_QREST])
        tendon = c[C_KS] * (th - q) + c[C_KD] * (thd - qd)
        return (tendon - passive - w) / c[C_JQ], (tau - c[C_D] * thd - tendon) / c[C_M]

    with np.errstate(all="ignore"):
        for k in range(prob.q_ref.shape[0]):
            d_meas = tau_prev - jbar * (qd - qd_prev) / dt
            d_hat_new = d_hat + alpha * (d_meas - d_hat)
            e = prob.q_ref[k] - q
            ed = prob.qd_ref[k] - qd
            sgn_ed = np.sign(ed)
            a_ed = np.abs(ed)
            s = e + beta * (_np_safe_pow(a_ed, gamma, tiny) * sgn_ed)
            sig_2g = _np_safe_pow(a_ed, two_minus_gamma, tiny) * sgn_ed
            u_eq = jbar * (prob.qdd_ref[k] + sig_2g / beta_gamma) + d_hat_new
            switch = np.where(smooth, np.tanh(s / safe_phi), np.sign(s))
            reaching = k1 * s + k2 * _np_safe_pow(np.abs(s), p, tiny) * switch
            tau = np.clip(u_eq + jbar * reaching, -lim, lim)
            iae = iae + prob.weight[k] * np.abs(e)
            effort = effort + prob.weight[k] * np.abs(tau)
            nq, nth, nqd, nthd = q, th, qd, thd
            for j in range(prob.substeps):
                w = prob.tau_d[k * prob.substeps + j]
                a1q, a1t = accel(nq, nth, nqd, nthd, tau, w)
                x2q, x2t, v2q, v2t = nq + h2 * nqd, nth + h2 * nthd, nqd + h2 * a1q, nthd + h2 * a1t
                a2q, a2t = accel(x2q, x2t, v2q, v2t, tau, w)
                x3q, x3t, v3q, v3t = nq + h2 * v2q, nth + h2 * v2t, nqd + h2 * a2q, nthd + h2 * a2t
                a3q, a3t = accel(x3q, x3t, v3q, v3t, tau, w)
                x4q, x4t, v4q, v4t = nq + h * v3q, nth + h * v3t, nqd + h * a3q, nthd + h * a3t
                a4q, a4t = accel(x4q, x4t, v4q, v4t, tau, w)
                nq, nth, nqd, nthd = (
                    nq + h6 * (nqd + two * v2q + two * v3q + v4q),
                    nth + h6 * (nthd + two * v2t + two * v3t + v4t),
                    nqd + h6 * (a1q + two * a2q + two * a3q + a4q),
                    nthd + h6 * (a1t + two * a2t + two * a3t + a4t),
                )
            finite = np.isfinite(nq) & np.isfinite(nqd) & np.isfinite(nth) & np.isfinite(nthd)
            bad = ~finite | (np.abs(nq) > c[C_QLIM]) | (np.abs(nqd) > c[C_QDLIM])
            diverged |= bad
            # Freeze diverged particles (rollout.py keeps the last finite state).
            q, th = np.where(diverged, q, nq), np.where(diverged, th, nth)
            qd_prev = np.where(diverged, qd_prev, qd)
            qd, thd = np.where(diverged, qd, nqd), np.where(diverged, thd, nthd)
            d_hat = np.where(diverged, d_hat, d_hat_new)
            tau_prev = np.where(diverged, tau_prev, tau)
    cost = c[C_W1] * iae + c[C_W2] * effort
    return np.where(diverged, np.inf, cost).astype(float)


# --- Numba, parallel across particles ---------------------------------------------------------

_NUMBA = {}
#: Wall time of the first `numba_parallel` call per dtype name, s (compilation included).
NUMBA_FIRST_CALL_S: dict[str, float] = {}


def numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _numba_kernel():
    """The compiled `prange` kernel (built once; compiled per dtype at its first call)."""
    if "kernel" not in _NUMBA:
        import numba

        accel = numba.njit(inline="always")(_accel)
        safe_pow = numba.njit(inline="always")(_safe_pow)
        sign = numba.njit(inline="always")(_sign)
        glb = dict(_rollout_one.__globals__, _accel=accel, _safe_pow=safe_pow, _sign=sign)
        one = type(_rollout_one)(_rollout_one.__code__, glb, "_rollout_one_nb")
        one = numba.njit(one)

        @numba.njit(parallel=True)
        def swarm(gains, c, q_ref, qd_ref, qdd_ref, tau_d, weight, substeps, out):
            for i in numba.prange(gains.shape[0]):
                out[i] = one(gains[i], c, q_ref, qd_ref, qdd_ref, tau_d, weight, substeps)

        _NUMBA["kernel"] = swarm
    return _NUMBA["kernel"]


def numba_parallel(prob: Problem, gains: np.ndarray) -> np.ndarray:
    """(n,) costs from the Numba `prange` kernel in the problem dtype (first call compiles)."""
    start = time.perf_counter()
    kernel = _numba_kernel()
    gains = np.ascontiguousarray(gains, dtype=prob.dtype)
    out = np.empty(gains.shape[0], dtype=float)
    kernel(
        gains,
        prob.c,
        prob.q_ref,
        prob.qd_ref,
        prob.qdd_ref,
        prob.tau_d,
        prob.weight,
        prob.substeps,
        out,
    )
    NUMBA_FIRST_CALL_S.setdefault(str(prob.dtype), time.perf_counter() - start)
    return out


BASELINES = {
    "python_loop": python_loop,
    "numpy_vectorised": numpy_vectorised,
    "numba_parallel": numba_parallel,
}
