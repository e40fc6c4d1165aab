"""jaxfinger.integrators: orders of accuracy on the plant, exact one-step maps (float64)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfinger import integrators, plants
from jaxfinger.dynamics.plants import PlantState


@functools.partial(jax.jit, static_argnames=("integrator",))
def final_state(plant, state, tau, t_final, n_steps, integrator):
    """Flexible plant under a constant torque, integrated to `t_final` in `n_steps` steps.

    `n_steps` is traced (a while loop), so every step size shares one compilation.
    """
    step = integrators.get(integrator)
    h = t_final / n_steps
    zero = jnp.zeros_like(tau)

    def accel(x, v):
        return plants.acceleration(plant, PlantState(x[0], v[0], x[1], v[1]), tau, zero)

    carry = ((state.q, state.theta), (state.qd, state.thetad))
    (q, th), (qd, thd) = jax.lax.fori_loop(0, n_steps, lambda _, c: step(accel, *c, h), carry)
    return jnp.concatenate([q, th, qd, thd])


@pytest.fixture(scope="module")
def convergence():
    """Final-state errors at T = 0.05 s of the full (damped, gravity-loaded) finger."""
    plant = plants.finger()
    state = PlantState(jnp.array([0.2]), jnp.array([1.0]), jnp.array([0.3]), jnp.array([-2.0]))
    tau = jnp.array([0.05])
    t_final = 0.05
    # |lambda| h <= 0.23 at the coarsest step (|lambda|max = 234 1/s): the asymptotic regime.
    exact = final_state(plant, state, tau, t_final, 6400, "rk4")
    # Semi-implicit Euler's error has a large second-order part at coarse steps; it is in its
    # first-order regime from about 400 steps (order 1.07 -> 1.02 over 400 -> 1600).
    steps = {"rk4": (50, 100, 200), "euler": (400, 800, 1600)}
    return {
        name: [
            float(jnp.max(jnp.abs(final_state(plant, state, tau, t_final, n, name) - exact)))
            for n in ns
        ]
        for name, ns in steps.items()
    }


def test_rk4_is_fourth_order_on_the_plant(convergence):
    e = convergence["rk4"]
    orders = np.log2(np.asarray(e[:-1]) / np.asarray(e[1:]))
    assert e[-1] > 1e-13  # the errors are truncation errors, not round-off
    np.testing.assert_allclose(orders, 4.0, atol=0.3)


def test_semi_implicit_euler_is_first_order_on_the_plant(convergence):
    e = convergence["euler"]
    orders = np.log2(np.asarray(e[:-1]) / np.asarray(e[1:]))
    np.testing.assert_allclose(orders, 1.0, atol=0.1)


def oscillator(omega):
    return lambda x, v: -(omega**2) * x


def test_rk4_step_is_the_degree_four_taylor_polynomial_of_the_flow():
    """For `y' = A y` one RK4 step is `sum_{k<=4} (hA)^k / k!` applied to `y` exactly."""
    omega, h = 7.0, 0.03
    a = np.array([[0.0, 1.0], [-(omega**2), 0.0]])
    m = sum(np.linalg.matrix_power(h * a, k) / np.prod(np.arange(1, k + 1)) for k in range(5))
    y = np.array([0.4, -1.3])
    x1, v1 = integrators.rk4(oscillator(omega), jnp.asarray(y[0]), jnp.asarray(y[1]), h)
    np.testing.assert_allclose([float(x1), float(v1)], m @ y, rtol=1e-14)


def test_semi_implicit_euler_conserves_its_modified_energy():
    """Symplectic Euler keeps `v^2 + w^2 x^2 - h w^2 x v` exactly (a shadow Hamiltonian)."""
    omega, h = 50.0, 1e-3
    step = jax.jit(lambda x, v: integrators.semi_implicit_euler(oscillator(omega), x, v, h))
    x, v = jnp.asarray(0.3), jnp.asarray(2.0)

    def shadow(x, v):
        return float(v**2 + omega**2 * x**2 - h * omega**2 * x * v)

    def energy(x, v):
        return float(v**2 + omega**2 * x**2)

    h0, e0 = shadow(x, v), energy(x, v)
    worst_shadow, worst_energy = 0.0, 0.0
    for _ in range(2000):  # 16 periods
        x, v = step(x, v)
        worst_shadow = max(worst_shadow, abs(shadow(x, v) / h0 - 1))
        worst_energy = max(worst_energy, abs(energy(x, v) / e0 - 1))
    assert worst_shadow < 1e-12
    assert worst_energy > 1e-3  # the true energy does oscillate, by O(omega h)


@pytest.mark.parametrize("name", ["rk4", "euler"])
def test_integrators_accept_any_pytree(name):
    """A dict of arrays with different shapes steps exactly like the stacked vector."""
    step = integrators.get(name)
    k = jnp.array([1.0, 4.0, 9.0])

    def accel_flat(x, v):
        return -k * x - 0.1 * v

    def accel_tree(x, v):
        flat = accel_flat(
            jnp.concatenate([x["a"], x["b"][None]]), jnp.concatenate([v["a"], v["b"][None]])
        )
        return {"a": flat[:2], "b": flat[2]}

    x = jnp.array([0.1, -0.2, 0.3])
    v = jnp.array([1.0, 0.5, -0.5])
    xf, vf = step(accel_flat, x, v, 0.01)
    xt, vt = step(accel_tree, {"a": x[:2], "b": x[2]}, {"a": v[:2], "b": v[2]}, 0.01)
    np.testing.assert_allclose(np.concatenate([xt["a"], xt["b"][None]]), xf, rtol=1e-15)
    np.testing.assert_allclose(np.concatenate([vt["a"], vt["b"][None]]), vf, rtol=1e-15)


def test_unknown_integrator_lists_the_valid_names():
    with pytest.raises(ValueError, match=r"unknown integrator 'rk45'.*\['euler', 'rk4'\]"):
        integrators.get("rk45")
