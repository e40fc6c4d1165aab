"""Fixed-step integrators for second-order systems `x'' = a(x, x')`.

`x` and `v` are pytrees (here `(q, theta)` and `(q', theta')`); `accel(x, v) -> a` returns a
pytree like `v`. The torque and disturbance are held over each step (zero-order hold), so the
vector field has no explicit time dependence inside a step.
"""

from __future__ import annotations

from collections.abc import Callable

import jax

_tmap = jax.tree_util.tree_map


def rk4(accel: Callable, x, v, h):
    """Classical 4th-order Runge-Kutta step of `(x, v)' = (v, a(x, v))` with step `h` (s)."""

    def axpy(y, dy, c):
        return _tmap(lambda a, b: a + c * b, y, dy)

    k1x, k1v = v, accel(x, v)
    x2, v2 = axpy(x, k1x, h / 2), axpy(v, k1v, h / 2)
    k2x, k2v = v2, accel(x2, v2)
    x3, v3 = axpy(x, k2x, h / 2), axpy(v, k2v, h / 2)
    k3x, k3v = v3, accel(x3, v3)
    x4, v4 = axpy(x, k3x, h), axpy(v, k3v, h)
    k4x, k4v = v4, accel(x4, v4)

    def combine(y, a, b, c, d):
        return y + (h / 6) * (a + 2 * b + 2 * c + d)

    return _tmap(combine, x, k1x, k2x, k3x, k4x), _tmap(combine, v, k1v, k2v, k3v, k4v)


def semi_implicit_euler(accel: Callable, x, v, h):
    """Symplectic (semi-implicit) Euler: `v+ = v + h a(x, v)`, `x+ = x + h v+`.

    One force evaluation per step (4x cheaper than RK4), first order, but symplectic: for an
    undamped oscillator the energy error stays bounded instead of drifting. Stable for
    `omega h < 2`.
    """
    a = accel(x, v)
    v_next = _tmap(lambda vi, ai: vi + h * ai, v, a)
    x_next = _tmap(lambda xi, vi: xi + h * vi, x, v_next)
    return x_next, v_next


INTEGRATORS = {"rk4": rk4, "euler": semi_implicit_euler}

# Largest |lambda| h of the linearised plant for which each scheme is accurate enough for the
# default substep choice (see `simulate.recommended_substeps`): RK4's relative one-step error at
# |lambda h| = 0.25 is below 1e-5; semi-implicit Euler is first order and needs smaller steps.
ACCURACY_TARGET = {"rk4": 0.25, "euler": 0.02}
# Largest |lambda| h for real (overdamped) modes: inside the real stability interval (RK4:
# 2.785; explicit Euler on velocities: 2) with margin, and monotone for Euler.
REAL_MODE_LIMIT = {"rk4": 2.0, "euler": 1.0}


def get(name: str) -> Callable:
    """An integrator by name: `"rk4"` or `"euler"`."""
    if name not in INTEGRATORS:
        raise ValueError(f"unknown integrator {name!r}; valid names: {sorted(INTEGRATORS)}")
    return INTEGRATORS[name]
