"""A recording made by MuJoCo: the MJCF of a plant simulated under a torque, for independent data.

    t, tau = jf.identify.excitation(plant, t_final=1.0)
    rec = jf.identify.mujoco_recording(plant, t, tau, key=jax.random.PRNGKey(0), noise=1e-4)
    ident = jf.identify(jf.plants.finger(), [rec], free=(...))   # against the MJCF's values

The plant is exported by `jf.plants.to_mjcf` (links, rotors, `fixed` tendons: the same
equations, `jaxfinger.dynamics.mjcf`) and stepped by MuJoCo (`mujoco.mj_step`) at `timestep`
s with MuJoCo's `integrator` ("RK4" as exported, or MuJoCo's "Euler" / "implicit" /
"implicitfast", which treat the damping implicitly). Sample `k`: `q` (and `theta`) read at
`t_k`, then `tau[k]` applied as `qfrc_applied` on the motor dofs for `round(dt / timestep)`
steps. The start is the plant at rest at `q0` (the tendon holding the passive load,
`plants.rest_state`). Gaussian noise of std `noise` rad (from `key`) is added to `q` and
`theta`. Needs the `mujoco` package (`pip install mujoco`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics import mjcf, models, plants
from .recording import Recording

__all__ = ["mujoco_recording"]

INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")


def mujoco_recording(
    plant,
    t,
    tau,
    q0=None,
    *,
    timestep: float = 1e-5,
    integrator: str = "RK4",
    noise: float = 0.0,
    key=None,
    theta: bool = True,
) -> Recording:
    """The response of `plant`'s MJCF model in MuJoCo to the torque `tau`, as a `Recording`.

    Args:
      plant: a flexible-joint or rigid `Plant` (a preset name works).
      t: (N,) s, uniform sample times (step = the control period `dt`).
      tau: (N, n) N m, the motor torque held over `[t_k, t_k+1)`.
      q0: (n,) rad, the start at rest (default: the middle of the joint range).
      timestep: MuJoCo's step, s; `dt / timestep` must be a whole number.
      integrator: MuJoCo's integrator, one of `INTEGRATORS`.
      noise: rad, std of the Gaussian measurement noise on `q` and `theta` (needs `key`).
      key: a `jax.random.PRNGKey` for the noise.
      theta: also record the motor angles.

    Returns:
      A `Recording` named `"mujoco"`.
    """
    import mujoco  # optional dependency: only this function needs it

    plant = models.as_plant(plant)
    if models.is_tendon(plant):
        raise ValueError("mujoco_recording simulates a flexible-joint or rigid Plant")
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {list(INTEGRATORS)}, got {integrator!r}")
    t, tau = np.asarray(t, float), np.asarray(tau, float)
    n = plants.n_joints(plant)
    if t.ndim != 1 or t.size < 3 or tau.shape != (t.size, n):
        raise ValueError(f"t must be (N,) with N >= 3 and tau (N, {n}), got {t.shape}, {tau.shape}")
    dt = float(t[1] - t[0])
    sub = round(dt / timestep)
    if not (sub >= 1 and abs(sub * timestep - dt) <= 1e-9 * dt):
        raise ValueError(f"timestep must divide the sample period {dt} s, got {timestep}")
    if noise < 0 or (noise > 0 and key is None):
        raise ValueError(f"noise must be >= 0 rad (and > 0 needs key), got {noise}")
    rigid = plants.is_rigid(plant)
    q0 = 0.5 * (np.asarray(plant.q_min) + np.asarray(plant.q_max)) if q0 is None else q0
    q0 = np.broadcast_to(np.asarray(q0, float), (n,))
    rest = plants.rest_state(plant, jnp.asarray(q0), jnp.zeros(n), rigid)
    text = mjcf.to_mjcf(plant, timestep=timestep)
    text = text.replace('integrator="RK4"', f'integrator="{integrator}"')
    model = mujoco.MjModel.from_xml_string(text)
    data = mujoco.MjData(model)
    qa, ta, _, td = mjcf.joint_addresses(model, n, rigid)
    data.qpos[qa] = q0
    if not rigid:
        data.qpos[ta] = np.asarray(rest.theta)
    mujoco.mj_forward(model, data)
    qs, ths = np.empty((t.size, n)), np.empty((t.size, n))
    for k in range(t.size):
        qs[k], ths[k] = data.qpos[qa], data.qpos[ta]
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[td] = tau[k]
        for _ in range(sub):
            mujoco.mj_step(model, data)
    if noise > 0:
        k1, k2 = jax.random.split(key)
        qs = qs + noise * np.asarray(jax.random.normal(k1, qs.shape, jnp.float32), float)
        ths = ths + noise * np.asarray(jax.random.normal(k2, ths.shape, jnp.float32), float)
    return Recording(t, tau, qs, theta=ths if theta else None, name="mujoco")
