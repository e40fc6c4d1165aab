"""Discrete-time linearisation of the plant and of the sampled closed loop, by autodiff.

    open = jf.linearize(plant, at=q)                       # plant held still at posture q
    closed = jf.linearize(plant, ctrl, gains, at=q)        # plant + observer + controller
    sys = closed.to_control()                              # python-control `ss` (optional)

Both are the Jacobians (`jax.jacfwd`) of the exact discrete step map of one control period
`dt`, the map the rollout scans (`jaxfinger.sim.scan`): the torque is held over the period
(zero-order hold) and the plant is integrated with the configured integrator and substeps, the
disturbance zero. About an equilibrium `(x*, u*)`:

    x_{k+1} - x* = A (x_k - x*) + B (u_k - u*),    y_k - y* = C (x_k - x*) + D (u_k - u*).

- Open loop: `x = (q, q', theta, theta')` (flexible) or `(q, q')` (rigid), `u` = motor torque
  (N m), `y = q` (rad). The equilibrium is the posture `q` with the motor torque
  `u* = C(q,0) 0 + G(q) + k_r (q - q_rest)` that holds it against gravity and the return spring
  (the motor then sits at `theta = q + u*/Ks`, `jaxfinger.dynamics.plants.rest_state`).
- Closed loop: `x = (plant state, controller state)` flattened in pytree order (the names in
  `LinearModel.states`), reference held at `q_r = q`, `q_r' = q_r'' = 0`; `u` is a torque added
  to the controller's output at the actuator (before the plant's limit), `y = q`. The
  equilibrium is the closed loop's fixed point `x* = f(x*)`, found by Newton's method from the
  plant at rest at `q` and the controller's initial state (minimum-norm steps, so a law with a
  continuum of equilibria, e.g. NA-SMC's RBF weights, gets one of them).

Switching laws have no linearisation at their equilibrium and are refused (ValueError):

- a `sign(s)` term (`phi = 0`, NA-SMC and NDO-NFTSM): linearise the boundary-layer law
  instead, `gains = jf.tuning.boundary_layer_gains(ctrl)` (`tanh(s / phi)`, `phi > 0`);
- NDO-NFTSM with any `phi`: its equivalent control `sig(e')^(2-gamma) / (beta gamma)` has an
  unbounded slope at `e' = 0` (`1 < gamma < 2`), so no linear model exists at an equilibrium;
  autodiff would return the finite (wrong) slope of the safe power.

NDO-ERLSMC's `sat(s / delta)` is linear inside its boundary layer, which holds at an
equilibrium; NDO-PID is linear.

Tendon plants (`finger_tendon`, `finger3_tendon`): `jaxfinger.sim.tendon_linearize`. The state
is `(q, q', theta, theta')` with `m` motor angles, the open-loop input the `m` motor torques, the
closed-loop input a joint torque added to the controller's command before the tension
distribution. Linearised only where every tendon is taut and no joint stop is engaged (the
pull-only tension `max(0, k e + c e')` and the stops are smooth there); elsewhere ValueError.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from ..controllers.base import Controller, Nominal, Observation
from ..dynamics import integrators, models, plants
from ..dynamics.plants import PlantState
from . import tendon_linearize
from .config import SimConfig

__all__ = [
    "Actuated",
    "LinearModel",
    "actuated",
    "check_linearisable",
    "closed_loop_step",
    "equilibrium",
    "holding_torque",
    "linearize",
    "names",
    "plant_step",
    "resolve_config",
    "state_names",
]

_CONTROL_MISSING = 'python-control is not installed: pip install "jaxfinger[control]"'


class LinearModel(NamedTuple):
    """A discrete-time state-space model `x+ = A x + B u, y = C x + D u` about `(x0, u0)`.

    Deviation variables: `x`, `u`, `y` are offsets from the operating point.
    """

    A: np.ndarray  # (nx, nx)
    B: np.ndarray  # (nx, nu)
    C: np.ndarray  # (ny, nx)
    D: np.ndarray  # (ny, nu)
    dt: float  # s, sampling period (the control period)
    states: tuple  # nx names, e.g. "plant.q[0]", "ctrl.d_hat[0]"
    inputs: tuple  # nu names, e.g. "tau[0]" (N m)
    outputs: tuple  # ny names, e.g. "q[0]" (rad)
    x0: np.ndarray  # (nx,) operating point (SI units of each state)
    u0: np.ndarray  # (nu,) N m, operating input

    def poles(self) -> np.ndarray:
        """Discrete eigenvalues of `A` (complex, (nx,))."""
        return np.linalg.eigvals(self.A)

    def to_control(self):
        """The model as a python-control `StateSpace` (`control.ss`, `dt` set, names kept).

        Raises:
          ImportError: python-control is not installed (`pip install "jaxfinger[control]"`).
        """
        try:
            import control
        except ImportError:
            raise ImportError(_CONTROL_MISSING) from None
        return control.ss(
            self.A,
            self.B,
            self.C,
            self.D,
            self.dt,
            states=list(self.states),
            inputs=list(self.inputs),
            outputs=list(self.outputs),
        )


def resolve_config(plant, config: SimConfig | None = None) -> SimConfig:
    """`config` (default `SimConfig(t_final=1.0)`, dt 1 ms) resolved for `plant` (joint or
    tendon plant)."""
    return (config or SimConfig(t_final=1.0)).resolve(plant)


def holding_torque(plant, q):
    """`u* = G(q) + k_r (q - q_rest)`, (n,) N m: the motor torque that holds `q` still."""
    return plants.passive_link_torque(plant, q, jnp.zeros_like(q))


def plant_step(plant, state: PlantState, tau, cfg: SimConfig) -> PlantState:
    """One control period of the plant: `tau` held, `cfg.substeps` integrator steps, no
    disturbance (the substep loop of `jaxfinger.sim.scan.closed_loop`).

    Args:
      plant: the plant.
      state: its state at `t_k`.
      tau: (n,) N m, applied torque (already limited).
      cfg: a resolved `SimConfig` (dt, substeps, integrator, joint model).
    """
    step_fn = integrators.get(cfg.integrator)
    h = cfg.dt / cfg.substeps
    zero = jnp.zeros_like(tau)

    if cfg.rigid:

        def accel_rigid(x, v):
            st = PlantState(x[0], v[0], x[0], v[0])
            return plants.acceleration(plant, st, tau, zero, True)[:1]

        def sub_rigid(ps, _):
            (q,), (qd,) = step_fn(accel_rigid, (ps.q,), (ps.qd,), h)
            return PlantState(q, qd, q, qd), None

        return jax.lax.scan(sub_rigid, state, None, length=cfg.substeps)[0]

    def accel(x, v):
        st = PlantState(x[0], v[0], x[1], v[1])
        return plants.acceleration(plant, st, tau, zero, False)

    def sub(ps, _):
        (q, th), (qd, thd) = step_fn(accel, (ps.q, ps.theta), (ps.qd, ps.thetad), h)
        return PlantState(q, qd, th, thd), None

    return jax.lax.scan(sub, state, None, length=cfg.substeps)[0]


class Actuated(NamedTuple):
    """The plant as a controller drives it (`actuated`): one control period under a joint torque.

    `rest(q)`: the state at rest holding posture `q` (rad); `step(state, tau)`: the state one
    period later under the joint torque `tau` (n,) N m (already limited); `keep(state)`: the
    tuple of linearised fields, `full(parts)` its inverse, `fields` their names;
    `check(state, tau)`: raise ValueError (host side) where the step map has no derivative.
    """

    rest: Callable
    step: Callable
    keep: Callable
    full: Callable
    fields: tuple
    check: Callable


def _no_check(state, tau) -> None:
    return None


def actuated(plant, cfg: SimConfig) -> Actuated:
    """The joint plant's `Actuated` (tendon plants: `tendon_linearize.actuated`)."""
    if models.is_tendon(plant):
        return Actuated(*tendon_linearize.actuated(plant, cfg))
    if cfg.rigid:
        keep = lambda ps: ps[:2]  # noqa: E731
        full = lambda parts: PlantState(*parts, *parts)  # noqa: E731
        fields = ("q", "qd")
    else:
        keep = lambda ps: tuple(ps)  # noqa: E731
        full = lambda parts: PlantState(*parts)  # noqa: E731
        fields = PlantState._fields
    return Actuated(
        lambda q: _plant_state(plant, q, holding_torque(plant, q), cfg.rigid),
        lambda ps, tau: plant_step(plant, ps, tau, cfg),
        keep, full, fields, _no_check,
    )  # fmt: skip


def state_names(act: Actuated, state) -> tuple:
    """`plant.field[i]` for every scalar of `act.keep(state)`, in flattening order."""
    return tuple(
        f"plant.{f}[{i}]"
        for f, leaf in zip(act.fields, act.keep(state), strict=True)
        for i in range(int(np.size(leaf)))
    )


def check_linearisable(controller: Controller, gains) -> None:
    """Raise ValueError for a switching law (see the module docstring)."""
    name = controller.name
    if name.startswith("ndo_nftsm"):
        raise ValueError(
            f"{name} has no linearisation at an equilibrium: its sign(s) reaching term "
            "(phi = 0) switches, and even with a boundary layer (jf.tuning.boundary_layer_gains) "
            "its equivalent control sig(e')^(2-gamma) has an unbounded slope at e' = 0; "
            "analyse ndo_erlsmc, ndo_pid or na_smc with phi > 0 instead"
        )
    phi = getattr(gains, "phi", None)
    if phi is not None and np.any(np.asarray(phi) <= 0):
        raise ValueError(
            f"{name} with phi = 0 switches (sign(s)) and has no linearisation; linearise the "
            f"boundary-layer law: gains = jf.tuning.boundary_layer_gains({name!r})"
        )


def names(prefix: str, tree) -> list[str]:
    """One name per scalar of `tree`, in `ravel_pytree` order: `prefix.field[i]`."""
    out = []
    for path, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]:
        keys = [str(getattr(k, "name", getattr(k, "idx", getattr(k, "key", k)))) for k in path]
        base = ".".join([prefix, *keys])
        shape = np.shape(leaf)
        if shape == ():
            out.append(base)
        for idx in np.ndindex(*shape) if shape else ():
            out.append(f"{base}[{','.join(map(str, idx))}]")
    return out


def _plant_state(plant, q, u0, rigid: bool) -> PlantState:
    zero = jnp.zeros_like(q)
    if rigid:
        return PlantState(q, zero, q, zero)
    return PlantState(q, zero, q + u0 / plant.tendon_stiffness, zero)


def _open_loop(plant, q, cfg: SimConfig) -> LinearModel:
    n = plants.n_joints(plant)
    u0 = holding_torque(plant, q)
    ps0 = _plant_state(plant, q, u0, cfg.rigid)
    keep = (lambda ps: ps[:2]) if cfg.rigid else (lambda ps: tuple(ps))
    x0, unravel = ravel_pytree(keep(ps0))

    def step(x, u):
        parts = unravel(x)
        ps = PlantState(*parts, *parts) if cfg.rigid else PlantState(*parts)
        return ravel_pytree(keep(plant_step(plant, ps, u, cfg)))[0]

    a, b = jax.jacfwd(step, argnums=(0, 1))(x0, u0)
    fields = ("q", "qd") if cfg.rigid else PlantState._fields
    states = tuple(f"plant.{f}[{i}]" for f in fields for i in range(n))
    c = np.zeros((n, x0.size))
    c[:, :n] = np.eye(n)
    return LinearModel(
        np.asarray(a), np.asarray(b), c, np.zeros((n, n)), cfg.dt, states,
        tuple(f"tau[{i}]" for i in range(n)), tuple(f"q[{i}]" for i in range(n)),
        np.asarray(x0), np.asarray(u0),
    )  # fmt: skip


def _tendon_open_loop(tp, q, cfg: SimConfig) -> LinearModel:
    n, m = tp.routing.shape
    a, b, x0, u0 = tendon_linearize.open_loop_jacobians(tp, q, cfg)
    c = np.zeros((n, x0.size))
    c[:, :n] = np.eye(n)
    states = state_names(actuated(tp, cfg), tendon_linearize.rest(tp, q))
    return LinearModel(
        a, b, c, np.zeros((n, m)), cfg.dt, states, tuple(f"u_motor[{j}]" for j in range(m)),
        tuple(f"q[{i}]" for i in range(n)), x0, u0,
    )  # fmt: skip


def closed_loop_step(plant, controller: Controller, gains, q_ref, cfg: SimConfig):
    """The closed loop's step map on `(plant state, controller state)` pytrees.

    Returns:
      `step(ps, cs, u) -> (ps', cs', tau)`: measure `(q, q')`, the controller's torque plus the
      actuator input `u` (N m), limited, held over `dt` (`plant_step`); reference fixed at
      `q_ref` (rad) with zero rate and acceleration, `t = 0` (the laws are time-invariant).
    """
    nominal = Nominal(plant.jbar, plant.torque_limit, jnp.asarray(cfg.dt, q_ref.dtype))
    zero = jnp.zeros_like(q_ref)
    act = actuated(plant, cfg)

    def step(ps, cs, u):
        obs = Observation(jnp.zeros((), q_ref.dtype), ps.q, ps.qd, q_ref, zero, zero)
        out, cs_next = controller.step(gains, nominal, cs, obs)
        tau = jnp.clip(out.tau + u, -plant.torque_limit, plant.torque_limit)
        return act.step(ps, tau), cs_next, tau

    return step


def equilibrium(plant, controller: Controller, gains, q, cfg: SimConfig, iterations: int = 30):
    """The closed loop's fixed point near posture `q`: `(plant state, controller state, tau)`.

    Newton's method on `f(x) - x = 0` with minimum-norm (least-squares) steps, from the plant
    held at `q` and `controller.init`. Raises ValueError if it does not converge (residual
    1e-10 relative to each entry in float64; in float32 1e-5 relative to each entry or to the
    largest one, float32's rounding floor) or if the torque sits on its limit.
    """
    step = closed_loop_step(plant, controller, gains, q, cfg)
    act = actuated(plant, cfg)
    ps0 = act.rest(q)
    act.check(ps0, None)  # a tendon plant slack or on a stop at q: refused before Newton
    nominal = Nominal(plant.jbar, plant.torque_limit, jnp.asarray(cfg.dt, q.dtype))
    zero = jnp.zeros_like(q)
    cs0 = controller.init(gains, nominal, Observation(zero[0] * 0, q, zero, q, zero, zero))
    x, unravel = ravel_pytree((ps0, cs0))

    def f(x):
        ps, cs = unravel(x)
        ps1, cs1, _ = step(ps, cs, zero)
        return ravel_pytree((ps1, cs1))[0]

    f_jit = jax.jit(f)
    jac = jax.jit(jax.jacfwd(f))
    x64 = x.dtype == jnp.float64
    tol = 1e-10 if x64 else 1e-5
    scale = np.maximum(np.abs(np.asarray(x)), 1e-3)
    for _ in range(iterations):
        r = np.asarray(f_jit(x) - x)
        if np.max(np.abs(r) / scale) < tol:
            break
        # float32: a state that rests at zero (a velocity) keeps a residual of a few ulp of
        # the largest entry's terms, which no Newton step removes; judge it against that entry
        if not x64 and np.max(np.abs(r)) < tol * max(float(np.max(np.abs(np.asarray(x)))), 1.0):
            break
        a = np.asarray(jac(x)) - np.eye(x.size)
        x = x - jnp.asarray(np.linalg.lstsq(a, r, rcond=None)[0], x.dtype)
    else:
        raise ValueError(
            f"no closed-loop equilibrium of {controller.name} found near q = {np.asarray(q)} "
            f"(residual {np.max(np.abs(r)):.3g} after {iterations} Newton steps)"
        )
    ps, cs = unravel(x)
    tau = step(ps, cs, zero)[2]
    if np.any(np.abs(np.asarray(tau)) >= np.asarray(plant.torque_limit)):
        raise ValueError(f"the torque {np.asarray(tau)} N m holding q sits on its limit")
    act.check(ps, tau)
    return ps, cs, tau


def _closed_loop(plant, controller, gains, q, cfg: SimConfig) -> LinearModel:
    check_linearisable(controller, gains)
    gains = jax.tree_util.tree_map(lambda g: jnp.asarray(g, q.dtype), gains)
    n = plants.n_joints(plant)
    ps0, cs0, tau0 = equilibrium(plant, controller, gains, q, cfg)
    step = closed_loop_step(plant, controller, gains, q, cfg)
    act = actuated(plant, cfg)
    x0, unravel = ravel_pytree((act.keep(ps0), cs0))

    def f(x, u):
        parts, cs = unravel(x)
        ps1, cs1, _ = step(act.full(parts), cs, u)
        return ravel_pytree((act.keep(ps1), cs1))[0]

    u0 = jnp.zeros_like(q)
    a, b = jax.jacfwd(f, argnums=(0, 1))(x0, u0)
    states = state_names(act, ps0) + tuple(names("ctrl", cs0))
    c = np.zeros((n, x0.size))
    c[:, :n] = np.eye(n)
    return LinearModel(
        np.asarray(a), np.asarray(b), c, np.zeros((n, n)), cfg.dt, states,
        tuple(f"u[{i}]" for i in range(n)), tuple(f"q[{i}]" for i in range(n)),
        np.asarray(x0), np.asarray(u0),
    )  # fmt: skip


def linearize(plant, controller=None, gains=None, *, at, config: SimConfig | None = None):
    """The discrete-time linear model of the plant (open loop) or of the sampled closed loop.

    `linearize(plant, at=q)`: the plant held still at `q` (input motor torque, output `q`);
    `linearize(plant, controller, gains, at=q)`: plant + observer + controller about the
    closed-loop equilibrium with the reference held at `q` (input: a torque added at the
    actuator, output `q`). See the module docstring for the equations and what is refused.
    A tendon plant: input the motor torques (open loop) or a joint torque added before the
    tension distribution (closed loop), about a point with every tendon taut and no stop
    engaged (`jaxfinger.sim.tendon_linearize`).

    Args:
      plant: a `Plant` (`jf.plants.finger()`, `finger3()`, `liu()`) or a `TendonPlant`
        (`jf.plants.get("finger_tendon")`, `"finger3_tendon"`).
      controller: a `Controller` or its registry name; None for the open-loop plant.
      gains: its gains (default: `controller.default_gains`, Table 1).
      at: (n,) rad, the posture (or a number for every joint).
      config: `SimConfig` for dt, substeps, integrator and joint model (default
        `SimConfig(t_final=1.0)`: 1 ms, the plant's recommended substeps, RK4).

    Returns:
      A `LinearModel` (A, B, C, D, dt, state/input/output names, operating point).

    Raises:
      ValueError: a switching law (use `jf.tuning.boundary_layer_gains`), no equilibrium, the
        holding torque on its limit, or (tendon plant) a slack tendon, an engaged stop, an
        infeasible tension distribution or the fingertip on its contact object.
    """
    dtype = jnp.result_type(plant.jbar)
    q = jnp.broadcast_to(jnp.asarray(at, dtype), (plants.n_joints(plant),))
    if controller is None and gains is not None:
        raise ValueError("gains given without a controller")
    if models.is_tendon(plant):  # slack or on a stop at rest at q: refused before any compile
        tendon_linearize.check_operating_point(plant, tendon_linearize.rest(plant, q))
        if controller is None:
            return _tendon_open_loop(plant, q, resolve_config(plant, config))
    cfg = resolve_config(plant, config)
    if controller is None:
        return _open_loop(plant, q, cfg)
    if isinstance(controller, str):
        from ..controllers import get

        controller = get(controller)
    gains = controller.default_gains if gains is None else gains
    return _closed_loop(plant, controller, gains, q, cfg)
