"""Tendon-space finger: m motors, m elastic tendons that only pull, a routing matrix, joint stops.

The links are those of `plants.Plant` (its `J(q)`, `C`, `G`, link damping `b` and return spring
`k_r`); each tendon `j` has its own motor (rotor inertia `I_j`, damping `D_j`, pulley radius
`rho_j`) and an elastic element (stiffness `k_j` N/m, damping `c_j` N s/m, pretension `f0_j` N).
With the routing matrix `R` (n x m, moment arms in m, `tau = R f`):

    stretch:  e   = rho theta - R^T q + f0 / k               (m,) m  (e > 0: stretched)
    tension:  f   = max(0, k e + c e')                       (m,) N  (one-sided: only pulls)
              f   = w softplus((k e + c e') / w)             smooth option, width w > 0 (N)
    link:     J(q) q'' + C q' + G + b q' + k_r (q - q_rest) + tau_d = R f + tau_stop(q, q')
    motor:    I theta'' + D theta' + rho f = u,              u = clip(u_cmd, -u_max, u_max)

`tau_stop` are the joint stops of `jaxfinger.dynamics.limits`. The smooth tension never reaches
0 (a slack tendon transmits `w softplus(x / w) < w e^(x/w)`) and has finite gradients
everywhere; `w = 0` (default) is the exact `max`.

A joint-torque command (any controller's output) becomes motor torques through the tension
distribution (`jaxfinger.dynamics.distribution`) and a static tension-to-torque map with an
optional tension feedback: `u_cmd = rho (f_cmd + g_f (f_cmd - f))` (`g_f = 0`: feedforward).

With every tendon taut and the motors at their feedforward torque, an antagonistic pair with
equal moment arms `r` and pulley radius `rho` is exactly the flexible-joint plant of
`plants` with `Ks = 2 k r^2`, `Kd = 2 c r^2`, `M = 2 I r^2 / rho^2`, `D = 2 D_j r^2 / rho^2`
(the differential mode; the common mode of the pair only changes the internal tension). The
`finger_tendon()` preset is chosen so that it reduces to `plants.finger()` in that case.

This module is the model; its linearisations and substep rule are in `tendon_stability`, the
presets in `tendon_presets`, and `jaxfinger.dynamics.tendons` (`jf.tendons`) offers all three.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._math import solve_spd
from . import checks, distribution, joint_plant, limits
from . import contact as contact_mod
from .joint_plant import Plant

__all__ = [
    "TendonPlant",
    "TendonState",
    "acceleration",
    "check",
    "distribute",
    "energy",
    "motor_command",
    "n_tendons",
    "one_sided",
    "reflected_motor_inertia",
    "rest_state",
    "scale_inertia",
    "stop_torque",
    "stretch",
    "tension",
]


class TendonPlant(NamedTuple):
    """Physical parameters of a tendon-space finger (a pytree of arrays; `n` joints, `m` tendons).

    `link` is a rigid `Plant` holding the links (its motor and tendon fields are unused:
    `motor_inertia = 0`, `tendon_stiffness = inf`); its `jbar` (link inertia plus the motor
    inertias reflected through the routing) and `torque_limit` (what the distribution can give
    each joint) are the controllers' nominal model.
    """

    link: Plant
    routing: jax.Array  # (n, m) m, moment arms R: tau = R f
    motor_inertia: jax.Array  # (m,) kg m^2, rotor inertia I
    motor_damping: jax.Array  # (m,) N m s/rad, rotor viscous friction D
    pulley_radius: jax.Array  # (m,) m, rho
    motor_torque_limit: jax.Array  # (m,) N m, u_max
    tendon_stiffness: jax.Array  # (m,) N/m, k
    tendon_damping: jax.Array  # (m,) N s/m, c
    pretension: jax.Array  # (m,) N, f0: tension at theta = 0, q = 0
    tension_width: jax.Array  # () N, w: 0 = exact max(0, .), > 0 = softplus of width w
    f_min: jax.Array  # (m,) N, lowest commanded tension (keeps tendons taut)
    f_max: jax.Array  # (m,) N, highest commanded tension
    f_internal: jax.Array  # () N, internal (null-space) tension at zero joint torque
    tension_gain: jax.Array  # () 1, tension feedback g_f of the motor command (0: feedforward)
    stop_stiffness: jax.Array  # (n,) N m/rad, joint stop spring k_s
    stop_damping: jax.Array  # (n,) N m s/rad, joint stop damper c_s
    limit_margin: jax.Array  # () rad, a joint this far outside its range counts as diverged
    contact: contact_mod.Contact | None = None  # fingertip object; None: no contact (static)

    # Joint-space views, so code written for `Plant` (n_joints, nominal model) works unchanged.
    @property
    def mass(self):
        return self.link.mass

    @property
    def jbar(self):
        return self.link.jbar

    @property
    def torque_limit(self):
        return self.link.torque_limit

    @property
    def q_min(self):
        return self.link.q_min

    @property
    def q_max(self):
        return self.link.q_max


class TendonState(NamedTuple):
    """State of the tendon plant."""

    q: jax.Array  # (n,) rad, joint angles
    qd: jax.Array  # (n,) rad/s
    theta: jax.Array  # (m,) rad, motor angles
    thetad: jax.Array  # (m,) rad/s


def n_tendons(tp: TendonPlant) -> int:
    return tp.routing.shape[-1]


# ---------------------------------------------------------------------------------------------
# Dynamics.


def stretch(tp: TendonPlant, state: TendonState):
    """Tendon stretch and its rate, `(e, e')`, each (m,) m and m/s."""
    e = (
        tp.pulley_radius * state.theta
        - tp.routing.T @ state.q
        + tp.pretension / tp.tendon_stiffness
    )
    ed = tp.pulley_radius * state.thetad - tp.routing.T @ state.qd
    return e, ed


def one_sided(x, width):
    """`max(0, x)` (width 0) or `w softplus(x / w)` (width w > 0), elementwise, N."""
    w = jnp.where(width > 0, width, 1.0)
    smooth = w * jax.nn.softplus(x / w)
    return jnp.where(width > 0, smooth, jnp.maximum(x, 0.0))


def tension(tp: TendonPlant, state: TendonState):
    """Tendon tensions `f`, (m,) N, never negative."""
    e, ed = stretch(tp, state)
    return one_sided(tp.tendon_stiffness * e + tp.tendon_damping * ed, tp.tension_width)


def stop_torque(tp: TendonPlant, state: TendonState):
    """Joint-stop torque, (n,) N m."""
    return limits.stop_torque(
        state.q, state.qd, tp.link.q_min, tp.link.q_max, tp.stop_stiffness, tp.stop_damping
    )


def acceleration(tp: TendonPlant, state: TendonState, u, tau_d):
    """Accelerations `(q'', theta'')`, (n,) and (m,) rad/s^2.

    Args:
      tp: parameters.
      state: current state.
      u: (m,) N m, motor torques (already limited).
      tau_d: (n,) N m, link-side disturbance (left-hand side, as in `plants`).
    """
    f = tension(tp, state)
    link = tp.link
    jq = joint_plant.inertia_matrix(link, state.q)
    passive = joint_plant.passive_link_torque(link, state.q, state.qd)
    rhs = tp.routing @ f + stop_torque(tp, state) - passive - tau_d
    if tp.contact is not None:  # static: the pytree structure
        rhs = rhs + contact_mod.contact_force(tp.contact, link.length, state.q, state.qd)[0]
    qdd = solve_spd(jq, rhs)
    thetadd = (u - tp.motor_damping * state.thetad - tp.pulley_radius * f) / tp.motor_inertia
    return qdd, thetadd


def energy(tp: TendonPlant, state: TendonState):
    """Mechanical energy, J: kinetic + taut-tendon springs + stops + return spring + gravity.

    `0.5 q'^T J q' + 0.5 I theta'^2 + sum 0.5 k max(e, 0)^2 + stops + 0.5 k_r (q - q_rest)^2
    + V_g`. Conserved when every damping, the input, the disturbance and the tension width are
    zero (a tendon going slack keeps it conserved: its spring energy is `0` at `e <= 0`).
    """
    link = tp.link
    e, _ = stretch(tp, state)
    kinetic = 0.5 * state.qd @ joint_plant.inertia_matrix(link, state.q) @ state.qd
    kinetic += 0.5 * jnp.sum(tp.motor_inertia * state.thetad**2)
    springs = 0.5 * jnp.sum(tp.tendon_stiffness * jnp.maximum(e, 0.0) ** 2)
    springs += 0.5 * jnp.sum(link.spring_stiffness * (state.q - link.spring_rest) ** 2)
    springs += limits.stop_energy(state.q, link.q_min, link.q_max, tp.stop_stiffness)
    if tp.contact is not None:
        springs += contact_mod.energy(tp.contact, link.length, state.q)
    return kinetic + springs + joint_plant.potential_gravity(link, state.q)


def motor_command(tp: TendonPlant, f_cmd, f_meas):
    """Motor torques, (m,) N m: `clip(rho (f_cmd + g_f (f_cmd - f)), -u_max, u_max)`."""
    u = tp.pulley_radius * (f_cmd + tp.tension_gain * (f_cmd - f_meas))
    return jnp.clip(u, -tp.motor_torque_limit, tp.motor_torque_limit)


def distribute(tp: TendonPlant, tau):
    """The tension distribution of a joint-torque command for this plant's routing and bounds."""
    return distribution.distribute(tp.routing, tau, tp.f_min, tp.f_max, tp.f_internal)


def rest_state(tp: TendonPlant, q, qd) -> TendonState:
    """A state whose tendons hold the passive link load with the distribution's tensions.

    Tensions `f* = distribute(C q' + G + b q' + k_r (q - q_rest))`, every tendon stretched to
    carry its share statically (`e = f*/k`, `e' = 0`, motors at `rho theta' = R^T q'`), so that
    `q'' = 0` at `t = 0` when the motors apply `rho f*`.
    """
    q = jnp.asarray(q)
    qd = jnp.asarray(qd)
    load = joint_plant.passive_link_torque(tp.link, q, qd)
    f = distribute(tp, load).tension
    e = f / tp.tendon_stiffness
    theta = (e + tp.routing.T @ q - tp.pretension / tp.tendon_stiffness) / tp.pulley_radius
    thetad = (tp.routing.T @ qd) / tp.pulley_radius
    return TendonState(q, qd, theta, thetad)


def scale_inertia(tp: TendonPlant, factor) -> TendonPlant:
    """Link masses and inertias and the rotor inertias scaled by `factor`; nominal `jbar` kept."""
    return tp._replace(
        link=joint_plant.scale_inertia(tp.link, factor), motor_inertia=tp.motor_inertia * factor
    )


def reflected_motor_inertia(routing, motor_inertia, pulley_radius):
    """Diagonal of `R diag(I / rho^2) R^T`, (n,) kg m^2: the rotors seen at each joint."""
    return jnp.sum(routing**2 * (motor_inertia / pulley_radius**2)[None, :], axis=1)


# ---------------------------------------------------------------------------------------------
# Checks.


def check(tp: TendonPlant) -> TendonPlant:
    """Validate a concrete tendon plant; raise ValueError naming the first bad parameter."""
    joint_plant.check(tp.link)
    n = joint_plant.n_joints(tp.link)
    r = np.asarray(tp.routing)
    if r.ndim != 2 or r.shape[0] != n:
        raise ValueError(f"tendon plant routing must have shape ({n}, m), got {r.shape}")
    m = r.shape[1]
    for name in ("motor_inertia", "pulley_radius", "tendon_stiffness", "motor_torque_limit"):
        arr = np.asarray(getattr(tp, name))
        if arr.shape != (m,) or not np.all(arr > 0):
            raise ValueError(f"tendon plant {name} must be (m={m},) values > 0, got {arr.tolist()}")
    for name in ("motor_damping", "tendon_damping", "pretension", "f_min", "f_max"):
        arr = np.asarray(getattr(tp, name))
        if arr.shape != (m,) or not np.all(arr >= 0):
            raise ValueError(
                f"tendon plant {name} must be (m={m},) values >= 0, got {arr.tolist()}"
            )
    for name in ("stop_stiffness", "stop_damping"):
        arr = np.asarray(getattr(tp, name))
        if arr.shape != (n,) or not np.all(arr >= 0):
            raise ValueError(
                f"tendon plant {name} must be (n={n},) values >= 0, got {arr.tolist()}"
            )
    for name in ("tension_width", "f_internal", "tension_gain", "limit_margin"):
        arr = np.asarray(getattr(tp, name))
        if arr.shape != () or not arr >= 0:
            raise ValueError(f"tendon plant {name} must be a number >= 0, got {arr.tolist()}")
    own = tuple(f for f in TendonPlant._fields if f not in ("link", "contact"))
    checks.tendon_values(tp, own)  # inf and NaN (dynamics/checks.py)
    distribution.check_routing(r, tp.f_min, tp.f_max)
    if tp.contact is not None:
        c = tp.contact
        if abs(float(np.linalg.norm(np.asarray(c.normal))) - 1.0) > 1e-9:
            raise ValueError(f"contact normal must be a unit vector, got {np.asarray(c.normal)}")
        for name in ("stiffness", "damping", "friction"):
            if not float(getattr(c, name)) >= 0:
                raise ValueError(f"contact {name} must be >= 0, got {float(getattr(c, name))}")
        if not float(c.slip_velocity) > 0:
            raise ValueError(f"contact slip_velocity must be > 0 m/s, got {float(c.slip_velocity)}")
    return tp
