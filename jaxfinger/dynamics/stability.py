"""Stability of the time stepping: plant eigenvalues and the substep count that integrates them.

The plant linearised at its rest state (zero input), `y' = A y` with `y = (q, theta, q',
theta')` (rigid: `(q, q')`), has eigenvalues `lambda`; one integrator step of size `h` maps
`y -> S(h) y`. A substep count is stable when the spectral radius of `S(dt / substeps)` is at
most 1, and accurate when `|lambda| h` stays below the integrator's `ACCURACY_TARGET` for the
oscillatory (tendon) modes.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from . import integrators, joint_plant
from .joint_plant import Plant, PlantState

__all__ = [
    "minimum_stable_substeps",
    "plant_eigenvalues",
    "recommended_substeps",
    "step_is_stable",
    "step_spectral_radius",
]


def _first_order_field(plant: Plant, rigid: bool):
    n = joint_plant.n_joints(plant)

    def field(y):
        q, th, qd, thd = jnp.split(y, 4) if not rigid else (y[:n], y[:n], y[n:], y[n:])
        state = PlantState(q, qd, th, thd)
        zero = jnp.zeros(n, y.dtype)
        qdd, thdd = joint_plant.acceleration(plant, state, zero, zero, rigid)
        if rigid:
            return jnp.concatenate([qd, qdd])
        return jnp.concatenate([qd, thd, qdd, thdd])

    return field


def _rest_vector(plant: Plant, rigid: bool):
    q = jnp.asarray(plant.spring_rest)
    st = joint_plant.rest_state(plant, q, jnp.zeros_like(q), rigid)
    if rigid:
        return jnp.concatenate([st.q, st.qd])
    return jnp.concatenate([st.q, st.theta, st.qd, st.thetad])


# The linearisations below run outside any user jit (in `SimConfig.resolve`, on every `simulate`
# / `make_cost` call). Jitted once per (joint count, integrator, model), they cost about 0.3 ms
# instead of 0.4 s op by op for `finger3()`, and a cold first call ~3x less.
@functools.partial(jax.jit, static_argnames=("rigid",))
def _field_jacobian(plant: Plant, rigid: bool):
    return jax.jacfwd(_first_order_field(plant, rigid))(_rest_vector(plant, rigid))


@functools.partial(jax.jit, static_argnames=("integrator", "rigid"))
def _step_jacobian(plant: Plant, h, integrator: str, rigid: bool):
    field = _first_order_field(plant, rigid)
    n = joint_plant.n_joints(plant)
    k = n if rigid else 2 * n
    step_fn = integrators.get(integrator)

    def one_step(y):
        accel = lambda x, v: field(jnp.concatenate([x, v]))[k:]  # noqa: E731
        x, v = step_fn(accel, y[:k], y[k:], h)
        return jnp.concatenate([x, v])

    return jax.jacfwd(one_step)(_rest_vector(plant, rigid))


def plant_eigenvalues(plant: Plant, rigid: bool = False) -> np.ndarray:
    """Eigenvalues (1/s) of the plant linearised at its rest state, with zero input."""
    jac = _field_jacobian(plant, bool(rigid))
    return np.linalg.eigvals(np.asarray(jac, dtype=float))


def step_spectral_radius(plant: Plant, h: float, integrator: str, rigid: bool = False) -> float:
    """Spectral radius of one linearised integrator step of size `h`: > 1 means unstable."""
    integrators.get(integrator)  # a clear ValueError for an unknown name, before tracing
    jac = _step_jacobian(plant, h, integrator, bool(rigid))
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(jac, dtype=float)))))


def step_is_stable(plant: Plant, h: float, integrator: str, rigid: bool = False, lam=None) -> bool:
    """Whether one linearised integrator step of size `h` grows no faster than the plant.

    Spectral radius `<= 1` for a plant stable at rest; for one unstable at rest (a mode with
    `Re lambda > 0`, e.g. a spring rest that lifts the link above the horizontal) the
    continuous motion grows by `exp(max Re lambda h)` a step, and the step may grow as much (to
    a float32 Jacobian's rounding), not more. `lam`: `plant_eigenvalues(plant, rigid)` if known.
    """
    radius = step_spectral_radius(plant, h, integrator, rigid)
    if radius <= 1.0 + 1e-9:
        return True
    growth = float(np.max((plant_eigenvalues(plant, rigid) if lam is None else lam).real))
    return growth > 0.0 and radius <= math.exp(growth * h) * (1.0 + 1e-6)


def recommended_substeps(plant: Plant, dt: float, integrator: str = "rk4", rigid=False) -> int:
    """Smallest stable substep count resolving the plant's oscillatory modes accurately.

    With `lambda` the eigenvalues of the plant linearised at rest: `|lambda| h <=
    ACCURACY_TARGET` for oscillatory modes (the tendon resonance), `|lambda| h <=
    REAL_MODE_LIMIT` for real (overdamped) modes, whose fast transients need stability, not
    accuracy; then the linearised step must have spectral radius <= 1 (at most
    `exp(max Re lambda h)` for a plant unstable at rest). The default finger at
    1 ms needs 1 RK4 substep, `finger3()` 8 (its distal tendon damping mode, 1.5e4 1/s).
    """
    lam = plant_eigenvalues(plant, rigid)
    oscillatory = np.abs(lam.imag) > 1e-9 * np.maximum(np.abs(lam), 1.0)
    needs = [0.0]
    if np.any(oscillatory):
        needs.append(np.max(np.abs(lam[oscillatory])) / integrators.ACCURACY_TARGET[integrator])
    if np.any(~oscillatory):
        needs.append(np.max(np.abs(lam[~oscillatory])) / integrators.REAL_MODE_LIMIT[integrator])
    substeps = max(1, math.ceil(max(needs) * dt - 1e-9))
    while not step_is_stable(plant, dt / substeps, integrator, rigid, lam):
        substeps += 1
        if substeps > 100_000:
            raise ValueError(
                "plant: no stable substep count below 100000 at dt = "
                f"{dt} s (its fastest mode is {np.max(np.abs(lam)):.3g} 1/s: check it)"
            )
    return substeps


def minimum_stable_substeps(
    plant: Plant, dt: float, integrator: str, rigid: bool, start: int
) -> int:
    """Smallest substep count (searching up from `start`) whose linearised step is stable."""
    n = start
    lam = plant_eigenvalues(plant, rigid)
    while not step_is_stable(plant, dt / n, integrator, rigid, lam) and n < 1_000_000:
        n = max(n + 1, int(n * 1.25))
    lo = max(1, n // 2)
    while lo < n and not step_is_stable(plant, dt / lo, integrator, rigid, lam):
        lo += 1
    return lo
