"""Closed-loop rollout: controller at a fixed period, plant integrated in substeps, one scan.

Per control step `k` (time `t_k = k dt`): measure `(q, q')`, compute the saturated torque,
hold it over the period, and integrate the plant over `substeps` substeps of `h = dt/substeps`
with the disturbance evaluated at the start of each substep and held over it. Everything runs
inside one `jax.lax.scan`; the cost-only path (`rollout_cost`) accumulates the objective in the
scan carry instead of storing the trajectory, for use under `vmap` on large swarms.

A rollout that blows up (non-finite state, `|q| > 100 rad`, `|q'| > 1e4 rad/s`) is flagged: the
state is frozen at its last finite value, `diverged` is set and `t_diverged` records when.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..controllers.base import Controller, Nominal, Observation
from ..dynamics import integrators, plants
from ..dynamics.plants import Plant, PlantState
from . import scenarios
from .batch import stack
from .scenarios import Scenario

_Q_LIMIT = 100.0  # rad: a finger past this has left any physical regime
_QD_LIMIT = 1e4  # rad/s


class Trajectory(NamedTuple):
    """A stored rollout. Time leads: `(n_steps, n)`; values at the control instants `t_k`."""

    t: jax.Array  # (N,) s
    q: jax.Array  # (N, n) rad
    qd: jax.Array  # (N, n) rad/s
    theta: jax.Array  # (N, n) rad (rigid model: equal to q)
    thetad: jax.Array  # (N, n) rad/s
    tau: jax.Array  # (N, n) N m, applied torque, held over [t_k, t_k + dt)
    q_ref: jax.Array  # (N, n) rad
    qd_ref: jax.Array  # (N, n) rad/s
    qdd_ref: jax.Array  # (N, n) rad/s^2
    tau_d: jax.Array  # (N, substeps, n) N m, disturbance applied over every plant substep
    d: jax.Array  # (N, n) N m, true lumped disturbance of eq. (4): tau - Jbar q''(t_k+)
    d_hat: jax.Array  # (N, n) N m, the controller's estimate of d
    s: jax.Array  # (N, n) sliding variable
    diverged: jax.Array  # () bool
    t_diverged: jax.Array  # () s, inf if the rollout never diverged

    @property
    def e(self):
        """Tracking error `q_r - q`, (N, n) rad."""
        return self.q_ref - self.q

    @property
    def dt(self):
        return self.t[1] - self.t[0]


class SimConfig(NamedTuple):
    """Static configuration (fixed per compilation)."""

    n_steps: int
    dt: float  # s, control period
    substeps: int
    integrator: str  # "rk4" or "euler"
    rigid: bool


class CostTerms(NamedTuple):
    """Integrals accumulated by `rollout_cost` over the metric window (sums over joints)."""

    iae: jax.Array  # rad s, integral |e|
    ise: jax.Array  # rad^2 s, integral e^2
    itae: jax.Array  # rad s^2, integral t |e|
    effort_abs: jax.Array  # N m s, integral |tau|
    duration: jax.Array  # s, window length covered
    diverged: jax.Array  # () bool


# --- configuration ---------------------------------------------------------------------------


def _is_concrete(tree) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def _first_order_field(plant: Plant, rigid: bool):
    n = plants.n_joints(plant)

    def field(y):
        q, th, qd, thd = jnp.split(y, 4) if not rigid else (y[:n], y[:n], y[n:], y[n:])
        state = PlantState(q, qd, th, thd)
        zero = jnp.zeros(n, y.dtype)
        qdd, thdd = plants.acceleration(plant, state, zero, zero, rigid)
        if rigid:
            return jnp.concatenate([qd, qdd])
        return jnp.concatenate([qd, thd, qdd, thdd])

    return field


def _rest_vector(plant: Plant, rigid: bool):
    q = jnp.asarray(plant.spring_rest)
    st = plants.rest_state(plant, q, jnp.zeros_like(q), rigid)
    if rigid:
        return jnp.concatenate([st.q, st.qd])
    return jnp.concatenate([st.q, st.theta, st.qd, st.thetad])


# The linearisations below run outside any user jit (in `resolve_config`, on every `simulate` /
# `make_cost` call). Jitted once per (joint count, integrator, model), they cost about 0.3 ms
# instead of 0.4 s op by op for `finger3()`, and a cold first call ~3x less.
@functools.partial(jax.jit, static_argnames=("rigid",))
def _field_jacobian(plant: Plant, rigid: bool):
    return jax.jacfwd(_first_order_field(plant, rigid))(_rest_vector(plant, rigid))


@functools.partial(jax.jit, static_argnames=("integrator", "rigid"))
def _step_jacobian(plant: Plant, h, integrator: str, rigid: bool):
    field = _first_order_field(plant, rigid)
    n = plants.n_joints(plant)
    k = n if rigid else 2 * n
    step_fn = integrators.get(integrator)

    def one_step(y):
        accel = lambda x, v: field(jnp.concatenate([x, v]))[k:]  # noqa: E731
        x, v = step_fn(accel, y[:k], y[k:], h)
        return jnp.concatenate([x, v])

    return jax.jacfwd(one_step)(_rest_vector(plant, rigid))


def plant_eigenvalues(plant: Plant, rigid: bool = False) -> np.ndarray:
    """Eigenvalues (1/s) of the plant linearised at its rest state, with zero input."""
    jac = _field_jacobian(plant, bool(rigid))
    return np.linalg.eigvals(np.asarray(jac, dtype=float))


def step_spectral_radius(plant: Plant, h: float, integrator: str, rigid: bool = False) -> float:
    """Spectral radius of one linearised integrator step of size `h`: > 1 means unstable."""
    integrators.get(integrator)  # a clear ValueError for an unknown name, before tracing
    jac = _step_jacobian(plant, h, integrator, bool(rigid))
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(jac, dtype=float)))))


def recommended_substeps(plant: Plant, dt: float, integrator: str = "rk4", rigid=False) -> int:
    """Smallest stable substep count resolving the plant's oscillatory modes accurately.

    With `lambda` the eigenvalues of the plant linearised at rest: `|lambda| h <=
    ACCURACY_TARGET` for oscillatory modes (the tendon resonance), `|lambda| h <=
    REAL_MODE_LIMIT` for real (overdamped) modes, whose fast transients need stability, not
    accuracy; then the linearised step must have spectral radius <= 1. The default finger at
    1 ms needs 1 RK4 substep, `finger3()` 8 (its distal tendon damping mode, 1.5e4 1/s).
    """
    lam = plant_eigenvalues(plant, rigid)
    oscillatory = np.abs(lam.imag) > 1e-9 * np.maximum(np.abs(lam), 1.0)
    needs = [0.0]
    if np.any(oscillatory):
        needs.append(np.max(np.abs(lam[oscillatory])) / integrators.ACCURACY_TARGET[integrator])
    if np.any(~oscillatory):
        needs.append(np.max(np.abs(lam[~oscillatory])) / integrators.REAL_MODE_LIMIT[integrator])
    substeps = max(1, math.ceil(max(needs) * dt - 1e-9))
    while step_spectral_radius(plant, dt / substeps, integrator, rigid) > 1.0 + 1e-9:
        substeps += 1
    return substeps


def _minimum_stable_substeps(plant, dt, integrator, rigid, start) -> int:
    n = start
    while step_spectral_radius(plant, dt / n, integrator, rigid) > 1.0 + 1e-9 and n < 1_000_000:
        n = max(n + 1, int(n * 1.25))
    lo = max(1, n // 2)
    while lo < n and step_spectral_radius(plant, dt / lo, integrator, rigid) > 1.0 + 1e-9:
        lo += 1
    return lo


def resolve_config(
    plant: Plant,
    *,
    t_final: float,
    dt: float,
    substeps: int | None,
    integrator: str,
    model: str,
) -> SimConfig:
    """Check the time-stepping settings and fill in the defaults (outside jit).

    Raises ValueError with the reason and a working value when the settings are invalid, e.g.
    when `substeps` makes the integration of the plant's tendon mode unstable.
    """
    if not (isinstance(t_final, int | float) and t_final > 0 and math.isfinite(t_final)):
        raise ValueError(f"t_final must be a finite number > 0 s, got {t_final!r}")
    if not (isinstance(dt, int | float) and 0 < dt <= t_final):
        raise ValueError(f"dt must be a number in (0, t_final={t_final}] s, got {dt!r}")
    integrators.get(integrator)
    if model not in ("auto", "flexible", "rigid"):
        raise ValueError(f"model must be 'auto', 'flexible' or 'rigid', got {model!r}")
    concrete = _is_concrete(plant)
    if model == "auto":
        if not concrete:
            raise ValueError("model='auto' needs a concrete plant; pass 'flexible' or 'rigid'")
        model = "rigid" if plants.is_rigid(plant) else "flexible"
    rigid = model == "rigid"
    if concrete:
        plants.check(plant)
        if not rigid and plants.is_rigid(plant):
            raise ValueError("plant has infinite tendon_stiffness: use model='rigid'")
    n_steps = int(round(t_final / dt))
    if n_steps < 2:
        raise ValueError(f"t_final={t_final} s must be at least 2 control periods (dt={dt} s)")
    if substeps is None:
        if not concrete:
            raise ValueError("substeps=None needs a concrete plant; pass substeps explicitly")
        substeps = recommended_substeps(plant, dt, integrator, rigid)
    elif not (isinstance(substeps, int | np.integer) and substeps >= 1):
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    elif concrete:
        radius = step_spectral_radius(plant, dt / substeps, integrator, rigid)
        if radius > 1.0 + 1e-9:
            needed = _minimum_stable_substeps(plant, dt, integrator, rigid, int(substeps))
            raise ValueError(
                f"substeps={substeps} (h={dt / substeps:.3g} s) is unstable for this plant with "
                f"integrator {integrator!r} (spectral radius {radius:.4f} > 1 of the linearised "
                f"step); use substeps >= {needed} (h <= {dt / needed:.3g} s), or the default "
                f"substeps=None ({recommended_substeps(plant, dt, integrator, rigid)})"
            )
    return SimConfig(n_steps, float(dt), int(substeps), integrator, rigid)


# --- the scan --------------------------------------------------------------------------------


class _Carry(NamedTuple):
    plant_state: PlantState
    ctrl_state: object
    diverged: jax.Array
    t_diverged: jax.Array


class _StepRecord(NamedTuple):
    t: jax.Array
    state: PlantState
    tau: jax.Array
    ref: tuple
    tau_d: jax.Array
    d: jax.Array
    d_hat: jax.Array
    s: jax.Array


def _broadcast(x, n, dtype):
    return jnp.broadcast_to(jnp.asarray(x, dtype), (n,))


def _prepare(plant: Plant, controller: Controller, gains, scen: Scenario, cfg: SimConfig):
    """True plant, nominal model, noise samples, initial carry and the scan body."""
    n = plants.n_joints(plant)
    dtype = jnp.result_type(plant.jbar)
    # The plant's dtype rules: gains and scenario numbers of another precision (e.g. float64
    # positions from a PSO under x64 with a float32 plant) are cast, so the scan carry is typed.
    gains, scen = _cast_inputs(gains, scen, dtype)
    true_plant = plants.scale_inertia(plant, scen.inertia_scale)
    nominal = Nominal(plant.jbar, plant.torque_limit, jnp.asarray(cfg.dt, dtype))
    ref = jax.tree_util.tree_map(lambda x: _broadcast(x, n, dtype), scen.reference)
    dist = jax.tree_util.tree_map(lambda x: _broadcast(x, n, dtype), scen.disturbance)
    key = jax.random.PRNGKey(0) if scen.key is None else scen.key
    noise = scenarios.noise_samples(dist, key, cfg.n_steps, n, dtype)
    h = cfg.dt / cfg.substeps
    step_fn = integrators.get(cfg.integrator)

    q_r0, qd_r0, qdd_r0 = scenarios.reference_at(ref, jnp.zeros((), dtype))
    q0 = q_r0 - _broadcast(scen.initial_error, n, dtype)
    qd0 = qd_r0 - _broadcast(scen.initial_velocity_error, n, dtype)
    ps0 = plants.rest_state(true_plant, q0, qd0, cfg.rigid)
    obs0 = Observation(jnp.zeros((), dtype), ps0.q, ps0.qd, q_r0, qd_r0, qdd_r0)
    carry0 = _Carry(
        ps0,
        controller.init(gains, nominal, obs0),
        jnp.asarray(False),
        jnp.asarray(jnp.inf, dtype),
    )

    def integrate(ps: PlantState, tau, tau_d):
        if cfg.rigid:

            def accel_rigid(x, v):
                st = PlantState(x[0], v[0], x[0], v[0])
                return plants.acceleration(true_plant, st, tau, tau_d, True)[:1]

            (q,), (qd,) = step_fn(accel_rigid, (ps.q,), (ps.qd,), h)
            return PlantState(q, qd, q, qd)

        def accel(x, v):
            st = PlantState(x[0], v[0], x[1], v[1])
            return plants.acceleration(true_plant, st, tau, tau_d, False)

        (q, th), (qd, thd) = step_fn(accel, (ps.q, ps.theta), (ps.qd, ps.thetad), h)
        return PlantState(q, qd, th, thd)

    def body(carry: _Carry, k):
        t = k * nominal.dt
        q_r, qd_r, qdd_r = scenarios.reference_at(ref, t)
        ps = carry.plant_state
        out, ctrl_state = controller.step(
            gains, nominal, carry.ctrl_state, Observation(t, ps.q, ps.qd, q_r, qd_r, qdd_r)
        )
        tau = jnp.clip(out.tau, -true_plant.torque_limit, true_plant.torque_limit)
        noise_k = scenarios.held_noise(dist, noise, k, nominal.dt)

        def substep(state, j):
            tau_d = scenarios.deterministic_disturbance_at(dist, t + j * h) + noise_k
            return integrate(state, tau, tau_d), tau_d

        new_ps, tau_d = jax.lax.scan(substep, ps, jnp.arange(cfg.substeps, dtype=dtype))
        qdd0, _ = plants.acceleration(true_plant, ps, tau, tau_d[0], cfg.rigid)
        d = tau - nominal.jbar * qdd0

        finite = jnp.all(
            jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(new_ps)])
        )
        bad = (
            ~finite
            | jnp.any(jnp.abs(new_ps.q) > _Q_LIMIT)
            | jnp.any(jnp.abs(new_ps.qd) > _QD_LIMIT)
        )
        diverged = carry.diverged | bad
        t_div = jnp.where(bad & ~carry.diverged, t + nominal.dt, carry.t_diverged)
        keep = lambda new, old: jnp.where(diverged, old, new)  # noqa: E731
        new_carry = _Carry(
            jax.tree_util.tree_map(keep, new_ps, ps),
            jax.tree_util.tree_map(keep, ctrl_state, carry.ctrl_state),
            diverged,
            t_div,
        )
        record = _StepRecord(t, ps, tau, (q_r, qd_r, qdd_r), tau_d, d, out.d_hat, out.s)
        return new_carry, record

    return carry0, body, dtype


def _simulate(plant, controller, gains, scen, cfg: SimConfig) -> Trajectory:
    carry0, body, dtype = _prepare(plant, controller, gains, scen, cfg)
    final, rec = jax.lax.scan(body, carry0, jnp.arange(cfg.n_steps, dtype=jnp.int32))
    return Trajectory(
        t=rec.t,
        q=rec.state.q,
        qd=rec.state.qd,
        theta=rec.state.theta,
        thetad=rec.state.thetad,
        tau=rec.tau,
        q_ref=rec.ref[0],
        qd_ref=rec.ref[1],
        qdd_ref=rec.ref[2],
        tau_d=rec.tau_d,
        d=rec.d,
        d_hat=rec.d_hat,
        s=rec.s,
        diverged=final.diverged,
        t_diverged=final.t_diverged,
    )


_simulate_jit = jax.jit(_simulate, static_argnames=("controller", "cfg"))


def simulate(
    plant: Plant,
    controller: Controller,
    gains=None,
    scenario: Scenario | None = None,
    *,
    t_final: float = 6.0,
    dt: float = 1e-3,
    substeps: int | None = None,
    integrator: str = "rk4",
    model: str = "auto",
    jit: bool = True,
) -> Trajectory:
    """Simulate the closed loop and return the whole `Trajectory`.

    Args:
      plant: physical parameters (`jf.plants.finger()`, ...).
      controller: a `Controller` (`jf.controllers.get(name)`).
      gains: the controller's gains pytree; default `controller.default_gains`.
      scenario: reference, disturbance, initial error, inertia scale, key; default
        `jf.scenarios.nominal()`.
      t_final: horizon, s; `n_steps = round(t_final / dt)` control steps are recorded.
      dt: control period, s (default 1 ms, the textbook norm).
      substeps: plant substeps per control period; None picks `recommended_substeps`.
      integrator: `"rk4"` (default) or `"euler"` (semi-implicit).
      model: `"flexible"`, `"rigid"`, or `"auto"` (rigid when the tendon stiffness is inf).
      jit: compile (default); `False` runs the same code op by op.

    Returns:
      `Trajectory` with time-leading arrays.
    """
    gains = controller.default_gains if gains is None else gains
    scenario = scenarios.nominal() if scenario is None else scenario
    controller.validate(gains)
    cfg = resolve_config(
        plant, t_final=t_final, dt=dt, substeps=substeps, integrator=integrator, model=model
    )
    if _is_concrete(scenario):
        scenarios.check(scenario, cfg.dt)
    # One jit cache entry whatever the leaf types: Python floats (weakly typed, e.g.
    # `default_gains`), NumPy scalars and arrays would otherwise each compile anew.
    gains, scenario = _cast_inputs(gains, scenario, jnp.result_type(plant.jbar))
    fn = _simulate_jit if jit else _simulate
    return fn(plant, controller, gains, scenario, cfg)


def _cast_inputs(gains, scen: Scenario, dtype):
    """Gains and every scenario number as strongly typed `dtype` arrays; the key stays uint32."""
    data = {k: v for k, v in scen._asdict().items() if k != "key"}
    return _as_dtype(gains, dtype), scen._replace(**_as_dtype(data, dtype))


def _as_dtype(tree, dtype):
    """Every leaf as a (strongly typed) array of `dtype`; `None` leaves stay `None`."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), tree)


# --- batches of scenarios ----------------------------------------------------------------------


@functools.partial(jax.jit, static_argnames=("controller", "cfg"))
def _simulate_batch(plant, controller, gains, scen_batch, cfg: SimConfig):
    def one(scen):
        return simulate(
            plant,
            controller,
            gains,
            scen,
            t_final=cfg.n_steps * cfg.dt,
            dt=cfg.dt,
            substeps=cfg.substeps,
            integrator=cfg.integrator,
            model="rigid" if cfg.rigid else "flexible",
            jit=False,
        )

    return jax.vmap(one)(scen_batch)


def simulation_config(
    plant: Plant,
    *,
    t_final: float,
    dt: float = 1e-3,
    integrator: str = "rk4",
    inertia_scales: Sequence[float] = (1.0,),
) -> SimConfig:
    """The `SimConfig` for a batch: substeps stable for every inertia-scaled true plant."""
    substeps = max(
        recommended_substeps(plants.scale_inertia(plant, f), dt, integrator, plants.is_rigid(plant))
        for f in inertia_scales
    )
    return resolve_config(
        plant, t_final=t_final, dt=dt, substeps=substeps, integrator=integrator, model="auto"
    )


def simulate_batch(
    plant: Plant, controller: Controller, gains, scens: Sequence[Scenario], cfg: SimConfig
) -> Trajectory:
    """Simulate one controller on many scenarios in one compiled, vmapped call.

    Args:
      plant: nominal plant (each scenario's `inertia_scale` gives the true one).
      controller: the controller (static).
      gains: its gains pytree (an argument, never closed over).
      scens: concrete scenarios (validated here), e.g. one per noise seed.
      cfg: from `simulation_config` / `resolve_config`.

    Returns:
      A `Trajectory` whose arrays have a leading batch axis `(B, ...)`.
    """
    controller.validate(gains)
    for scen in scens:
        scenarios.check(scen, cfg.dt)
    dtype = jnp.result_type(plant.jbar)
    batch = stack(list(scens))
    # Default gains hold Python floats (weakly typed), `ctrl.gains(...)` arrays: normalise, or
    # every new mix of leaf types would compile again.
    gains = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), gains)
    return _simulate_batch(plant, controller, gains, batch, cfg)


# --- cost-only path --------------------------------------------------------------------------


def _window_mask(t, window):
    t0, t1 = window
    mask = t >= t0 - 1e-12
    if t1 is not None:
        mask = mask & (t <= t1 + 1e-12)
    return mask


def rollout_cost_terms(
    plant: Plant,
    controller: Controller,
    gains,
    scen: Scenario,
    cfg: SimConfig,
    window=(0.0, None),
    checkpoint: bool = True,
) -> CostTerms:
    """Accumulate the cost integrals without storing the trajectory (rectangle rule, dt).

    Pure and traceable: `cfg` must come from `resolve_config`. `jax.checkpoint` on the scan body
    (default) keeps reverse-mode memory to the carry per step.
    """
    carry0, body, dtype = _prepare(plant, controller, gains, scen, cfg)
    zero = jnp.zeros((), dtype)
    terms0 = CostTerms(zero, zero, zero, zero, zero, jnp.asarray(False))

    def cost_body(carry, k):
        sim_carry, terms = carry
        sim_carry, rec = body(sim_carry, k)
        w = _window_mask(rec.t, window) * cfg.dt
        e = rec.ref[0] - rec.state.q
        abs_e = jnp.sum(jnp.abs(e))
        terms = CostTerms(
            iae=terms.iae + w * abs_e,
            ise=terms.ise + w * jnp.sum(e**2),
            itae=terms.itae + w * rec.t * abs_e,
            effort_abs=terms.effort_abs + w * jnp.sum(jnp.abs(rec.tau)),
            duration=terms.duration + w,
            diverged=sim_carry.diverged,
        )
        return (sim_carry, terms), None

    if checkpoint:
        cost_body = jax.checkpoint(cost_body)
    steps = jnp.arange(cfg.n_steps, dtype=jnp.int32)  # int64 counters slow XLA:CPU under x64
    (_, terms), _ = jax.lax.scan(cost_body, (carry0, terms0), steps)
    return terms


OBJECTIVES = ("paper", "mse", "mae", "iae", "ise", "itae")


def objective_value(terms: CostTerms, objective: str, weights, n_joints: int):
    """Scalar objective from accumulated terms; `inf` for a diverged rollout.

    `paper`: eq. (38) `J = integral(w1 |e| + w2 |u|) dt` with `(w1, w2) = weights`;
    `mse`/`mae`: means over the window and the joints; `iae`/`ise`/`itae`: integrals.
    """
    w1, w2 = weights
    values = {
        "paper": w1 * terms.iae + w2 * terms.effort_abs,
        "mse": terms.ise / (terms.duration * n_joints),
        "mae": terms.iae / (terms.duration * n_joints),
        "iae": terms.iae,
        "ise": terms.ise,
        "itae": terms.itae,
    }
    return jnp.where(terms.diverged, jnp.inf, values[objective])


def make_cost(
    plant: Plant,
    controller: Controller,
    scenario: Scenario | None = None,
    *,
    t_final: float = 6.0,
    dt: float = 1e-3,
    substeps: int | None = None,
    integrator: str = "rk4",
    model: str = "auto",
    objective: str = "paper",
    weights=(0.999, 0.001),
    window=(0.0, None),
    checkpoint: bool = True,
):
    """A scalar cost of the gains alone: `cost(gains) -> ()`, jit-, vmap- and grad-able.

    The plant and scenario are fixed data of the closure; the gains stay an argument, so
    `jax.vmap(cost)(swarm)` evaluates a swarm and `jax.grad(cost)(gains)` differentiates through
    the rollout. Default objective: the paper's eq. (38) with `w1 = 0.999`, `w2 = 0.001`
    (ASSUMPTION: the usual weights of Liu-style PSO tuning; the paper does not state them).
    A diverged rollout costs `inf`.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; valid: {list(OBJECTIVES)}")
    scenario = scenarios.nominal() if scenario is None else scenario
    cfg = resolve_config(
        plant, t_final=t_final, dt=dt, substeps=substeps, integrator=integrator, model=model
    )
    if _is_concrete(scenario):
        scenarios.check(scenario, cfg.dt)
    n = plants.n_joints(plant)

    def cost(gains):
        controller.validate(gains)  # type and (for concrete values) ranges; tracers pass
        terms = rollout_cost_terms(plant, controller, gains, scenario, cfg, window, checkpoint)
        return objective_value(terms, objective, weights, n)

    cost.config = cfg
    return cost
