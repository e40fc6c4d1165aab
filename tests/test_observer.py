"""The nonlinear disturbance observer (corrected paper eq. 10) in and out of the loop (float64).

On a rigid plant whose inertia equals the nominal `Jbar`, without friction, the lumped
disturbance `d` of eq. (4) is exactly the load torque, the velocity increment measures it
exactly, and the exact-exponential discretisation must give `d - d_hat = d_tilde_0 exp(-K t)`.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import observer

DT = 1e-3
GAINS_K = (50.0, 100.0)


def frictionless_liu():
    plant = jf.plants.liu()
    plant = plant._replace(link_damping=jnp.zeros_like(plant.link_damping))
    # J + M == Jbar exactly (no friction, gravity or spring): d is the load torque itself.
    j = plant.link_inertia + plant.mass * plant.com**2 + plant.motor_inertia
    np.testing.assert_array_equal(np.asarray(j), np.asarray(plant.jbar))
    return plant


def observer_errors(disturbance, t_final):
    """`(t, d - d_hat)` for each K in GAINS_K (leading axis), NDO-NFTSM in the loop."""
    ctrl = jf.controllers.get("ndo_nftsm")
    scen = jf.scenarios.scenario(jf.scenarios.sine(), disturbance)
    gains = jax.vmap(lambda k: ctrl.default_gains._replace(K=k))(jnp.asarray(GAINS_K))
    plant = frictionless_liu()
    trajs = jax.vmap(lambda g: jf.simulate(plant, ctrl, g, scen, t_final=t_final, dt=DT))(gains)
    assert not np.any(np.asarray(trajs.diverged))
    # The true lumped disturbance recorded by the rollout is the applied load torque.
    np.testing.assert_allclose(trajs.d, trajs.tau_d[:, :, 0], rtol=1e-9, atol=1e-12)
    return np.asarray(trajs.t[0]), np.asarray(trajs.d - trajs.d_hat)[..., 0]


@pytest.fixture(scope="module")
def constant_case():
    return observer_errors(jf.scenarios.constant(-5.0), t_final=1.0)


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_constant_disturbance_error_decays_at_rate_k(constant_case):
    t, err = constant_case
    for k_gain, e in zip(GAINS_K, err, strict=True):
        keep = np.abs(e) > 1e-6 * 5.0  # above round-off (about 1e-15 N m)
        assert keep.sum() > 100
        slope, intercept = np.polyfit(t[keep], np.log(np.abs(e[keep])), 1)
        np.testing.assert_allclose(-slope, k_gain, rtol=1e-6)
        np.testing.assert_allclose(np.exp(intercept), 5.0, rtol=1e-6)
        # Pointwise, not only on average: d_tilde(t_k) = d_tilde(0) exp(-K t_k).
        np.testing.assert_allclose(e[keep], -5.0 * np.exp(-k_gain * t[keep]), rtol=1e-8)


@pytest.fixture(scope="module")
def sine_case():
    amplitude, omega = 1.0, 2.0 * np.pi  # |d'| <= L = 2 pi N m/s
    t, err = observer_errors(jf.scenarios.sinusoid(amplitude, omega), t_final=1.0)
    steady = t >= 0.5  # transients exp(-K t) < 1e-10 by then; one full period of the sine
    return amplitude, omega, np.abs(err[:, steady]).max(axis=1)


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_slowly_varying_disturbance_error_is_about_l_over_k(sine_case):
    amplitude, omega, peak = sine_case
    bound = amplitude * omega / np.asarray(GAINS_K)  # L / K
    # The 1 ms sample-and-hold adds about L dt (2 % / 10 % at K = 50 / 100).
    assert np.all(peak > 0.9 * bound)
    assert np.all(peak < 1.15 * bound)
    # It shrinks like 1/K: doubling K about halves it.
    np.testing.assert_allclose(peak[0] / peak[1], 2.0, rtol=0.1)


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_slowly_varying_disturbance_error_matches_discrete_filter(sine_case):
    """Exact steady amplitude of `d_hat_k = (1 - a) d_hat_{k-1} + a d_{k-1}`, `a = 1 - e^{-K dt}`.

    The measurement of period k sees the disturbance held from the start of that period.
    """
    amplitude, omega, peak = sine_case
    a = 1.0 - np.exp(-np.asarray(GAINS_K) * DT)
    z_inv = np.exp(-1j * omega * DT)
    gain = np.abs(1.0 - a * z_inv / (1.0 - (1.0 - a) * z_inv))
    # The sampled peak of a sinusoid is below its amplitude by at most 1 - cos(omega dt / 2).
    np.testing.assert_allclose(peak, amplitude * gain, rtol=2e-5)


def test_update_is_the_exact_exponential_step(key):
    kd, kv, kt = jax.random.split(key, 3)
    jbar = jnp.array([3e-4, 2e-4, 1e-2])
    state = observer.ObserverState(
        jax.random.normal(kd, (3,)), jax.random.normal(kv, (3,)), jax.random.normal(kt, (3,))
    )
    qd = state.qd_prev + jnp.array([1e-3, -2e-3, 5e-4])
    k_gain, dt = 40.205, 1e-3
    new = observer.update(k_gain, jbar, state, qd, dt)
    d_meas = np.asarray(state.tau_prev) - np.asarray(jbar) * np.asarray(qd - state.qd_prev) / dt
    alpha = 1.0 - np.exp(-k_gain * dt)
    expected = np.asarray(state.d_hat) + alpha * (d_meas - np.asarray(state.d_hat))
    np.testing.assert_allclose(np.asarray(new.d_hat), expected, rtol=1e-13)
    np.testing.assert_array_equal(np.asarray(new.qd_prev), np.asarray(qd))
    np.testing.assert_array_equal(np.asarray(new.tau_prev), np.asarray(state.tau_prev))
    recorded = observer.record_torque(new, jnp.ones(3))
    np.testing.assert_array_equal(np.asarray(recorded.tau_prev), 1.0)
    np.testing.assert_array_equal(np.asarray(recorded.d_hat), np.asarray(new.d_hat))


def test_init_starts_at_rest():
    state = observer.init(jnp.array([0.5, -1.0]))
    np.testing.assert_array_equal(np.asarray(state.d_hat), 0.0)
    np.testing.assert_array_equal(np.asarray(state.qd_prev), [0.5, -1.0])
    np.testing.assert_array_equal(np.asarray(state.tau_prev), 0.0)
