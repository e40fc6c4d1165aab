"""Specifications of jaxfinger.optim.smoothing and the refinement choices it drives (float64)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import refine, tuning
from jaxfinger.optim import smoothing

NFTSM = jf.controllers.get("ndo_nftsm")
SPACE = tuning.search_space(NFTSM)
A = jnp.asarray([1.0, 3.0, 0.5])
B = jnp.asarray([0.2, -1.0, 2.0])
Y = jnp.asarray([0.3, -0.7, 1.1])


def quadratic(y):
    return jnp.sum(A * y**2) + jnp.dot(B, y)


def _estimates(f, sigma, n_keys=64, n_pairs=64):
    keys = jax.random.split(jax.random.PRNGKey(5), n_keys)
    one = lambda k: smoothing.smoothed_value_and_grad(f, Y, k, sigma, n_pairs)[1]  # noqa: E731
    return np.asarray(jax.vmap(one)(keys))  # (n_keys, dim): independent estimates


@pytest.mark.slow
@pytest.mark.parametrize("sigma", [0.05, jnp.asarray([0.01, 0.1, 0.3])])
def test_smoothed_gradient_of_a_quadratic_is_unbiased(sigma):
    """E[estimate] = grad f exactly for a quadratic; tolerance: 4 standard errors of the mean of
    64 independent estimates per coordinate (a false failure has probability ~1e-4)."""
    g = _estimates(quadratic, sigma)
    mean, se = g.mean(0), g.std(0, ddof=1) / np.sqrt(g.shape[0])
    exact = np.asarray(jax.grad(quadratic)(Y))
    assert np.all(np.abs(mean - exact) < 4 * se + 1e-12), (mean, exact, se)
    # The test can fail: a wrong sign or scale lies many standard errors away.
    assert not np.all(np.abs(-mean - exact) < 4 * se + 1e-12)


def test_smoothed_gradient_of_a_smooth_function_matches_its_analytic_value():
    """For f = sum sin(y): grad f_sigma = cos(y) exp(-sigma^2/2) exactly, within 4 SE."""
    sigma = 0.05
    g = _estimates(lambda y: jnp.sum(jnp.sin(y)), sigma)
    mean, se = g.mean(0), g.std(0, ddof=1) / np.sqrt(g.shape[0])
    smoothed_exact = np.cos(np.asarray(Y)) * np.exp(-(sigma**2) / 2)
    assert np.all(np.abs(mean - smoothed_exact) < 4 * se + 1e-12)
    # ...which is the analytic gradient up to the smoothing bias (0.125 % at sigma = 0.05).
    np.testing.assert_allclose(mean, np.cos(np.asarray(Y)), rtol=2e-2)


def test_choose_gradient_follows_the_agreement_and_obeys_overrides():
    g = np.array([1.0, 2.0, 0.0])
    assert smoothing.choose_gradient("auto", g, g + 0.1).gradient == "autodiff"
    choice = smoothing.choose_gradient("auto", g, -g)
    assert choice.gradient == "smoothed" and choice.cosine == pytest.approx(-1.0)
    assert smoothing.choose_gradient("auto", np.zeros(3), g).gradient == "smoothed"  # undefined
    assert smoothing.choose_gradient("autodiff", g, -g).gradient == "autodiff"
    with pytest.raises(ValueError, match="gradient"):
        smoothing.choose_gradient("finite", g, g)


# --- refinement: smoothed and automatic gradients, projected steps ------------------------------

TOY_OPT = {"beta": 0.05, "k1": 7.0, "K": 120.0}


def toy_cost(gains):
    return sum((jnp.log10(getattr(gains, n)) - np.log10(v)) ** 2 for n, v in TOY_OPT.items())


@pytest.mark.slow
def test_smoothed_refinement_descends_and_reports_its_gradient():
    gains0 = NFTSM.default_gains
    res = refine.refine(
        toy_cost, gains0, SPACE, gradient="smoothed", n_steps=20, learning_rate=0.05
    )
    assert res.gradient == "smoothed" and res.improved, res.message
    assert res.true_cost_after < 0.5 * res.true_cost_before


@pytest.mark.slow
def test_auto_gradient_picks_autodiff_on_a_smooth_cost():
    res = refine.refine(toy_cost, NFTSM.default_gains, SPACE, gradient="auto", n_steps=3)
    assert res.gradient == "autodiff" and res.gradient_cosine > 0.9, res.gradient_reason


@pytest.mark.slow
def test_projected_steps_leave_a_face_that_the_logit_freezes():
    """Start on the upper face K = 500 with the optimum inside at K = 120."""
    gains0 = NFTSM.default_gains._replace(beta=0.05, k1=7.0, K=500.0)
    kw = dict(n_steps=30, learning_rate=0.05)
    box = refine.refine(toy_cost, gains0, SPACE, parametrization="box", **kw)
    logit = refine.refine(toy_cost, gains0, SPACE, parametrization="logit", **kw)
    assert box.parametrization == "box" and box.improved
    assert abs(np.log10(float(box.gains.K)) - np.log10(120.0)) < 0.1
    assert float(logit.gains.K) > 450.0  # the saturating logit barely moves off the face
    x = np.asarray(tuning.from_gains(SPACE, box.gains))
    assert np.all(x >= np.asarray(SPACE.lower)) and np.all(x <= np.asarray(SPACE.upper))


def test_refine_rejects_bad_gradient_options():
    with pytest.raises(ValueError, match="gradient"):
        refine.refine(toy_cost, NFTSM.default_gains, SPACE, gradient="fd", n_steps=1)
    with pytest.raises(ValueError, match="parametrization"):
        refine.refine(toy_cost, NFTSM.default_gains, SPACE, parametrization="tanh", n_steps=1)
    with pytest.raises(ValueError, match="smoothing_scale"):
        refine.refine(toy_cost, NFTSM.default_gains, SPACE, smoothing_scale=0.0, n_steps=1)
