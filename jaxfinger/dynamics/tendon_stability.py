"""Stability of the tendon plant's time stepping: linearisations, eigenvalues, substeps.

The rule of `jaxfinger.dynamics.stability` for the flexible-joint plant, applied to the
tendon plant's linearisations at rest and inside the joint stops (and pressing a contact).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from . import checks, integrators, joint_plant
from . import contact as contact_mod
from .tendon_plant import (
    TendonPlant,
    TendonState,
    acceleration,
    check,
    n_tendons,
    rest_state,
    tension,
)

__all__ = ["plant_eigenvalues", "recommended_substeps", "resolve_config"]


def _field(tp: TendonPlant, u):
    n, m = joint_plant.n_joints(tp.link), n_tendons(tp)

    def field(y):
        q, th, qd, thd = y[:n], y[n : n + m], y[n + m : 2 * n + m], y[2 * n + m :]
        qdd, thdd = acceleration(tp, TendonState(q, qd, th, thd), u, jnp.zeros(n, y.dtype))
        return jnp.concatenate([qd, thd, qdd, thdd])

    return field


def _linearisation_points(tp: TendonPlant):
    """`(plant, y, state)` triples: at rest at `q_rest` and just inside each stop (all joints),
    with rest tensions; with a contact, the same states again with the object moved so that the
    fingertip presses it with `f_ref = max_i tau_max,i / (sum of the link lengths from joint i)`
    (the largest tip force the joint torque limits give) at zero slip velocity, where the
    smoothed friction is stiffest (`mu f_ref / v_s`)."""
    link = tp.link
    free = tp._replace(contact=None)
    out = []
    for q in (link.spring_rest, link.q_max + 1e-3, link.q_min - 1e-3):
        st = rest_state(free, q, jnp.zeros_like(q))
        out.append((free, jnp.concatenate([st.q, st.theta, st.qd, st.thetad]), st))
    if tp.contact is not None:
        lever = jnp.cumsum(link.length[::-1])[::-1]
        f_ref = jnp.max(link.torque_limit / lever)
        depth = f_ref / jnp.maximum(tp.contact.stiffness, 1e-12)
        for plant, y, st in list(out):
            tip = contact_mod.fingertip(link.length, st.q)
            pressed = tp.contact._replace(point=tip + depth * tp.contact.normal)
            out.append((plant._replace(contact=pressed), y, st))
    return out


@jax.jit
def _jacobians(tp: TendonPlant):
    out = []
    for plant, y, st in _linearisation_points(tp):
        u = plant.pulley_radius * tension(plant, st)
        out.append(jax.jacfwd(_field(plant, u))(y))
    return jnp.stack(out)


@functools.partial(jax.jit, static_argnames=("integrator",))
def _step_jacobians(tp: TendonPlant, h, integrator: str):
    step_fn = integrators.get(integrator)
    n, m = joint_plant.n_joints(tp.link), n_tendons(tp)
    k = n + m
    out = []
    for plant, y, st in _linearisation_points(tp):
        field = _field(plant, plant.pulley_radius * tension(plant, st))

        def one(y_, field=field):
            acc = lambda x, v: field(jnp.concatenate([x, v]))[k:]  # noqa: E731
            x, v = step_fn(acc, y_[:k], y_[k:], h)
            return jnp.concatenate([x, v])

        out.append(jax.jacfwd(one)(y))
    return jnp.stack(out)


def plant_eigenvalues(tp: TendonPlant) -> np.ndarray:
    """Eigenvalues (1/s) of the linearisations of `_linearisation_points`, (3 or 6, 2(n+m))."""
    jac = np.asarray(_jacobians(tp), dtype=float)
    return np.stack([np.linalg.eigvals(j) for j in jac])


def _radius(tp: TendonPlant, h, integrator) -> float:
    """Largest spectral radius of the linearised steps, relative to the exact growth.

    Inside a stop of a curled finger gravity can make a linearisation physically unstable
    (`Re lambda > 0`); its exact step grows by `exp(h max Re lambda)`, which is not a numerical
    instability, so each radius is divided by that growth.
    """
    jac = np.asarray(_step_jacobians(tp, h, integrator), dtype=float)
    lam = plant_eigenvalues(tp)
    out = []
    for j, lam_j in zip(jac, lam, strict=True):
        growth = math.exp(h * max(0.0, float(np.max(lam_j.real))))
        out.append(float(np.max(np.abs(np.linalg.eigvals(j)))) / growth)
    return max(out)


def recommended_substeps(tp: TendonPlant, dt: float, integrator: str = "rk4") -> int:
    """Substeps per control period: the rule of `stability.recommended_substeps`, applied to the
    linearisations at rest and inside the stops (oscillatory `|lambda| h <= ACCURACY_TARGET`,
    real `|lambda| h <= REAL_MODE_LIMIT`, then a stable linearised step)."""
    lam = plant_eigenvalues(tp).ravel()
    osc = np.abs(lam.imag) > 1e-9 * np.maximum(np.abs(lam), 1.0)
    needs = [0.0]
    if np.any(osc):
        needs.append(np.max(np.abs(lam[osc])) / integrators.ACCURACY_TARGET[integrator])
    if np.any(~osc):
        needs.append(np.max(np.abs(lam[~osc])) / integrators.REAL_MODE_LIMIT[integrator])
    sub = max(1, math.ceil(max(needs) * dt - 1e-9))
    while _radius(tp, dt / sub, integrator) > 1.0 + 1e-9:
        sub = max(sub + 1, int(sub * 1.25))
        if sub > 100_000:
            raise ValueError("tendon plant: no stable substep count below 100000 (check it)")
    return sub


def resolve_config(config, *plant_list: TendonPlant):
    """A resolved `SimConfig` for tendon plants (`model="flexible"`, substeps filled in/checked)."""
    if not plant_list:
        raise ValueError("resolve_config needs at least one tendon plant")
    if config.model == "rigid":
        raise ValueError("model='rigid' has no meaning for a tendon plant; use 'auto'")
    for tp in plant_list:
        check(tp)
    if config.substeps is None:
        sub = max(recommended_substeps(tp, config.dt, config.integrator) for tp in plant_list)
    else:
        sub = config.substeps
        for tp in plant_list:
            radius = _radius(tp, config.dt / sub, config.integrator)
            if radius > 1.0 + 1e-9:
                raise checks.UnstableError(
                    f"substeps={sub} is unstable for this tendon plant with integrator "
                    f"{config.integrator!r} (spectral radius {radius:.4f} > 1); use the default "
                    f"substeps=None ({recommended_substeps(tp, config.dt, config.integrator)})"
                )
    return config.replace(substeps=int(sub), model="flexible")
