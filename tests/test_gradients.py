"""Forward- and reverse-mode gradients of a rollout cost (jaxfinger/sim/gradients.py), float64."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger.sim import gradients


def quadratic(p, a):
    return jnp.sum(a * p["x"] ** 2) + jnp.sin(p["y"]) * p["x"][0]


@pytest.mark.slow
def test_forward_mode_equals_the_analytic_gradient_of_a_pytree_function():
    p = {"x": jnp.array([1.0, -2.0]), "y": jnp.asarray(0.3)}
    a = jnp.array([3.0, 0.5])
    value, grad = gradients.forward_value_and_grad(quadratic)(p, a)
    assert value == pytest.approx(float(quadratic(p, a)), rel=1e-15)
    # d/dx_i = 2 a_i x_i + sin(y) [i == 0]; d/dy = cos(y) x_0
    np.testing.assert_allclose(grad["x"], [2 * 3.0 * 1.0 + np.sin(0.3), 2 * 0.5 * -2.0], 1e-14)
    np.testing.assert_allclose(grad["y"], np.cos(0.3) * 1.0, rtol=1e-14)
    # Another argument, under jit and vmap.
    g_a = jax.jit(gradients.forward_value_and_grad(quadratic, argnums=1))(p, a)[1]
    np.testing.assert_allclose(g_a, p["x"] ** 2, rtol=1e-14)
    batch = jax.vmap(gradients.value_and_grad(quadratic), in_axes=({"x": 0, "y": None}, None))
    values, grads = batch({"x": jnp.ones((4, 2)), "y": jnp.asarray(0.3)}, a)
    assert values.shape == (4,) and grads["x"].shape == (4, 2) and grads["y"].shape == (4,)


@pytest.mark.slow
def test_auto_takes_forward_mode_for_few_parameters_and_reverse_mode_for_many():
    def f(x):
        return jnp.sum(jnp.sin(x) ** 2)

    lanes = gradients.FORWARD_MAX_LANES
    few, many = jnp.ones(lanes), jnp.ones(lanes + 1)
    jaxpr_few = str(jax.make_jaxpr(gradients.value_and_grad(f))(few))
    jaxpr_many = str(jax.make_jaxpr(gradients.value_and_grad(f))(many))
    # Forward mode vmaps the tangents: the identity basis appears as an iota/eye.
    assert "iota" in jaxpr_few and "iota" not in jaxpr_many
    # A cost over `batch` rollouts counts k x batch lanes.
    three = jnp.ones(3)
    batched = str(jax.make_jaxpr(gradients.value_and_grad(f, batch=lanes // 3))(three))
    over = str(jax.make_jaxpr(gradients.value_and_grad(f, batch=lanes // 3 + 1))(three))
    assert "iota" in batched and "iota" not in over
    with pytest.raises(ValueError, match="batch must be an integer >= 1"):
        gradients.value_and_grad(f, batch=0)
    for x in (few, many):
        np.testing.assert_allclose(gradients.value_and_grad(f)(x)[1], jax.grad(f)(x), rtol=1e-14)
    with pytest.raises(ValueError, match="mode must be one of"):
        gradients.value_and_grad(f, mode="sideways")
    with pytest.raises(TypeError, match="argnums must be an int"):
        gradients.forward_value_and_grad(f, argnums=(0, 1))


@pytest.mark.slow
def test_forward_and_reverse_mode_agree_through_a_rollout_and_match_central_differences():
    plant, ctrl = jf.plants.finger(), jf.controllers.get("na_smc")
    cost = jf.make_cost(plant, ctrl, jf.scenarios.gaussian_noise(seed=1), t_final=0.4)
    gains = ctrl.default_gains
    v_f, g_f = jax.jit(jf.value_and_grad(cost))(gains)
    v_r, g_r = jax.jit(jf.value_and_grad(cost, mode="reverse"))(gains)
    assert float(v_f) == pytest.approx(float(v_r), rel=1e-13)
    for name in gains._fields:
        a, b = float(getattr(g_f, name)), float(getattr(g_r, name))
        assert np.isfinite(a) and a == pytest.approx(b, rel=1e-8, abs=1e-14), name
    # Central differences on one gain (NA-SMC is smooth): relative step 1e-5.
    name = gains._fields[0]
    x = float(getattr(gains, name))
    h = 1e-5 * abs(x)
    plus = float(cost(gains._replace(**{name: x + h})))
    minus = float(cost(gains._replace(**{name: x - h})))
    assert float(getattr(g_f, name)) == pytest.approx((plus - minus) / (2 * h), rel=1e-5)
