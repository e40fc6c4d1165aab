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
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._math import solve_spd
from . import checks, distribution, integrators, limits, plants
from . import contact as contact_mod
from .plants import Plant

__all__ = [
    "PRESETS",
    "TendonPlant",
    "TendonState",
    "acceleration",
    "check",
    "distribute",
    "energy",
    "finger3_tendon",
    "finger_tendon",
    "get",
    "is_tendon_plant",
    "motor_command",
    "n_tendons",
    "one_sided",
    "plant_eigenvalues",
    "recommended_substeps",
    "reflected_motor_inertia",
    "resolve_config",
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


def is_tendon_plant(plant) -> bool:
    """Whether `plant` is a `TendonPlant` (static: by type)."""
    return isinstance(plant, TendonPlant)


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
    jq = plants.inertia_matrix(link, state.q)
    passive = plants.passive_link_torque(link, state.q, state.qd)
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
    kinetic = 0.5 * state.qd @ plants.inertia_matrix(link, state.q) @ state.qd
    kinetic += 0.5 * jnp.sum(tp.motor_inertia * state.thetad**2)
    springs = 0.5 * jnp.sum(tp.tendon_stiffness * jnp.maximum(e, 0.0) ** 2)
    springs += 0.5 * jnp.sum(link.spring_stiffness * (state.q - link.spring_rest) ** 2)
    springs += limits.stop_energy(state.q, link.q_min, link.q_max, tp.stop_stiffness)
    if tp.contact is not None:
        springs += contact_mod.energy(tp.contact, link.length, state.q)
    return kinetic + springs + plants.potential_gravity(link, state.q)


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
    load = plants.passive_link_torque(tp.link, q, qd)
    f = distribute(tp, load).tension
    e = f / tp.tendon_stiffness
    theta = (e + tp.routing.T @ q - tp.pretension / tp.tendon_stiffness) / tp.pulley_radius
    thetad = (tp.routing.T @ qd) / tp.pulley_radius
    return TendonState(q, qd, theta, thetad)


def scale_inertia(tp: TendonPlant, factor) -> TendonPlant:
    """Link masses and inertias and the rotor inertias scaled by `factor`; nominal `jbar` kept."""
    return tp._replace(
        link=plants.scale_inertia(tp.link, factor), motor_inertia=tp.motor_inertia * factor
    )


def reflected_motor_inertia(routing, motor_inertia, pulley_radius):
    """Diagonal of `R diag(I / rho^2) R^T`, (n,) kg m^2: the rotors seen at each joint."""
    return jnp.sum(routing**2 * (motor_inertia / pulley_radius**2)[None, :], axis=1)


# ---------------------------------------------------------------------------------------------
# Checks, stability, configuration.


def check(tp: TendonPlant) -> TendonPlant:
    """Validate a concrete tendon plant; raise ValueError naming the first bad parameter."""
    plants.check(tp.link)
    n = plants.n_joints(tp.link)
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


def _field(tp: TendonPlant, u):
    n, m = plants.n_joints(tp.link), n_tendons(tp)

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
    n, m = plants.n_joints(tp.link), n_tendons(tp)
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


# ---------------------------------------------------------------------------------------------
# Presets (no contact: `tp._replace(contact=contact.wall(x))` adds an object). Every value:
# docs/tendons.md (sources and ASSUMPTIONS).

_MOMENT_ARM = (0.010, 0.008, 0.007)  # m, flexor moment arms (Gym tendon moment arms, plants.py)
_EXTENSOR_ARM_N1 = (0.010, 0.006, 0.004)  # m, common extensor of the n+1 finger (ASSUMPTION)
_PULLEY = 0.010  # m, ASSUMPTION: = MCP moment arm, motor angle ~ joint-equivalent angle
_ROTOR = 1e-4  # kg m^2, half the Menagerie armature: a pair reflects 2e-4 to the MCP
_K_TENDON = 25e3  # N/m, = 5 N m/rad / (2 r^2): inside the 10-50 kN/m of docs/paper_corrections
_C_TENDON = 50.0  # N s/m, = 0.01 N m s/rad / (2 r^2) (ASSUMPTION, as plants._KD_PROXIMAL)
_PRETENSION = 10.0  # N, ASSUMPTION (~11 % of f_max)
_F_MIN = 2.0  # N, ASSUMPTION: taut margin
_F_MAX = 90.0  # N, = 0.9 N m / 10 mm: the Gym actuator force range behind plants._TORQUE_LIMIT
_STOP_FREQUENCY = 2 * math.pi * 40.0  # rad/s, ASSUMPTION: stop resonance 40 Hz (~tendon's)
_STOP_DAMPING_RATIO = 0.5  # ASSUMPTION, relative to the link inertia alone (see _build)
_LIMIT_MARGIN = 1.0  # rad, ASSUMPTION: 20x the stop penetration at full torque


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
    jbar = jnp.diag(plants.inertia_matrix(link, link.spring_rest)) + reflected_motor_inertia(
        routing, rotor, pulley
    )
    tau_max = distribution.max_joint_torque(routing, _F_MIN * ones, _F_MAX * ones)
    link = link._replace(jbar=jbar, torque_limit=jnp.asarray(tau_max))
    # Stops: k_s = jbar w_s^2 (40 Hz with the rotors attached), c_s = 2 zeta sqrt(k_s J_ii):
    # damping ratio zeta relative to the link alone, which is what hits the stop (the rotors
    # follow through the elastic tendons). Critical damping on jbar would add a 1e5 1/s mode on
    # the light distal link of finger3 (57 RK4 substeps instead of 11).
    k_stop = jbar * _STOP_FREQUENCY**2
    j_link = jnp.diag(plants.inertia_matrix(link, link.spring_rest))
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
    base = plants.finger()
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
    base = plants.finger3()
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
