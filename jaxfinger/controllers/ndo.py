"""Shared wiring of the laws whose whole state is the disturbance observer."""

from __future__ import annotations

from collections.abc import Callable

from . import observer
from .base import Controller, ControlOutput, Nominal, Observation, saturate


def ndo_controller(law: Callable, **fields) -> Controller:
    """A `Controller` applying `tau = sat(law(gains, Jbar, obs, d_hat))` with the NDO as state.

    Each step first updates the observer with the new velocity measurement (gain `gains.K`),
    then evaluates the law with the fresh estimate, saturates, and records the applied torque
    for the observer's next update.

    Args:
      law: `(gains, jbar, obs, d_hat) -> (tau, s)`, unsaturated torque and sliding variable.
      **fields: the remaining `Controller` fields (name, default_gains, bounds, ...).
    """

    def init(gains, nominal: Nominal, obs: Observation):
        del gains, nominal
        return observer.init(obs.qd)

    def step(gains, nominal: Nominal, state, obs: Observation):
        state = observer.update(gains.K, nominal.jbar, state, obs.qd, nominal.dt)
        tau, s = law(gains, nominal.jbar, obs, state.d_hat)
        tau = saturate(tau, nominal)
        return ControlOutput(tau, state.d_hat, s), observer.record_torque(state, tau)

    return Controller(init=init, step=step, **fields)
