"""float32, the library's default precision, in the float64 test session (`float32` fixture).

A float32 run must stay float32 end to end, follow the float64 trajectory to rounding level,
keep its gradients finite where fractional powers meet zero, and a float32 PSO run must be a
deterministic function of its key.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf

T_FINAL = 1.0  # s
# max |q_float32 - q_float64| over the 1 s run; measured 2e-7 rad for NDO-NFTSM (the chattering
# sign reaching term included), so 1e-5 rad leaves a 50x margin for platform rounding.
Q_TOLERANCE = 1e-5  # rad


def _simulate():
    """NDO-NFTSM on the finger, `sin t` tracking under a `0.05 sin t` N m disturbance."""
    plant = jf.plants.finger()
    ctrl = jf.controllers.get("ndo_nftsm")
    scen = jf.scenarios.sine_disturbance()
    return jf.simulate(plant, ctrl, ctrl.default_gains, scen, t_final=T_FINAL)


def _cost(t_final):
    """The eq. (38) cost of NDO-NFTSM's gains on the Table 3 scenario (starts with e = e' = 0)."""
    plant = jf.plants.finger()
    ctrl = jf.controllers.get("ndo_nftsm")
    cost = jf.make_cost(plant, ctrl, jf.scenarios.gaussian_noise(seed=0), t_final=t_final)
    return cost, ctrl.default_gains


@pytest.fixture(scope="module")
def reference64():
    """The float64 trajectory (the session default), computed before any `float32` test."""
    traj = _simulate()
    assert traj.q.dtype == jnp.float64
    return traj


@pytest.mark.slow
def test_simulate_in_float32_is_float32_and_follows_the_float64_trajectory(reference64, float32):
    traj = _simulate()
    for name, value in traj._asdict().items():
        if jnp.issubdtype(value.dtype, jnp.floating):
            assert value.dtype == jnp.float32, name
    assert not bool(traj.diverged)
    q32, q64 = np.asarray(traj.q, dtype=np.float64), np.asarray(reference64.q)
    assert np.max(np.abs(q32 - q64)) <= Q_TOLERANCE
    assert np.max(np.abs(q64)) > 0.5  # a real trajectory, not a resting finger


@pytest.mark.slow
def test_make_cost_gradient_is_finite_in_float32_from_zero_error(float32):
    cost, gains = _cost(t_final=0.5)
    value, grad = jax.jit(jax.value_and_grad(cost))(gains)
    assert value.dtype == jnp.float32 and np.isfinite(float(value))
    leaves = jax.tree.leaves(grad)
    assert all(leaf.dtype == jnp.float32 for leaf in leaves)
    assert all(np.isfinite(float(leaf)) for leaf in leaves)
    assert any(float(leaf) != 0.0 for leaf in leaves)


@pytest.mark.slow
def test_float32_pso_run_is_reproducible_from_its_key(float32):
    cost, gains = _cost(t_final=0.3)

    def fitness(x):  # x = (beta, k1, K)
        return cost(gains._replace(beta=x[0], k1=x[1], K=x[2]))

    lower, upper = jnp.array([1e-3, 1.0, 5.0]), jnp.array([1.0, 100.0, 500.0])
    scale = jnp.array([True, True, True])

    def run(seed):
        return jf.pso.minimize(
            fitness,
            lower,
            upper,
            key=jax.random.PRNGKey(seed),
            n_particles=8,
            n_iterations=4,
            scale=scale,
        )

    first, again, other = run(0), run(0), run(1)
    assert first.best_position.dtype == jnp.float32
    assert np.isfinite(float(first.best_fitness))
    np.testing.assert_array_equal(first.best_position, again.best_position)
    assert float(first.best_fitness) == float(again.best_fitness)
    np.testing.assert_array_equal(first.history.best_fitness, again.history.best_fitness)
    assert not np.array_equal(first.best_position, other.best_position)
