"""The tendon plant in `jf.linearize`: its step maps, its operating point and where it is refused.

    open = jf.linearize(jf.plants.get("finger_tendon"), at=0.3)            # motors in, q out
    closed = jf.linearize(jf.plants.get("finger_tendon"), "ndo_pid", at=0.3)

State `x = (q, q', theta, theta')`, (2(n + m),): joint angles and rates, motor angles and rates
(`jaxfinger.dynamics.tendons`). About the operating point the step map of one control period
`dt` (RK4 substeps, zero disturbance) is differentiated by `jax.jacfwd`, as for the joint plant
(`jaxfinger.sim.linearize`):

- open loop: input the motor torques `u` (m,) N m held over the period (clipped at `u_max`, as
  `tendon_rollout.open_loop`), output `q`. The operating point is `tendons.rest_state(q, 0)`:
  the tensions `f* = distribute(G(q) + k_r (q - q_rest))` hold the link still, each tendon
  stretched to carry its share, the motors at `u* = rho f*`;
- closed loop: the rollout's chain (`tendon_rollout.closed_loop`): controller torque plus the
  actuator input `u` (n,) N m, clipped at the nominal `torque_limit`, distributed into tensions
  `f_cmd` (`tendons.distribute`), motor torques `rho (f_cmd + g_f (f_cmd - f))`
  (`tendons.motor_command`, `f` measured at `t_k`), held over the period. The equilibrium is
  Newton's fixed point from the rest state (`linearize.equilibrium`).

Where it exists. The tension `max(0, k e + c e')` and the stops `max(0, k_s d + c_s q')` are
piecewise smooth: with every tendon taut (`k e + c e' > 0`) and every joint strictly inside
`(q_min, q_max)` the step map is smooth in a neighbourhood and the Jacobian is the linearisation
(a perturbation small enough to keep the tendons taut and off the stops follows it). At a slack
tendon or an engaged stop it has no derivative (a kink: one-sided slopes) and the linear model
describes neither side, so `check` refuses it (ValueError); so it does where the distribution
cannot meet the torque (`lambda* < 1`: the saturated scale) or where the fingertip touches a
contact object (`tp.contact`; linearise with `contact=None` or out of contact). The smooth
tension option (`tension_width > 0`) is linearised as it is (softplus), with the same checks.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from ..dynamics import contact, integrators, tendons
from ..dynamics.tendons import TendonPlant, TendonState
from .config import SimConfig

__all__ = [
    "actuated",
    "check_operating_point",
    "joint_torque_step",
    "motor_step",
    "open_loop_jacobians",
    "rest",
]


def motor_step(tp: TendonPlant, state: TendonState, u, cfg: SimConfig) -> TendonState:
    """One control period under motor torques `u` (m,) N m (already limited): `cfg.substeps`
    integrator steps of `tendons.acceleration`, no disturbance."""
    step_fn = integrators.get(cfg.integrator)
    h = cfg.dt / cfg.substeps
    zero = jnp.zeros_like(state.q)

    def accel(x, v):
        return tendons.acceleration(tp, TendonState(x[0], v[0], x[1], v[1]), u, zero)

    def sub(st, _):
        (q, th), (qd, thd) = step_fn(accel, (st.q, st.theta), (st.qd, st.thetad), h)
        return TendonState(q, qd, th, thd), None

    return jax.lax.scan(sub, state, None, length=cfg.substeps)[0]


def joint_torque_step(tp: TendonPlant, state: TendonState, tau, cfg: SimConfig) -> TendonState:
    """One control period under the joint torque `tau` (n,) N m: distributed into tensions,
    turned into motor torques with the tension measured at `t_k`, held (`motor_step`)."""
    f_cmd = tendons.distribute(tp, tau).tension
    u = tendons.motor_command(tp, f_cmd, tendons.tension(tp, state))
    return motor_step(tp, state, u, cfg)


def rest(tp: TendonPlant, q) -> TendonState:
    """The state at rest holding `q` (rad): `tendons.rest_state(tp, q, 0)`."""
    return tendons.rest_state(tp, q, jnp.zeros_like(q))


def check_operating_point(tp: TendonPlant, state: TendonState, tau=None) -> None:
    """Raise ValueError (one line) unless every tendon is taut, every joint strictly inside its
    stops, the distribution meets `tau` (n,) N m (if given) and the tip is off the object."""
    q = np.asarray(state.q)
    e, ed = tendons.stretch(tp, state)
    arg = np.asarray(tp.tendon_stiffness * e + tp.tendon_damping * ed)
    if np.any(arg <= 0):
        j = int(np.argmin(arg))
        raise ValueError(
            f"jf.linearize: tendon {j} is slack at q = {q.tolist()} rad (k e + c e' = "
            f"{arg[j]:.3g} N <= 0): the pull-only tension max(0, k e + c e') has no derivative "
            "there; linearise where every tendon is taut (f_min > 0 keeps them taut)"
        )
    lo, hi = np.asarray(tp.q_min), np.asarray(tp.q_max)
    out = (q <= lo) | (q >= hi)
    if np.any(out):
        i = int(np.argmax(out))
        raise ValueError(
            f"jf.linearize: joint {i} at q = {q[i]:.4g} rad is on or past its stop (range "
            f"({lo[i]:.4g}, {hi[i]:.4g}) rad): the stop torque has no derivative there; "
            "linearise strictly inside the range"
        )
    if tau is not None:
        scale = np.asarray(tendons.distribute(tp, tau).scale)
        if np.any(scale < 1):
            raise ValueError(
                f"jf.linearize: the tensions cannot give the joint torque {np.asarray(tau)} N m "
                f"within [f_min, f_max] (scale {scale.tolist()} < 1); linearise a posture the "
                "tendons can hold"
            )
    if tp.contact is not None:
        d = float(contact.contact_force(tp.contact, tp.link.length, state.q, state.qd)[3])
        if d >= 0:
            raise ValueError(
                f"jf.linearize: the fingertip touches the contact object at q = {q.tolist()} "
                f"rad (penetration {d:.3g} m >= 0); linearise out of contact or with "
                "tp._replace(contact=None)"
            )


def actuated(tp: TendonPlant, cfg: SimConfig) -> tuple:
    """The fields of `linearize.Actuated` for the tendon plant (joint torque in): `(rest, step,
    keep, full, fields, check)`."""
    return (
        lambda q: rest(tp, q),
        lambda st, tau: joint_torque_step(tp, st, tau, cfg),
        lambda st: tuple(st),
        lambda parts: TendonState(*parts),
        TendonState._fields,
        lambda st, tau: check_operating_point(tp, st, tau),
    )


def open_loop_jacobians(tp: TendonPlant, q, cfg: SimConfig):
    """`(A, B, x0, u0)` of the open-loop tendon plant at rest at `q` (n,) rad: `x0` (2(n+m),),
    input the motor torques `u0` (m,) N m (numpy arrays; `jf.linearize` names them)."""
    st0 = rest(tp, q)
    u0 = tp.pulley_radius * tendons.tension(tp, st0)
    check_operating_point(tp, st0)
    if np.any(np.abs(np.asarray(u0)) >= np.asarray(tp.motor_torque_limit)):
        raise ValueError(f"the motor torques {np.asarray(u0)} N m holding q sit on their limit")
    x0, unravel = ravel_pytree(tuple(st0))

    def step(x, u):
        u = jnp.clip(u, -tp.motor_torque_limit, tp.motor_torque_limit)
        return ravel_pytree(tuple(motor_step(tp, TendonState(*unravel(x)), u, cfg)))[0]

    a, b = jax.jacfwd(step, argnums=(0, 1))(x0, u0)
    return np.asarray(a), np.asarray(b), np.asarray(x0), np.asarray(u0)
