"""`Trajectory`: a stored rollout, time leading (what `jf.simulate` returns)."""

from __future__ import annotations

from typing import NamedTuple

import jax

__all__ = ["Trajectory"]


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
