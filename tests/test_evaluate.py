"""`jf.evaluate`: a batch of gains on every local device, with the bits of one device."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger.optim.space import search_space
from jaxfinger.scale import evaluate as evaluate_module

CTRL = jf.controllers.get("ndo_nftsm")


def _cost():
    return jf.make_cost(jf.plants.finger(), CTRL, jf.scenarios.gaussian_noise(), t_final=0.2)


@pytest.fixture(scope="module")
def cost():
    return _cost()


def _batch(n, seed=0):
    rng = np.random.default_rng(seed)
    return jax.tree.map(lambda g: g * rng.uniform(0.8, 1.2, n), CTRL.default_gains)


def _one_device(cost, gains):
    """The README's old way: `jax.jit(jax.vmap(cost))` on device 0."""
    gains = jax.device_put(gains, jax.devices()[0])
    return jax.jit(jax.vmap(cost.cost, (0, None, None)))(gains, cost.plant, cost.scenario)


def _same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    np.testing.assert_array_equal(a.view(f"u{a.itemsize}"), b.view(f"u{b.itemsize}"))


# 5 (not a multiple of the device count) stays fast; 32 and 40 compile again: slow.
@pytest.mark.parametrize("n", [5, *(pytest.param(n, marks=pytest.mark.slow) for n in (32, 40))])
def test_the_same_bits_as_one_device_in_float64(cost, n):
    gains = _batch(n)
    out = jf.evaluate(cost, gains)
    assert out.shape == (n,) and out.dtype == jnp.float64 and np.all(np.isfinite(out))
    _same_bits(out, _one_device(cost, gains))
    one = jf.sharding.particle_mesh(jax.devices()[:1])
    _same_bits(out, jf.evaluate(cost, gains, mesh=one))


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_the_same_bits_as_one_device_in_float32(float32):
    cost = _cost()  # float32 plant and scenario
    gains = jax.tree.map(lambda g: g.astype(np.float32), _batch(40, seed=1))
    out = jf.evaluate(cost, gains)
    assert out.dtype == jnp.float32
    _same_bits(out, _one_device(cost, gains))


def test_it_splits_the_batch_over_every_local_device(cost):
    out = jf.evaluate(cost, _batch(32 * jax.local_device_count()))
    assert len(out.sharding.device_set) == jax.local_device_count()


def test_a_second_call_neither_retraces_nor_rebuilds(cost):
    traces = []

    def counted(gains, plant, scenario):
        traces.append(1)
        return cost.cost(gains, plant, scenario)

    first = jf.evaluate(counted, _batch(24), cost.plant, cost.scenario)
    info = evaluate_module._evaluator.cache_info()
    second = jf.evaluate(counted, _batch(24, seed=3), cost.plant, cost.scenario)
    assert len(traces) == 1
    assert evaluate_module._evaluator.cache_info().hits == info.hits + 1
    assert not np.array_equal(np.asarray(first), np.asarray(second))


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_flat_positions_of_a_search_space(cost):
    space = search_space(CTRL)  # beta, k1, K
    gains = _batch(20)
    x = np.stack([np.asarray(getattr(gains, n)) for n in space.names], axis=1)
    full = CTRL.default_gains._replace(**{n: getattr(gains, n) for n in space.names})
    full = jax.tree.map(lambda g: jnp.broadcast_to(jnp.asarray(g), (20,)), full)
    _same_bits(jf.evaluate(cost, x, space=space), jf.evaluate(cost, full))


def test_nan_and_out_of_range_gains_cost_inf_without_touching_the_others(cost):
    gains = _batch(20)
    beta = np.asarray(gains.beta).copy()
    beta[3] = np.nan
    gamma = np.asarray(gains.gamma).copy()
    gamma[7] = 3.0  # NFTSM needs 1 < gamma < 2
    bad = gains._replace(beta=beta, gamma=gamma)
    out, ref = np.asarray(jf.evaluate(cost, bad)), np.asarray(jf.evaluate(cost, gains))
    assert np.isinf(out[3]) and np.isinf(out[7])
    keep = np.ones(20, bool)
    keep[[3, 7]] = False
    _same_bits(out[keep], ref[keep])


def test_bad_input_is_refused_in_one_line_naming_the_parameter(cost):
    gains = _batch(8)
    cases = [
        (ValueError, "gains", lambda: jf.evaluate(cost, gains._replace(k1=np.ones(4)))),
        (ValueError, "gains", lambda: jf.evaluate(cost, gains._replace(k1=15.0))),
        (TypeError, "gains", lambda: jf.evaluate(cost, gains._asdict())),
        (
            TypeError,
            "gains",
            lambda: jf.evaluate(cost, jf.controllers.get("ndo_pid").default_gains),
        ),
        (ValueError, "gains", lambda: jf.evaluate(cost, np.ones((8, 2)), space=search_space(CTRL))),
        (TypeError, "plant", lambda: jf.evaluate(cost.cost, gains)),
        (TypeError, "cost", lambda: jf.evaluate("ndo_nftsm", gains)),
        (TypeError, "space", lambda: jf.evaluate(cost, np.ones((8, 3)), space=("beta",))),
    ]
    for error, name, call in cases:
        with pytest.raises(error) as info:
            call()
        message = str(info.value)
        assert name in message and "\n" not in message, message
