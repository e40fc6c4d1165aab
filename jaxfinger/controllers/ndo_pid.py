"""NDO-PID: PID on the tracking error plus disturbance-observer compensation.

    tau = sat( Jbar (kp e + ki integral(e) dt + kd e') + d_hat ),   e' = q_r' - q' (measured q').

ASSUMPTION: Table 1's PID gains (kp = 50, ki = 0.5, kd = 2) are read in the same
`Jbar`-normalised (acceleration) units as the three sliding-mode laws, which are all scaled by
`Jbar` (eqs. 18, 20). On the finger-scale plant, absolute units (N m/rad) would give
`kp / Jbar = 1.4e5 s^-2`, far above the tendon resonance. The integral is a forward-Euler sum at
the control period, without anti-windup (as in the paper).
"""

from __future__ import annotations

from typing import NamedTuple

import jax

from . import observer
from .base import (
    NONNEGATIVE,
    POSITIVE,
    Controller,
    ControlOutput,
    Nominal,
    Observation,
    SearchRange,
    saturate,
    tracking_error,
)


class PIDGains(NamedTuple):
    kp: jax.Array | float = 50.0  # 1/s^2 (times Jbar: N m/rad)
    ki: jax.Array | float = 0.5  # 1/s^3
    kd: jax.Array | float = 2.0  # 1/s
    K: jax.Array | float = 40.205  # 1/s, observer gain (same as the other NDO laws)


class PIDState(NamedTuple):
    observer: observer.ObserverState
    integral: jax.Array  # (n,) rad s, integral of e


BOUNDS = {"kp": NONNEGATIVE, "ki": NONNEGATIVE, "kd": NONNEGATIVE, "K": POSITIVE}

# Widened (issue 14): in [1, 1e4] x [0.1, 300] the robust-tuned optima sat on faces (kp
# 9,992-10,000; kd 299.5); in a [1, 1e6] x [0.1, 3e3] box they are interior, kp 1.29e4-1.38e4,
# kd 67-85 (20 x 20 PSO, 8 seeds, 2 s; docs/tuning.md). Ceilings: sqrt(kp) = 316 rad/s at 1e5
# is above the 226 rad/s (36 Hz) tendon resonance (kp dt^2 = 0.1 at dt = 1 ms); kd dt = 1 at
# 1e3, half the kd dt < 2 sampling limit of the derivative term.
SEARCH_SPACE = {
    "kp": SearchRange(1.0, 1e5, log=True),
    "kd": SearchRange(0.1, 1e3, log=True),
    "K": SearchRange(5.0, 500.0, log=True),
}


def control_law(gains: PIDGains, jbar, obs: Observation, integral, d_hat):
    """Unsaturated torque, (n,) N m."""
    e, ed = tracking_error(obs)
    return jbar * (gains.kp * e + gains.ki * integral + gains.kd * ed) + d_hat


def make() -> Controller:
    def init(gains, nominal: Nominal, obs: Observation):
        del gains, nominal
        return PIDState(observer.init(obs.qd), jax.numpy.zeros_like(obs.q))

    def step(gains: PIDGains, nominal: Nominal, state: PIDState, obs: Observation):
        obs_state = observer.update(gains.K, nominal.jbar, state.observer, obs.qd, nominal.dt)
        e = obs.q_ref - obs.q
        tau = saturate(
            control_law(gains, nominal.jbar, obs, state.integral, obs_state.d_hat), nominal
        )
        new = PIDState(observer.record_torque(obs_state, tau), state.integral + e * nominal.dt)
        return ControlOutput(tau, obs_state.d_hat, e), new

    return Controller(
        name="ndo_pid",
        init=init,
        step=step,
        default_gains=PIDGains(),
        bounds=BOUNDS,
        search_space=SEARCH_SPACE,
        description="NDO + PID",
    )
