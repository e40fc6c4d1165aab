"""The flexible-joint (tendon-driven) finger model: `Plant`, `PlantState` and their dynamics.

The plant is paper eqs. (1)-(2) (Pei & Cheng, Symmetry 2025, 17(4):560) for a planar serial
chain of `n` links, plus link viscous friction and the return torsion spring the paper mentions
in Sec. 2 ("torsion springs are installed to ensure the return of the fingers"):

    link:   J(q) q'' + C(q,q') q' + G(q) + b q' + k_r (q - q_rest) + tau_d
                = Ks (theta - q) + Kd (theta' - q')                                   (1)
    motor:  M theta'' + D theta' + Ks (theta - q) + Kd (theta' - q') = tau            (2)

with `tau = clip(tau_cmd, -torque_limit, torque_limit)` (actuator limit). `tau_d` enters on the
left-hand side, as in eq. (1). The rigid variant ties `theta = q`:

    (J(q) + M) q'' + C q' + G + (b + D) q' + k_r (q - q_rest) + tau_d = tau.

Conventions: joints are the last axis (`q: (n,)`); angles in rad, torques in N m, inertias in
kg m^2. Joint angle `q_i` is relative to the previous link; `q = 0` is the extended finger lying
horizontally, gravity acts along `-y` in the finger's plane, so flexion (positive `q`) lifts the
links against gravity and an unpowered finger falls towards negative `q` (ASSUMPTION: a palm-up
hand, the extended finger carrying its full weight on the MCP).

The presets are in `joint_presets`; `jaxfinger.dynamics.plants` (`jf.plants`) offers both.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._math import solve_spd
from . import checks


class Plant(NamedTuple):
    """Physical parameters of an `n`-joint tendon-driven finger (a pytree of arrays).

    Every leaf is data, so a robustness sweep is a `jax.vmap` over plants.
    """

    mass: jax.Array  # (n,) kg, link masses
    length: jax.Array  # (n,) m, joint-to-joint link lengths
    com: jax.Array  # (n,) m, distance from joint i to the centre of mass of link i
    link_inertia: jax.Array  # (n,) kg m^2, link inertia about its centre of mass
    gravity: jax.Array  # () m/s^2, gravitational acceleration in the finger plane
    link_damping: jax.Array  # (n,) N m s/rad, joint viscous friction b
    spring_stiffness: jax.Array  # (n,) N m/rad, return torsion spring k_r
    spring_rest: jax.Array  # (n,) rad, rest angle of the return spring
    motor_inertia: jax.Array  # (n,) kg m^2, reflected motor (armature) inertia M
    motor_damping: jax.Array  # (n,) N m s/rad, motor viscous friction D
    tendon_stiffness: jax.Array  # (n,) N m/rad, joint-equivalent tendon stiffness Ks (inf: rigid)
    tendon_damping: jax.Array  # (n,) N m s/rad, joint-equivalent tendon damping Kd
    torque_limit: jax.Array  # (n,) N m, actuator torque limit
    q_min: jax.Array  # (n,) rad, lower joint limit (documented, not enforced by contact)
    q_max: jax.Array  # (n,) rad, upper joint limit
    jbar: jax.Array  # (n,) kg m^2, nominal diagonal inertia the controllers use (eq. 4)


class PlantState(NamedTuple):
    """State of the flexible-joint plant."""

    q: jax.Array  # (n,) rad, link (joint) angles
    qd: jax.Array  # (n,) rad/s
    theta: jax.Array  # (n,) rad, motor angles reflected to the joint
    thetad: jax.Array  # (n,) rad/s


def n_joints(plant: Plant) -> int:
    """Number of joints (static: read from the shape)."""
    return plant.mass.shape[-1]


# ---------------------------------------------------------------------------------------------
# Rigid-body terms of the planar chain.


def _com_positions(plant: Plant, q):
    """Centres of mass of all links, (n, 2) m, in the finger plane."""
    phi = jnp.cumsum(q)  # absolute link angles
    u = jnp.stack([jnp.cos(phi), jnp.sin(phi)], axis=-1)  # (n, 2)
    joints = jnp.cumsum(plant.length[:, None] * u, axis=0) - plant.length[:, None] * u
    return joints + plant.com[:, None] * u


# The chain terms below are written entry by entry (n is static and small): every operation is
# then elementwise on scalars (on (B,) arrays under vmap), so XLA:CPU fuses a whole integrator
# stage into a few kernels. Matrix code (Jacobians by `jacfwd`, einsums, LAPACK solves) made
# one finger3 rollout 10x slower (docs/performance.md, "finger3").


def _absolute_angles(q) -> list:
    """`phi_j = q_0 + ... + q_j`, the absolute link angles, as a list of n scalars."""
    phi, total = [], 0.0
    for j in range(q.shape[-1]):
        total = total + q[j]
        phi.append(total)
    return phi


def _chain(plant: Plant, q):
    """`(cos phi_j, sin phi_j, arm)` of the planar chain: lists over links, and
    `arm(i, j)`, the lever of link j's direction in link i's COM position (`l_j` for j < i,
    `com_i` for j = i)."""
    phi = _absolute_angles(q)

    def arm(i, j):
        return plant.length[j] if j < i else plant.com[i]

    return [jnp.cos(p) for p in phi], [jnp.sin(p) for p in phi], arm


def _inertia_entries(plant: Plant, q) -> list:
    """`J(q)` as an n x n nested list of scalars (see `inertia_matrix`)."""
    n = n_joints(plant)
    cos, sin, arm = _chain(plant, q)

    def cos_between(a, b):  # cos(phi_a - phi_b)
        return 1.0 if a == b else cos[a] * cos[b] + sin[a] * sin[b]

    entries = [[None] * n for _ in range(n)]
    for k in range(n):
        for l in range(k, n):
            total = 0.0
            for i in range(l, n):
                overlap = 0.0
                for j in range(k, i + 1):
                    for jj in range(l, i + 1):
                        overlap = overlap + arm(i, j) * arm(i, jj) * cos_between(j, jj)
                total = total + plant.mass[i] * overlap + plant.link_inertia[i]
            entries[k][l] = entries[l][k] = total
    return entries


def inertia_matrix(plant: Plant, q):
    """Link inertia matrix `J(q)`, (n, n) kg m^2, symmetric positive definite.

    `J = sum_i m_i Jv_i^T Jv_i + I_i Jw_i^T Jw_i` (`Jv_i = d p_i / d q`, the COM velocity
    Jacobian; `Jw_i` ones up to joint i). For the planar chain, entry by entry:

        J_kl = sum_{i >= max(k,l)} [ m_i sum_{j=k..i} sum_{j'=l..i} r_ij r_ij' cos(phi_j - phi_j')
                                     + I_i ],

    `phi_j` the absolute link angles, `r_ij` = `l_j` (j < i) or `com_i` (j = i).
    """
    if n_joints(plant) == 1:  # closed form; avoids cos^2 + sin^2 on the hot path
        return (plant.link_inertia + plant.mass * plant.com**2)[:, None]
    return jnp.stack([jnp.stack(row) for row in _inertia_entries(plant, q)])


def coriolis_matrix(plant: Plant, q, qd):
    """Coriolis/centrifugal matrix `C(q, q')`, (n, n), from Christoffel symbols.

    `C_ij = sum_k 0.5 (dJ_ij/dq_k + dJ_ik/dq_j - dJ_jk/dq_i) q'_k`, so `J' - 2C` is
    skew-symmetric. The dynamics need only `C q'` (`coriolis_vector`, cheaper).
    """
    n = n_joints(plant)
    if n == 1:
        return jnp.zeros((1, 1), dtype=jnp.result_type(q))
    dj = jax.jacfwd(lambda q_: inertia_matrix(plant, q_))(q)  # (n, n, n): dJ_ij / dq_k
    return 0.5 * (
        jnp.einsum("ijk,k->ij", dj, qd)
        + jnp.einsum("ikj,k->ij", dj, qd)
        - jnp.einsum("jki,k->ij", dj, qd)
    )


def coriolis_vector(plant: Plant, q, qd):
    """`C(q, q') q'`, (n,) N m, in closed form for the planar chain.

    Each COM's velocity-product acceleration is `-sum_{j<=i} r_ij w_j^2 u_j` (`w_j` the
    absolute angular velocities, `u_j` the link directions); projected on the COM Jacobian
    (`d p_i/d q_k = sum_{j=k..i} r_ij u_j^perp`, the planar rotations add no velocity products):

        (C q')_k = sum_{i>=k} m_i sum_{j=k..i} sum_{j'<=i} r_ij r_ij' w_j'^2 sin(phi_j - phi_j').
    """
    n = n_joints(plant)
    if n == 1:  # the zero matrix times q' (as before: one-joint programs stay bitwise the same)
        return coriolis_matrix(plant, q, qd) @ qd
    cos, sin, arm = _chain(plant, q)
    omega2 = [w**2 for w in _absolute_angles(qd)]
    out = []
    for k in range(n):
        total = 0.0
        for i in range(k, n):
            inner = 0.0
            for j in range(k, i + 1):
                for jj in range(i + 1):
                    if jj != j:  # sin(phi_j - phi_j') with sin 0 = 0
                        sine = sin[j] * cos[jj] - cos[j] * sin[jj]
                        inner = inner + arm(i, j) * arm(i, jj) * omega2[jj] * sine
            total = total + plant.mass[i] * inner
        out.append(total)
    return jnp.stack(out)


def potential_gravity(plant: Plant, q):
    """Gravitational potential energy `g sum_i m_i y_i`, J (scalar); `y_i` the COM heights."""
    return plant.gravity * jnp.sum(plant.mass * _com_positions(plant, q)[:, 1])


def gravity_torque(plant: Plant, q):
    """`G(q) = dV_g/dq`, (n,) N m: `G_k = g sum_{i>=k} m_i sum_{j=k..i} r_ij cos(phi_j)`."""
    n = n_joints(plant)
    if n == 1:
        return plant.gravity * plant.mass * plant.com * jnp.cos(q)
    cos, _, arm = _chain(plant, q)
    return plant.gravity * jnp.stack(
        [
            sum(
                plant.mass[i] * sum(arm(i, j) * cos[j] for j in range(k, i + 1))
                for i in range(k, n)
            )
            for k in range(n)
        ]
    )


def passive_link_torque(plant: Plant, q, qd):
    """`C q' + G + b q' + k_r (q - q_rest)`, (n,) N m: the link-side torque without tendon."""
    return (
        coriolis_vector(plant, q, qd)
        + gravity_torque(plant, q)
        + plant.link_damping * qd
        + plant.spring_stiffness * (q - plant.spring_rest)
    )


def tendon_torque(plant: Plant, state: PlantState):
    """`Ks (theta - q) + Kd (theta' - q')`, (n,) N m: the torque the tendon applies to the link."""
    return plant.tendon_stiffness * (state.theta - state.q) + plant.tendon_damping * (
        state.thetad - state.qd
    )


def acceleration(plant: Plant, state: PlantState, tau, tau_d, rigid: bool = False):
    """Accelerations `(q'', theta'')` of eqs. (1)-(2) (or the rigid variant).

    Args:
      plant: parameters.
      state: current state.
      tau: (n,) N m, applied (already limited) motor torque.
      tau_d: (n,) N m, load-side disturbance torque (left-hand side of eq. 1).
      rigid: static; tie `theta = q` (the tendon is infinitely stiff).

    Returns:
      `(qdd, thetadd)`, each (n,) rad/s^2 (equal when `rigid`).
    """
    jq = inertia_matrix(plant, state.q)
    passive = passive_link_torque(plant, state.q, state.qd)
    if rigid:
        total = jq + jnp.diag(plant.motor_inertia)
        rhs = tau - passive - plant.motor_damping * state.qd - tau_d
        qdd = solve_spd(total, rhs)
        return qdd, qdd
    tendon = tendon_torque(plant, state)
    qdd = solve_spd(jq, tendon - passive - tau_d)
    thetadd = (tau - plant.motor_damping * state.thetad - tendon) / plant.motor_inertia
    return qdd, thetadd


def energy(plant: Plant, state: PlantState, rigid: bool = False):
    """Total mechanical energy, J: kinetic + tendon + return-spring + gravity.

    `0.5 q'^T J q' + 0.5 M theta'^2 + 0.5 Ks (theta - q)^2 + 0.5 k_r (q - q_rest)^2 + V_g`;
    conserved when damping, friction, input and disturbance vanish.
    """
    kinetic = 0.5 * state.qd @ inertia_matrix(plant, state.q) @ state.qd
    kinetic += 0.5 * jnp.sum(plant.motor_inertia * state.thetad**2)
    springs = 0.5 * jnp.sum(plant.spring_stiffness * (state.q - plant.spring_rest) ** 2)
    if not rigid:
        springs += 0.5 * jnp.sum(plant.tendon_stiffness * (state.theta - state.q) ** 2)
    return kinetic + springs + potential_gravity(plant, state.q)


def rest_state(plant: Plant, q, qd, rigid: bool = False) -> PlantState:
    """A state with link `(q, q')` whose tendon holds the passive link load.

    The motor is placed at `theta = q + (C q' + G + b q' + k_r (q - q_rest)) / Ks`,
    `theta' = q'`, so that `q'' = 0` at `t = 0` when the motor torque balances the tendon; a
    simulation that starts on the reference then starts without an artificial transient.
    """
    q = jnp.asarray(q)
    qd = jnp.asarray(qd)
    if rigid:
        return PlantState(q, qd, q, qd)
    theta = q + passive_link_torque(plant, q, qd) / plant.tendon_stiffness
    return PlantState(q, qd, theta, qd)


def is_rigid(plant: Plant) -> bool:
    """Whether a concrete plant declares a rigid transmission (infinite tendon stiffness)."""
    ks = np.asarray(plant.tendon_stiffness)
    return bool(np.all(np.isinf(ks)))


def scale_inertia(plant: Plant, factor) -> Plant:
    """The true plant with all inertia (links, load and motor) scaled by `factor`.

    Masses scale too, so the gravity load grows with the payload. The nominal `jbar` the
    controllers use is left unchanged: this is the +-20 % inertia uncertainty of paper Sec. 4
    (Table 2).
    """
    return plant._replace(
        mass=plant.mass * factor,
        link_inertia=plant.link_inertia * factor,
        motor_inertia=plant.motor_inertia * factor,
    )


def nominal_inertia(plant: Plant, q=None):
    """Diagonal nominal inertia `Jbar`, (n,): `diag J(q) + M` at `q` (default: spring rest).

    In eq. (3) the motor and link inertias add up, so the lumped model `Jbar q'' + d = tau`
    (eq. 4) is best served by their sum.
    """
    q = plant.spring_rest if q is None else q
    return jnp.diag(inertia_matrix(plant, q)) + plant.motor_inertia


def check(plant: Plant) -> Plant:
    """Validate a concrete plant; raise ValueError naming the first bad parameter."""
    n = n_joints(plant)
    for name, value in plant._asdict().items():
        arr = np.asarray(value)
        if name == "gravity":
            if arr.shape != ():
                raise ValueError(f"plant.gravity must be a scalar, got shape {arr.shape}")
            continue
        if arr.shape != (n,):
            raise ValueError(f"plant.{name} must have shape ({n},), got {arr.shape}")
        if name in ("q_min", "q_max", "spring_rest"):
            continue
        if np.any(np.isnan(arr)) or np.any(arr < 0):
            raise ValueError(f"plant.{name} must be >= 0, got {arr.tolist()}")
    positive = ["mass", "jbar", "torque_limit"]
    if not is_rigid(plant):
        positive += ["motor_inertia", "tendon_stiffness"]
    for name in positive:
        if np.any(np.asarray(getattr(plant, name)) <= 0):
            raise ValueError(f"plant.{name} must be > 0, got {np.asarray(getattr(plant, name))}")
    checks.plant_values(plant, tuple(positive))  # inf and NaN (dynamics/checks.py)
    if np.any(np.asarray(plant.q_min) >= np.asarray(plant.q_max)):
        raise ValueError("plant.q_min must be < plant.q_max for every joint")
    return plant
