"""The closed loop as a scan body: controller at a fixed period, plant integrated in substeps.

Per control step `k` (time `t_k = k dt`): measure `(q, q')`, compute the saturated torque,
hold it over the period, and integrate the plant over `substeps` substeps of `h = dt/substeps`
with the disturbance evaluated at the start of each substep and held over it. The rollout
(`jaxfinger.sim.rollout`) and the cost path (`jaxfinger.sim.cost`) both scan this body.

A rollout that blows up (non-finite state, `|q| > 100 rad`, `|q'| > 1e4 rad/s`) is flagged: the
state is frozen at its last finite value, `diverged` is set and `t_diverged` records when.

This is the flexible-joint plant's loop; `closed_loop` hands a tendon plant to
`jaxfinger.sim.tendon_rollout`. What both loops share is in `jaxfinger.sim.loop`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..controllers.base import Controller, Observation
from ..dynamics import models, plants
from ..dynamics.plants import PlantState
from . import scenarios, tendon_rollout
from .config import SimConfig
from .loop import (
    CHUNK,
    Q_LIMIT,
    QD_LIMIT,
    LoopSetup,
    all_finite,
    as_dtype,
    cast_inputs,
    chunked_scan,
    freeze,
    initial_observation,
    loop_setup,
)
from .scenarios import Scenario

# The loop kit (`jaxfinger.sim.loop`) is re-exported: callers and benchmarks read it from here.
__all__ = [
    "CHUNK",
    "Carry",
    "LoopSetup",
    "QD_LIMIT",
    "Q_LIMIT",
    "StepRecord",
    "all_finite",
    "as_dtype",
    "cast_inputs",
    "chunked_scan",
    "closed_loop",
    "freeze",
    "initial_observation",
    "loop_setup",
]


class Carry(NamedTuple):
    """The scan carry: plant and controller state, divergence flag and time."""

    plant_state: PlantState
    ctrl_state: object
    diverged: jax.Array
    t_diverged: jax.Array


class StepRecord(NamedTuple):
    """What one control step records (values at `t_k`; `tau_d` per substep)."""

    t: jax.Array
    state: PlantState
    tau: jax.Array
    ref: tuple
    tau_d: jax.Array
    d: jax.Array
    d_hat: jax.Array
    s: jax.Array


def closed_loop(plant, controller: Controller, gains, scen: Scenario, cfg: SimConfig):
    """The initial carry, the scan body `body(carry, k) -> (carry, record)` and the dtype.

    Either plant model: a tendon plant gets `jaxfinger.sim.tendon_rollout.closed_loop`, whose
    record extends `StepRecord` (same first fields, so costs accumulate the same way).

    Args:
      plant: the true plant (its `jbar` and torque limit are also the controller's nominal
        model); `scen.inertia_scale` scales its inertia.
      controller: the control law (static).
      gains: its gains pytree (traced).
      scen: the scenario (traced).
      cfg: a resolved `SimConfig` (static).
    """
    if models.is_tendon(plant):
        return tendon_rollout.closed_loop(plant, controller, gains, scen, cfg)
    n = plants.n_joints(plant)
    dtype = jnp.result_type(plant.jbar)
    # The plant's dtype rules: gains and scenario numbers of another precision (e.g. float64
    # positions from a PSO under x64 with a float32 plant) are cast, so the scan carry is typed.
    gains, scen = cast_inputs(gains, scen, dtype)
    true_plant = plants.scale_inertia(plant, scen.inertia_scale)
    setup = loop_setup(plant, n, dtype, scen, cfg)
    nominal, h, step_fn = setup.nominal, setup.h, setup.step_fn
    ps0 = plants.rest_state(true_plant, setup.q0, setup.qd0, cfg.rigid)
    obs0 = initial_observation(setup, ps0.q, ps0.qd)
    carry0 = Carry(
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

    def body(carry: Carry, k):
        t = k * nominal.dt
        q_r, qd_r, qdd_r = scenarios.reference_at(setup.ref, t)
        ps = carry.plant_state
        out, ctrl_state = controller.step(
            gains, nominal, carry.ctrl_state, Observation(t, ps.q, ps.qd, q_r, qd_r, qdd_r)
        )
        tau = jnp.clip(out.tau, -true_plant.torque_limit, true_plant.torque_limit)
        noise_k = scenarios.held_noise(setup.dist, setup.noise, k, nominal.dt)

        def substep(state, j):
            tau_d = scenarios.deterministic_disturbance_at(setup.dist, t + j * h) + noise_k
            return integrate(state, tau, tau_d), tau_d

        new_ps, tau_d = jax.lax.scan(substep, ps, jnp.arange(cfg.substeps, dtype=dtype))
        qdd0, _ = plants.acceleration(true_plant, ps, tau, tau_d[0], cfg.rigid)
        d = tau - nominal.jbar * qdd0

        bad = (
            ~all_finite(new_ps)
            | jnp.any(jnp.abs(new_ps.q) > Q_LIMIT)
            | jnp.any(jnp.abs(new_ps.qd) > QD_LIMIT)
        )
        diverged, t_div, (kept_ps, kept_ctrl) = freeze(
            carry.diverged, carry.t_diverged, bad, t + nominal.dt,
            (new_ps, ctrl_state), (ps, carry.ctrl_state),
        )  # fmt: skip
        record = StepRecord(t, ps, tau, (q_r, qd_r, qdd_r), tau_d, d, out.d_hat, out.s)
        return Carry(kept_ps, kept_ctrl, diverged, t_div), record

    return carry0, body, dtype
