"""Nonlinear disturbance observer (NDO): paper eq. (10) corrected, docs/paper_corrections.md sec. 1.

Continuous time, per joint, with the lumped model `Jbar q'' + d = tau` (eq. 4):

    d_hat = z - K Jbar q',        z' = K (tau - d_hat)                           (10)

so that `d_hat' = K (d - d_hat)` and, for constant `d`, `d_tilde(t) = d_tilde(0) exp(-K t)`
(eq. 15). With `|d'| <= L` the error is ultimately bounded by about `L / K`.

Discrete time (the controller runs at period `dt` with the torque held): we integrate
`d_hat' = K (d - d_hat)` exactly over one period, with `d` over the period measured from the
velocity increment and the held torque, `d_k = tau_{k-1} - Jbar (q'_k - q'_{k-1}) / dt`:

    d_hat_k = d_hat_{k-1} + (1 - exp(-K dt)) (d_k - d_hat_{k-1}).

This is eq. (10) (the `z` form, with `z = d_hat + K Jbar q'`) with an exponential rather than
a forward-Euler update, so a constant disturbance is estimated with error exactly
`d_tilde_0 exp(-K t_k)` on a rigid plant with `J = Jbar`, whatever `K dt` is.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class ObserverState(NamedTuple):
    d_hat: jax.Array  # (n,) N m, disturbance estimate
    qd_prev: jax.Array  # (n,) rad/s, measured velocity at the previous control step
    tau_prev: jax.Array  # (n,) N m, torque applied over the previous control period


def init(qd0) -> ObserverState:
    """Observer at rest: `d_hat = 0` (`z(0) = K Jbar q'(0)`), no torque applied yet."""
    qd0 = jnp.asarray(qd0)
    return ObserverState(jnp.zeros_like(qd0), qd0, jnp.zeros_like(qd0))


def update(gain_k, jbar, state: ObserverState, qd, dt) -> ObserverState:
    """One observer step at a new velocity measurement.

    Args:
      gain_k: observer gain K > 0, 1/s, scalar or (n,).
      jbar: (n,) kg m^2, nominal inertia.
      state: previous observer state.
      qd: (n,) rad/s, measured velocity now.
      dt: control period, s.

    Returns:
      The state with `d_hat` at the current time (``tau_prev`` still to be set by the caller
      via `record_torque` once the new torque is known).
    """
    d_meas = state.tau_prev - jbar * (qd - state.qd_prev) / dt
    alpha = -jnp.expm1(-gain_k * dt)  # 1 - exp(-K dt), accurate for small K dt
    d_hat = state.d_hat + alpha * (d_meas - state.d_hat)
    return ObserverState(d_hat, qd, state.tau_prev)


def record_torque(state: ObserverState, tau) -> ObserverState:
    """Store the torque that will actually be applied over the coming period."""
    return state._replace(tau_prev=tau)
