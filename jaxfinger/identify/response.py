"""The open-loop response of a plant to a recorded torque: what the fit compares to the data.

Per sample `k`: hold `tau[k] + offset` over `[t_k, t_k+1)` and integrate the plant in
`substeps` substeps of `h = dt / substeps` with the integrator of the closed loop
(`jaxfinger.sim.scan`: the same `plants.acceleration` / `tendons.acceleration`, the same
`integrators` step), no disturbance, no controller. The recorded torque is what the motors
applied, so it is not clipped at the torque limit (a tendon plant clips its motor torques at
`motor_torque_limit`, as `tendon_rollout.open_loop` does). One `lax.scan` (chunked as the
closed loop's, `sim.loop.chunked_scan`), pure: jit-, vmap- and jacfwd-able in the plant.

    q, theta = response.angles(plant, state0, tau, dt, substeps)      # (N, n), (N, m)
    end, states = response.run(plant, state0, tau, dt, substeps)    # whole states, t_N
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..dynamics import integrators, models, plants, tendons
from ..dynamics.plants import PlantState
from ..dynamics.tendons import TendonState
from ..sim.loop import chunked_scan

__all__ = ["angles", "initial_state", "run", "state_type"]


def state_type(plant):
    """The state NamedTuple of `plant`'s model (`PlantState` or `TendonState`)."""
    return TendonState if models.is_tendon(plant) else PlantState


def initial_state(plant, q0, qd0, rigid: bool = False):
    """The state at rest with link `(q0, q0')`: the tendon holds the passive load
    (`plants.rest_state` / `tendons.rest_state`)."""
    if models.is_tendon(plant):
        return tendons.rest_state(plant, q0, qd0)
    return plants.rest_state(plant, q0, qd0, rigid)


def _stepper(plant, integrator: str, rigid: bool):
    """`step(state, u, h) -> state`: one substep of the plant under the held torque `u`."""
    step_fn = integrators.get(integrator)
    tendon = models.is_tendon(plant)

    def step(st, u, h):
        zero = jnp.zeros_like(st.q)
        if tendon:
            u = jnp.clip(u, -plant.motor_torque_limit, plant.motor_torque_limit)

            def accel(x, v):
                return tendons.acceleration(plant, TendonState(x[0], v[0], x[1], v[1]), u, zero)

            (q, th), (qd, thd) = step_fn(accel, (st.q, st.theta), (st.qd, st.thetad), h)
            return TendonState(q, qd, th, thd)
        if rigid:

            def accel_rigid(x, v):
                s = PlantState(x[0], v[0], x[0], v[0])
                return plants.acceleration(plant, s, u, zero, True)[:1]

            (q,), (qd,) = step_fn(accel_rigid, (st.q,), (st.qd,), h)
            return PlantState(q, qd, q, qd)

        def accel(x, v):
            return plants.acceleration(plant, PlantState(x[0], v[0], x[1], v[1]), u, zero)

        (q, th), (qd, thd) = step_fn(accel, (st.q, st.theta), (st.qd, st.thetad), h)
        return PlantState(q, qd, th, thd)

    return step


def angles(
    plant, state0, tau, dt: float, substeps: int, integrator: str = "rk4", rigid: bool = False
):
    """Link and motor angles at the sample times of an open-loop response.

    Args:
      plant: a `Plant` or `TendonPlant` (traced: a pytree of arrays).
      state0: its state at `t_0` (`PlantState` or `TendonState`).
      tau: (N, m) N m, motor torque held over `[t_k, t_k+1)` (the last row is not used).
      dt: s, sample period (static).
      substeps: plant substeps per sample (static).
      integrator: `"rk4"` or `"euler"` (static).
      rigid: static; the rigid joint model (`theta = q`).

    Returns:
      `(q, theta)`: (N, n) rad and (N, m) rad at `t_k`, `k = 0..N-1` (row 0 is `state0`'s).
    """
    step = _stepper(plant, integrator, rigid)
    h = dt / substeps
    n_samples = tau.shape[0]

    def body(st, k):
        u = tau[k]

        def sub(s_, _):
            return step(s_, u, h), None

        new, _ = jax.lax.scan(sub, st, None, length=substeps)
        return new, (st.q, st.theta)

    _, (q, theta) = chunked_scan(body, state0, n_samples)
    return q, theta


def run(plant, state0, tau, dt: float, substeps: int, integrator: str = "rk4", rigid: bool = False):
    """`(state at t_N, states at t_0..t_N-1)`: the whole state (`PlantState`/`TendonState`,
    leaves (N, n) / (N, m)) at every sample and after the last sample's torque (every row of
    `tau` used). Multiple shooting compares a segment's end with the next one's initial state.
    The steps of `angles` (the same numbers), with the velocities stacked too."""
    step = _stepper(plant, integrator, rigid)
    h = dt / substeps

    def body(st, k):
        u = tau[k]

        def sub(s_, _):
            return step(s_, u, h), None

        new, _ = jax.lax.scan(sub, st, None, length=substeps)
        return new, st

    return chunked_scan(body, state0, tau.shape[0])
