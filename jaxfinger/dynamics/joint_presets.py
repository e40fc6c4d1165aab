"""The flexible-joint finger presets: `finger3()`, `finger()` and `liu()` (each a `Plant`).

Sources: docs/paper_corrections.md sec. 2 (Shadow Hand models in MuJoCo Menagerie and OpenAI
Gym), Liu Jinkun, "Sliding Mode Control Design and MATLAB Simulation", 4th ed. (NDO example).
Every preset of either model by name: `jaxfinger.dynamics.models.get` (also `jf.plants.get`).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .joint_plant import Plant, check, nominal_inertia

__all__ = ["PRESETS", "finger", "finger3", "liu"]

# Shadow Hand link masses (kg) and lengths (m), proximal -> distal. The distal length 0.026 m is
# the Shadow Hand's distal phalanx (ASSUMPTION: docs/paper_corrections.md gives its mass only).
_SHADOW_MASS = (0.030, 0.017, 0.013)
_SHADOW_LENGTH = (0.045, 0.025, 0.026)
_MOTOR_INERTIA = 2e-4  # kg m^2, Menagerie armature
# N m s/rad, Menagerie joint damping (Gym: 0.1). MuJoCo applies it to a rigid joint whose inertia
# is link + armature; we split it between link and motor in proportion to their inertias
# (ASSUMPTION), so the rigid limit (b + D) is Menagerie's and every link has the same time
# constant (J + M) / 0.05, about 7 ms.
_JOINT_DAMPING = 0.05
_KS_PROXIMAL = 5.0  # N m/rad, ASSUMPTION: n*k_t*r^2 with k_t 10-50 kN/m, r = 10 mm
_KD_PROXIMAL = 0.01  # N m s/rad, ASSUMPTION
_MOMENT_ARM = (0.010, 0.008, 0.007)  # m, Gym tendon moment arms
_TORQUE_LIMIT = (0.9, 0.9, 0.72)  # N m, Gym actuator force range x moment arm
_Q_MIN = (-0.26, 0.0, 0.0)  # rad, Shadow joint ranges
_Q_MAX = (1.57, 1.57, 1.57)
_RETURN_SPRING = 0.01  # N m/rad, ASSUMPTION: ~1 % of the torque limit per rad
_GRAVITY = 9.81


def _vec(values):
    return jnp.asarray(np.asarray(values, dtype=float))


def _extended_joint_inertia(mass, length, com, link_inertia):
    """Inertia about each joint of all links distal to it, finger extended, (n,) kg m^2."""
    n = len(mass)
    out = np.zeros(n)
    for j in range(n):
        start = np.cumsum(length) - length  # joint positions along the finger
        offsets = start[j:] - start[j] + com[j:]
        out[j] = np.sum(link_inertia[j:] + mass[j:] * offsets**2)
    return out


def _finalize(plant: Plant) -> Plant:
    return check(plant._replace(jbar=nominal_inertia(plant)))


def finger3() -> Plant:
    """Three-link planar finger (MCP, PIP, DIP), one tendon and motor per joint.

    Links are uniform rods (ASSUMPTION): centre of mass at mid-length, `I = m l^2 / 12`.
    Tendon stiffness and damping scale with the squared moment arm (`Ks = n k_t r^2`), 5 N m/rad
    and 0.01 N m s/rad at the MCP (ASSUMPTIONS, docs/paper_corrections.md sec. 2). The
    extended-finger MCP inertia is 1.68e-4 kg m^2 (notes: about 1.8e-4).
    """
    mass = np.asarray(_SHADOW_MASS)
    length = np.asarray(_SHADOW_LENGTH)
    arm = np.asarray(_MOMENT_ARM) / _MOMENT_ARM[0]
    link_inertia = mass * length**2 / 12.0
    # Diagonal of J(0) of the chain: each joint carries every link distal to it.
    joint_inertia = _extended_joint_inertia(mass, length, 0.5 * length, link_inertia)
    link_share = joint_inertia / (joint_inertia + _MOTOR_INERTIA)
    plant = Plant(
        mass=_vec(mass),
        length=_vec(length),
        com=_vec(0.5 * length),
        link_inertia=_vec(link_inertia),
        gravity=jnp.asarray(_GRAVITY),
        link_damping=_vec(_JOINT_DAMPING * link_share),
        spring_stiffness=_vec([_RETURN_SPRING] * 3),
        spring_rest=_vec([0.0] * 3),
        motor_inertia=_vec([_MOTOR_INERTIA] * 3),
        motor_damping=_vec(_JOINT_DAMPING * (1.0 - link_share)),
        tendon_stiffness=_vec(_KS_PROXIMAL * arm**2),
        tendon_damping=_vec(_KD_PROXIMAL * arm**2),
        torque_limit=_vec(_TORQUE_LIMIT),
        q_min=_vec(_Q_MIN),
        q_max=_vec(_Q_MAX),
        jbar=_vec([0.0] * 3),
    )
    return _finalize(plant)


def finger() -> Plant:
    """One-joint finger: the whole extended Shadow finger as one rigid link about the MCP.

    Mass 0.060 kg, centre of mass 45.5 mm from the MCP and inertia about the MCP 1.68e-4
    kg m^2, all computed from the `finger3()` links; MCP tendon, motor, damping, torque limit and
    joint range. Nominal `Jbar = J + M = 3.68e-4 kg m^2`. Tendon resonance about 36 Hz.
    """
    three = finger3()
    m = three.mass
    total_mass = jnp.sum(m)
    # COM distances of the three links from the MCP along the extended finger.
    offsets = jnp.cumsum(three.length) - three.length + three.com
    com = jnp.sum(m * offsets) / total_mass
    j_mcp = jnp.sum(three.link_inertia + m * offsets**2)
    first = lambda x: x[:1]  # noqa: E731
    plant = Plant(
        mass=total_mass[None],
        length=jnp.sum(three.length)[None],
        com=com[None],
        link_inertia=(j_mcp - total_mass * com**2)[None],
        gravity=three.gravity,
        link_damping=first(three.link_damping),
        spring_stiffness=first(three.spring_stiffness),
        spring_rest=first(three.spring_rest),
        motor_inertia=first(three.motor_inertia),
        motor_damping=first(three.motor_damping),
        tendon_stiffness=first(three.tendon_stiffness),
        tendon_damping=first(three.tendon_damping),
        torque_limit=first(three.torque_limit),
        q_min=first(three.q_min),
        q_max=first(three.q_max),
        jbar=jnp.zeros(1),
    )
    return _finalize(plant)


def liu() -> Plant:
    """Liu's textbook NDO plant `J th'' + b th' = u + d_t`, `J = 1/133`, `b = 25/133`.

    Rigid (infinite tendon stiffness): `jf.simulate` picks the rigid model for it. No gravity,
    no return spring; torque limit 1e3 N m (effectively none, as in the textbook). Note the sign
    convention: the textbook's `+d_t` on the right equals `-tau_d` of eq. (1).
    """
    one = lambda x: jnp.asarray([x], dtype=float)  # noqa: E731
    plant = Plant(
        mass=one(1.0),
        length=one(0.1),
        com=one(0.0),
        link_inertia=one(1.0 / 133.0),
        gravity=jnp.asarray(0.0),
        link_damping=one(25.0 / 133.0),
        spring_stiffness=one(0.0),
        spring_rest=one(0.0),
        motor_inertia=one(0.0),
        motor_damping=one(0.0),
        tendon_stiffness=one(math.inf),
        tendon_damping=one(0.0),
        torque_limit=one(1e3),
        q_min=one(-math.pi),
        q_max=one(math.pi),
        jbar=one(0.0),
    )
    return _finalize(plant)


PRESETS = {"finger": finger, "finger3": finger3, "liu": liu}
