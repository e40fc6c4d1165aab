"""Rollouts: the closed loop scanned over the horizon, stored as a `Trajectory`.

    traj = jf.simulate(plant, ctrl, gains, scenario, t_final=2.0)      # checked, compiled
    traj = jf.rollout.run(plant, ctrl, gains, scenario, config)        # pure, traceable
    batch = jf.rollout.simulate_batch(plant, ctrl, gains, scenarios, config)   # one vmap

`run` is the pure function (a resolved `SimConfig` is its only static input), so `jax.vmap` over
gains, plants or scenarios and `jax.grad` through it just work; `simulate` checks its inputs
once, resolves the configuration and calls the compiled `run`.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import jax
import jax.numpy as jnp

from ..controllers import as_controller
from ..controllers.base import Controller
from ..dynamics import models
from ..dynamics.plants import Plant
from . import scenarios, tendon_rollout
from .batch import stack
from .config import SimConfig, is_concrete
from .loop import cast_inputs, chunked_scan
from .scan import closed_loop
from .scenarios import Scenario
from .trajectory import Trajectory

__all__ = ["Trajectory", "config_of", "run", "simulate", "simulate_batch", "simulation_config"]


def config_of(config: SimConfig | None, settings: dict) -> SimConfig:
    """A `SimConfig` from either a config object or its fields as keywords (not both)."""
    if config is None:
        return SimConfig(**settings)
    if not isinstance(config, SimConfig):
        raise TypeError(f"config must be a SimConfig, got {type(config).__name__}")
    if settings:
        raise ValueError(f"pass either config or its fields {sorted(settings)}, not both")
    return config


def run(plant: Plant, controller: Controller, gains, scenario: Scenario, config: SimConfig):
    """The whole closed-loop `Trajectory` (pure; jit-, vmap- and grad-able).

    Args:
      plant: true plant; its `jbar` and torque limit are the controller's nominal model.
      controller: the control law (static).
      gains: the controller's gains pytree.
      scenario: reference, disturbance, initial error, inertia scale and noise key.
      config: a resolved `SimConfig` (`config.resolve(plant)`), static.

    Returns:
      `Trajectory` with time-leading arrays `(n_steps, ...)`.
    """
    if models.is_tendon(plant):  # tendon-space plant: its own closed loop
        return tendon_rollout.run(plant, controller, gains, scenario, config)
    if not config.resolved:
        raise ValueError("run needs a resolved SimConfig: use config.resolve(plant)")
    carry0, body, _ = closed_loop(plant, controller, gains, scenario, config)
    final, rec = chunked_scan(body, carry0, config.n_steps)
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


_run_jit = jax.jit(run, static_argnames=("controller", "config"))


def simulate(
    plant: Plant,
    controller: Controller,
    gains=None,
    scenario: Scenario | None = None,
    config: SimConfig | None = None,
    *,
    jit: bool = True,
    **settings,
) -> Trajectory:
    """Simulate the closed loop and return the whole `Trajectory`.

    Args:
      plant: physical parameters (`jf.plants.finger()`, ...), or a preset name (`"finger"`).
      controller: a `Controller` (`jf.controllers.get(name)`), or a registry name
        (`"ndo_nftsm"`).
      gains: the controller's gains pytree, or a dict of some gains (the others default);
        default `controller.default_gains`.
      scenario: reference, disturbance, initial error, inertia scale, key; default
        `jf.scenarios.nominal()`.
      config: a `SimConfig`; or give its fields as keywords (`t_final=2.0`, `dt`, `substeps`,
        `integrator`, `model`; defaults: 6 s, 1 ms, recommended, RK4, auto), resolved for the
        plant and the scenario's true plant (`SimConfig.resolve_for`).
      jit: compile (default); `False` runs the same code op by op.

    Returns:
      `Trajectory` with time-leading arrays.

    Raises:
      TypeError: a plant or controller of the wrong type (e.g. swapped), or a gain that is not
        a number; ValueError: a value outside its range, naming it.
    """
    plant = models.as_plant(plant)  # a preset name ("finger") is accepted, as by sweep/tune
    controller = as_controller(controller)
    if models.is_tendon(plant):  # tendon-space plant: its own closed loop
        return tendon_rollout.simulate(
            plant, controller, gains, scenario, config, jit=jit, **settings
        )
    gains = controller.default_gains if gains is None else gains
    if isinstance(gains, dict):  # {"k1": 20.0}: the defaults with these replaced
        gains = controller.gains(**gains)
    scenario = scenarios.nominal() if scenario is None else scenario
    controller.validate(gains, n_joints=models.n_joints(plant))
    cfg = config_of(config, settings).resolve_for(plant, scenario)
    if is_concrete(scenario):
        scenarios.check(scenario, cfg.dt)
    # One jit cache entry whatever the leaf types: Python floats (weakly typed, e.g.
    # `default_gains`), NumPy scalars and arrays would otherwise each compile anew.
    gains, scenario = cast_inputs(gains, scenario, jnp.result_type(plant.jbar))
    fn = _run_jit if jit else run
    return fn(plant, controller, gains, scenario, cfg)


@functools.partial(jax.jit, static_argnames=("controller", "config"))
def _run_batch(plant, controller, gains, scenario_batch, config: SimConfig):
    return jax.vmap(run, in_axes=(None, None, None, 0, None))(
        plant, controller, gains, scenario_batch, config
    )


def simulate_batch(
    plant: Plant,
    controller: Controller,
    gains,
    scenario_list: Sequence[Scenario],
    config: SimConfig,
) -> Trajectory:
    """Simulate one controller on many scenarios in one compiled, vmapped call.

    Args:
      plant: nominal plant (each scenario's `inertia_scale` gives the true one).
      controller: the controller (static).
      gains: its gains pytree (an argument, never closed over).
      scenario_list: concrete scenarios (validated here), e.g. one per noise seed.
      config: a resolved `SimConfig` (e.g. `simulation_config`), or one to resolve here against
        the plant at every scenario's inertia scale.

    Returns:
      A `Trajectory` whose arrays have a leading batch axis `(B, ...)`.
    """
    plant = models.check(models.as_plant(plant))  # also when the config comes resolved
    controller = as_controller(controller)
    controller.validate(gains, n_joints=models.n_joints(plant))
    if not config.resolved:
        config = config.resolve(
            plant, *(models.scale_inertia(plant, s.inertia_scale) for s in scenario_list)
        )
    for scen in scenario_list:
        scenarios.check(scen, config.dt)
    dtype = jnp.result_type(plant.jbar)
    gains, batch = cast_inputs(gains, stack(list(scenario_list)), dtype)
    return _run_batch(plant, controller, gains, batch, config)


def simulation_config(
    plant: Plant,
    *,
    t_final: float,
    dt: float = 1e-3,
    integrator: str = "rk4",
    inertia_scales: Sequence[float] = (1.0,),
) -> SimConfig:
    """A `SimConfig` resolved for `plant` at every inertia scale (substeps stable for all)."""
    true_plants = [models.scale_inertia(plant, f) for f in inertia_scales]
    return SimConfig(t_final=t_final, dt=dt, integrator=integrator).resolve(plant, *true_plants)
