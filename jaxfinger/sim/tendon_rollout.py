"""Closed loop and open loop of the tendon-space finger (`jaxfinger.dynamics.tendons`).

Per control step `k`, as `jaxfinger.sim.scan` for the flexible-joint plant: measure `(q, q')`,
run the controller (its joint torque `tau_cmd`, saturated at the nominal `torque_limit`),
distribute it into tendon tensions within `[f_min, f_max]` (the torque actually given is
`tau = R f_cmd`, equal to `tau_cmd` when feasible), turn the tensions into motor torques
(`tendons.motor_command`, tension measured at `t_k`), hold them over the period and integrate the
plant in `substeps` substeps. The trajectory records what the distribution could not meet, the
tensions, slack tendons and joint-stop contacts.

Divergence: a non-finite state, `|q'| > 1e4 rad/s`, or a joint more than `limit_margin` rad
outside its range (the stop failed) freezes the state and sets `diverged`, `t_diverged`.

    tp = jf.tendons.finger_tendon()
    traj = jf.tendon_rollout.simulate(tp, jf.controllers.get("ndo_nftsm"), t_final=0.5)
    traj = jf.simulate(tp, ...)          # the same: `jf.simulate` dispatches on the plant type
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..controllers.base import Controller, Observation
from ..dynamics import contact, integrators, limits, plants, tendons
from ..dynamics.tendons import TendonPlant, TendonState
from . import scenarios
from .config import SimConfig, is_concrete
from .loop import all_finite, cast_inputs, chunked_scan, freeze, initial_observation, loop_setup
from .metrics import window_mask
from .scenarios import Scenario

__all__ = [
    "TendonStepRecord",
    "TendonTrajectory",
    "closed_loop",
    "contact_stats",
    "grasp_setup",
    "limit_stats",
    "open_loop",
    "run",
    "simulate",
]

QD_LIMIT = 1e4  # rad/s, as jaxfinger.sim.loop


class TendonTrajectory(NamedTuple):
    """A tendon-plant rollout; time leads. The first 15 fields mean what they mean in
    `Trajectory` (so `jf.metrics` applies), except that `theta`, `thetad` are the m motor angles
    and `tau` is the joint torque the tendons were commanded to give (`R f_cmd`)."""

    t: jax.Array  # (N,) s
    q: jax.Array  # (N, n) rad
    qd: jax.Array  # (N, n) rad/s
    theta: jax.Array  # (N, m) rad, motor angles
    thetad: jax.Array  # (N, m) rad/s
    tau: jax.Array  # (N, n) N m, joint torque given by the distribution, R f_cmd
    q_ref: jax.Array  # (N, n) rad
    qd_ref: jax.Array  # (N, n) rad/s
    qdd_ref: jax.Array  # (N, n) rad/s^2
    tau_d: jax.Array  # (N, substeps, n) N m
    d: jax.Array  # (N, n) N m, tau - Jbar q''(t_k+)
    d_hat: jax.Array  # (N, n) N m
    s: jax.Array  # (N, n)
    diverged: jax.Array  # () bool
    t_diverged: jax.Array  # () s
    tau_cmd: jax.Array  # (N, n) N m, the controller's (saturated) joint-torque command
    feasible: jax.Array  # (N, g) bool, the distribution met tau_cmd within [f_min, f_max]
    torque_scale: jax.Array  # (N, g) lambda*: tau = lambda* tau_cmd per group
    tension_cmd: jax.Array  # (N, m) N, commanded tensions
    tension: jax.Array  # (N, m) N, actual tensions at t_k
    motor_torque: jax.Array  # (N, m) N m, applied motor torques (limited)
    slack: jax.Array  # (N, m) bool, tendon transmits no tension at t_k
    at_limit: jax.Array  # (N, n) bool, joint past a stop at t_k
    stop_torque: jax.Array  # (N, n) N m, stop torque at t_k
    fingertip: jax.Array  # (N, 2) m, fingertip position at t_k
    contact_force: jax.Array  # (N, 2) N, (normal f_n, tangential f_t) at t_k; 0 without contact
    slip_velocity: jax.Array  # (N,) m/s, tangential tip velocity in contact at t_k, else 0

    @property
    def e(self):
        return self.q_ref - self.q

    @property
    def dt(self):
        return self.t[1] - self.t[0]


def limit_stats(traj: TendonTrajectory) -> dict:
    """Joint-stop contacts and unmet commands, per joint / group: counts and times (s)."""
    at = traj.at_limit
    entries = jnp.sum(at[1:] & ~at[:-1], axis=0) + at[0]
    return {
        "limit_entries": entries,  # (n,) number of times each joint entered a stop
        "limit_time": jnp.sum(at, axis=0) * traj.dt,  # (n,) s spent past a stop
        "infeasible_time": jnp.sum(~traj.feasible, axis=0) * traj.dt,  # (g,) s
        "slack_time": jnp.sum(traj.slack, axis=0) * traj.dt,  # (m,) s
        "min_tension": jnp.min(traj.tension, axis=0),  # (m,) N
    }


class _Carry(NamedTuple):
    state: TendonState
    ctrl_state: object
    diverged: jax.Array
    t_diverged: jax.Array


class TendonStepRecord(NamedTuple):
    """What one control step records: `StepRecord`'s fields (so `jf.make_cost` accumulates a
    tendon rollout as a joint one), then the tendon-level ones of `TendonTrajectory`."""

    t: jax.Array
    state: TendonState
    tau: jax.Array  # (n,) N m, R f_cmd
    ref: tuple
    tau_d: jax.Array
    d: jax.Array
    d_hat: jax.Array
    s: jax.Array
    tau_cmd: jax.Array
    feasible: jax.Array
    torque_scale: jax.Array
    tension_cmd: jax.Array
    tension: jax.Array
    motor_torque: jax.Array
    slack: jax.Array
    at_limit: jax.Array
    stop_torque: jax.Array
    fingertip: jax.Array
    contact_force: jax.Array
    slip_velocity: jax.Array


def _integrate(tp: TendonPlant, step_fn, state: TendonState, u, tau_d, h):
    def accel(x, v):
        return tendons.acceleration(tp, TendonState(x[0], v[0], x[1], v[1]), u, tau_d)

    (q, th), (qd, thd) = step_fn(accel, (state.q, state.theta), (state.qd, state.thetad), h)
    return TendonState(q, qd, th, thd)


def _bad(tp: TendonPlant, st: TendonState):
    far = limits.outside_range(st.q, tp.link.q_min, tp.link.q_max, tp.limit_margin)
    return ~all_finite(st) | far | jnp.any(jnp.abs(st.qd) > QD_LIMIT)


def _contact_record(tp: TendonPlant, st: TendonState):
    tip = contact.fingertip(tp.link.length, st.q)
    if tp.contact is None:  # static
        return tip, jnp.zeros(2, tip.dtype), jnp.zeros((), tip.dtype)
    _, f_n, f_t, _, v_t = contact.contact_force(tp.contact, tp.link.length, st.q, st.qd)
    return tip, jnp.stack([f_n, f_t]), jnp.where(f_n > 0, v_t, 0.0)


def contact_stats(traj: TendonTrajectory, target_force, t_start=0.0, t_end=None) -> dict:
    """Grasp metrics over a window `[t_start, t_end]` s: contact-force error (N) and slip (m).

    `force_rmse = sqrt(mean((f_n - target)^2))`, `force_mae = mean |f_n - target|`, `slip =
    integral |v_t| dt` while in contact, `contact_fraction` (share of the window with `f_n > 0`),
    `peak_force` (N).
    """
    mask = window_mask(traj.t, t_start, t_end)
    f_n = traj.contact_force[:, 0]
    err = jnp.where(mask, f_n - target_force, 0.0)
    count = jnp.sum(mask)
    return {
        "force_rmse": jnp.sqrt(jnp.sum(err**2) / count),
        "force_mae": jnp.sum(jnp.abs(err)) / count,
        "slip": jnp.sum(jnp.where(mask, jnp.abs(traj.slip_velocity), 0.0)) * traj.dt,
        "contact_fraction": jnp.sum(mask & (f_n > 0)) / count,
        "peak_force": jnp.max(jnp.where(mask, f_n, 0.0)),
    }


def grasp_setup(
    tp: TendonPlant,
    q_contact=0.6,
    squeeze=0.3,
    q_start=0.1,
    start=0.05,
    duration=0.3,
    **contact_kwargs,
):
    """A grasp: approach, contact, squeeze. Returns `(plant with the object, scenario)`.

    The object is `contact.above(lengths, q_contact)` (a surface the tip touches at `q =
    q_contact` rad); the reference closes every joint from `q_start` to `q_contact + squeeze`
    (rad, minimum jerk from `start` over `duration` s), `squeeze` rad past the surface, so a
    position controller presses the object with the force its stiffness (or saturation) gives.
    """
    obj = contact.above(tp.link.length, q_contact, **contact_kwargs)
    ref = scenarios.grasp(
        amplitude=q_contact + squeeze - q_start, start=start, duration=duration, offset=q_start
    )
    return tendons.check(tp._replace(contact=obj)), scenarios.nominal()._replace(reference=ref)


def closed_loop(tp: TendonPlant, controller: Controller, gains, scenario: Scenario, config):
    """The initial carry, the scan body `body(carry, k) -> (carry, TendonStepRecord)` and the
    dtype of the tendon plant's closed loop (as `jaxfinger.sim.scan.closed_loop`)."""
    n = plants.n_joints(tp.link)
    dtype = jnp.result_type(tp.link.jbar)
    gains, scen = cast_inputs(gains, scenario, dtype)
    true = tendons.scale_inertia(tp, scen.inertia_scale)
    setup = loop_setup(tp, n, dtype, scen, config)
    nominal, h, step_fn = setup.nominal, setup.h, setup.step_fn
    st0 = tendons.rest_state(true, setup.q0, setup.qd0)
    obs0 = initial_observation(setup, st0.q, st0.qd)
    carry0 = _Carry(
        st0, controller.init(gains, nominal, obs0), jnp.asarray(False), jnp.asarray(jnp.inf, dtype)
    )

    def body(carry: _Carry, k):
        t = k * nominal.dt
        q_r, qd_r, qdd_r = scenarios.reference_at(setup.ref, t)
        st = carry.state
        out, ctrl_state = controller.step(
            gains, nominal, carry.ctrl_state, Observation(t, st.q, st.qd, q_r, qd_r, qdd_r)
        )
        tau_cmd = jnp.clip(out.tau, -nominal.torque_limit, nominal.torque_limit)
        alloc = tendons.distribute(true, tau_cmd)
        f_now = tendons.tension(true, st)
        u = tendons.motor_command(true, alloc.tension, f_now)
        noise_k = scenarios.held_noise(setup.dist, setup.noise, k, nominal.dt)

        def substep(state, j):
            tau_d = scenarios.deterministic_disturbance_at(setup.dist, t + j * h) + noise_k
            return _integrate(true, step_fn, state, u, tau_d, h), tau_d

        new_st, tau_d = jax.lax.scan(substep, st, jnp.arange(config.substeps, dtype=dtype))
        qdd0, _ = tendons.acceleration(true, st, u, tau_d[0])
        diverged, t_div, (kept_st, kept_ctrl) = freeze(
            carry.diverged, carry.t_diverged, _bad(true, new_st), t + nominal.dt,
            (new_st, ctrl_state), (st, carry.ctrl_state),
        )  # fmt: skip
        rec = TendonStepRecord(
            t,
            st,
            alloc.torque,
            (q_r, qd_r, qdd_r),
            tau_d,
            alloc.torque - nominal.jbar * qdd0,
            out.d_hat,
            out.s,
            tau_cmd,
            alloc.feasible,
            alloc.scale,
            alloc.tension,
            f_now,
            u,
            f_now <= 0,
            limits.at_limit(st.q, true.link.q_min, true.link.q_max),
            tendons.stop_torque(true, st),
            *_contact_record(true, st),
        )
        return _Carry(kept_st, kept_ctrl, diverged, t_div), rec

    return carry0, body, dtype


def run(tp: TendonPlant, controller: Controller, gains, scenario: Scenario, config: SimConfig):
    """The closed-loop `TendonTrajectory` (pure; jit-, vmap- and grad-able).

    Args as `jaxfinger.sim.rollout.run`; `config` resolved by `config.resolve(tp)`.
    """
    if not config.resolved:
        raise ValueError("run needs a resolved SimConfig: use config.resolve(tendon_plant)")
    carry0, body, _ = closed_loop(tp, controller, gains, scenario, config)
    final, rec = chunked_scan(body, carry0, config.n_steps)
    return TendonTrajectory(
        rec.t, rec.state.q, rec.state.qd, rec.state.theta, rec.state.thetad, rec.tau,
        rec.ref[0], rec.ref[1], rec.ref[2], rec.tau_d, rec.d, rec.d_hat, rec.s,
        final.diverged, final.t_diverged, *rec[8:],
    )  # fmt: skip


_run_jit = jax.jit(run, static_argnames=("controller", "config"))


def simulate(
    tp: TendonPlant,
    controller: Controller,
    gains=None,
    scenario: Scenario | None = None,
    config: SimConfig | None = None,
    *,
    jit: bool = True,
    **settings,
) -> TendonTrajectory:
    """Simulate the closed loop on a tendon plant (checked, config resolved, compiled).

    Arguments as `jf.simulate`; `config` (or its fields as keywords) is resolved with
    `tendons.resolve_config`.
    """
    gains = controller.default_gains if gains is None else gains
    scenario = scenarios.nominal() if scenario is None else scenario
    controller.validate(gains, n_joints=plants.n_joints(tp.link))
    if config is None:
        config = SimConfig(**settings)
    elif settings:
        raise ValueError(f"pass either config or its fields {sorted(settings)}, not both")
    cfg = config if config.resolved else tendons.resolve_config(config, tp)
    if is_concrete(scenario):
        scenarios.check(scenario, cfg.dt)
    gains, scenario = cast_inputs(gains, scenario, jnp.result_type(tp.link.jbar))
    return (_run_jit if jit else run)(tp, controller, gains, scenario, cfg)


@functools.partial(jax.jit, static_argnames=("dt", "substeps", "integrator"))
def open_loop(tp: TendonPlant, state0: TendonState, u, dt: float, substeps: int, integrator="rk4"):
    """Open-loop response to motor torques `u` (N, m) N m held over periods `dt` (s).

    No disturbance, no controller, no divergence freeze. Returns the states at `t_k = k dt`,
    `k = 0..N`, as a `TendonState` of `(N+1, .)` arrays, and the tensions `(N+1, m)` N.
    """
    step_fn = integrators.get(integrator)
    h = dt / substeps
    zero = jnp.zeros_like(state0.q)

    def body(st, u_k):
        u_k = jnp.clip(u_k, -tp.motor_torque_limit, tp.motor_torque_limit)

        def sub(s_, _):
            return _integrate(tp, step_fn, s_, u_k, zero, h), None

        new, _ = jax.lax.scan(sub, st, None, length=substeps)
        return new, new

    _, states = jax.lax.scan(body, state0, u)
    states = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), state0, states)
    tens = jax.vmap(lambda s: tendons.tension(tp, TendonState(*s)))(tuple(states))
    return states, tens
