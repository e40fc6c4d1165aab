"""The tendon-space presets: `finger_tendon()` and `finger3_tendon()` (each a `TendonPlant`).

No contact: `tp._replace(contact=contact.wall(x))` adds an object. Every value: docs/tendons.md
(sources and ASSUMPTIONS).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from . import distribution, joint_plant, joint_presets
from .joint_plant import Plant
from .tendon_plant import TendonPlant, check, reflected_motor_inertia

__all__ = ["PRESETS", "finger3_tendon", "finger_tendon", "get"]

_MOMENT_ARM = (0.010, 0.008, 0.007)  # m, flexor moment arms (Gym moment arms, joint_presets.py)
_EXTENSOR_ARM_N1 = (0.010, 0.006, 0.004)  # m, common extensor of the n+1 finger (ASSUMPTION)
_PULLEY = 0.010  # m, ASSUMPTION: = MCP moment arm, motor angle ~ joint-equivalent angle
_ROTOR = 1e-4  # kg m^2, half the Menagerie armature: a pair reflects 2e-4 to the MCP
_K_TENDON = 25e3  # N/m, = 5 N m/rad / (2 r^2): inside the 10-50 kN/m of docs/paper_corrections
_C_TENDON = 50.0  # N s/m, = 0.01 N m s/rad / (2 r^2) (ASSUMPTION, as joint_presets._KD_PROXIMAL)
_PRETENSION = 10.0  # N, ASSUMPTION (~11 % of f_max)
_F_MIN = 2.0  # N, ASSUMPTION: taut margin
_F_MAX = 90.0  # N, = 0.9 N m / 10 mm: Gym force range (joint_presets._TORQUE_LIMIT)
_STOP_FREQUENCY = 2 * math.pi * 40.0  # rad/s, ASSUMPTION: stop resonance 40 Hz (~tendon's)
_STOP_DAMPING_RATIO = 0.5  # ASSUMPTION, relative to the link inertia alone (see _build)
_LIMIT_MARGIN = 1.0  # rad, ASSUMPTION: > 20x the stop penetration at full torque (26x on finger)


def _rigid_links(base: Plant) -> Plant:
    zeros = jnp.zeros_like(base.mass)
    return base._replace(
        motor_inertia=zeros,
        motor_damping=zeros,
        tendon_stiffness=jnp.full_like(base.mass, jnp.inf),
        tendon_damping=zeros,
    )


def _build(base: Plant, routing, motor_damping) -> TendonPlant:
    routing = jnp.asarray(np.asarray(routing, dtype=float))
    n, m = routing.shape
    ones = jnp.ones(m)
    link = _rigid_links(base)
    rotor, pulley = _ROTOR * ones, _PULLEY * ones
    jbar = jnp.diag(joint_plant.inertia_matrix(link, link.spring_rest)) + reflected_motor_inertia(
        routing, rotor, pulley
    )
    tau_max = distribution.max_joint_torque(routing, _F_MIN * ones, _F_MAX * ones)
    link = link._replace(jbar=jbar, torque_limit=jnp.asarray(tau_max))
    # Stops: k_s = jbar w_s^2 (40 Hz with the rotors attached), c_s = 2 zeta sqrt(k_s J_ii):
    # damping ratio zeta relative to the link alone, which is what hits the stop (the rotors
    # follow through the elastic tendons). Critical damping on jbar would add a 1e5 1/s mode on
    # the light distal link of finger3 (57 RK4 substeps instead of 11).
    k_stop = jbar * _STOP_FREQUENCY**2
    j_link = jnp.diag(joint_plant.inertia_matrix(link, link.spring_rest))
    tp = TendonPlant(
        link=link,
        routing=routing,
        motor_inertia=rotor,
        motor_damping=jnp.asarray(motor_damping) * ones,
        pulley_radius=pulley,
        motor_torque_limit=_F_MAX * _PULLEY * ones,
        tendon_stiffness=_K_TENDON * ones,
        tendon_damping=_C_TENDON * ones,
        pretension=_PRETENSION * ones,
        tension_width=jnp.asarray(0.0),
        f_min=_F_MIN * ones,
        f_max=_F_MAX * ones,
        f_internal=jnp.asarray(_PRETENSION),
        tension_gain=jnp.asarray(0.0),
        stop_stiffness=k_stop,
        stop_damping=2 * _STOP_DAMPING_RATIO * jnp.sqrt(k_stop * j_link),
        limit_margin=jnp.asarray(_LIMIT_MARGIN),
    )
    return check(tp)


def finger_tendon() -> TendonPlant:
    """`plants.finger()`'s link on an antagonistic pair (flexor, extensor), 10 mm moment arms.

    Rotor damping is half `finger()`'s motor damping, so that with both tendons taut the pair
    reduces exactly to `finger()` (module docstring). Joint torque limit 0.88 N m
    (`r (f_max - f_min)`).
    """
    base = joint_presets.finger()
    r = _MOMENT_ARM[0]
    return _build(base, [[r, -r]], base.motor_damping[0] / 2)


def finger3_tendon() -> TendonPlant:
    """`plants.finger3()`'s links on n + 1 = 4 tendons (Robonaut-2 style architecture).

    Routing (m; rows MCP, PIP, DIP; columns: deep flexor to the distal link, superficial flexor
    to the middle link, proximal flexor, common extensor):

        [[r1, r1, r1, -e1],
         [r2, r2,  0, -e2],
         [r3,  0,  0, -e3]]

    `r = (10, 8, 7)` mm (the Gym moment arms), `e = (10, 6, 4)` mm (ASSUMPTION: extensor arms
    smaller distally, as in human fingers); the null vector is positive because `e1/r1 > e2/r2
    > e3/r3`. Rotor damping: `finger3()`'s MCP motor damping / 2 for every rotor (ASSUMPTION).
    """
    base = joint_presets.finger3()
    r1, r2, r3 = _MOMENT_ARM
    e1, e2, e3 = _EXTENSOR_ARM_N1
    routing = [[r1, r1, r1, -e1], [r2, r2, 0.0, -e2], [r3, 0.0, 0.0, -e3]]
    return _build(base, routing, base.motor_damping[0] / 2)


PRESETS = {"finger_tendon": finger_tendon, "finger3_tendon": finger3_tendon}


def get(name: str) -> TendonPlant:
    """A tendon preset by name: one of `PRESETS`."""
    if name not in PRESETS:
        raise ValueError(f"unknown tendon plant {name!r}; valid names: {sorted(PRESETS)}")
    return PRESETS[name]()
