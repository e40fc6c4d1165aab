"""Specifications of jaxfinger.refine (float64): reparametrisation, gradients, guarantees."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import jaxfinger as jf
from jaxfinger import refine, tuning

T = 0.5  # s: short horizons keep the suite fast
NFTSM = jf.controllers.get("ndo_nftsm")
SPACE = tuning.search_space(NFTSM)


@pytest.fixture(scope="module")
def plant():
    return jf.plants.finger()


@pytest.fixture(scope="module")
def scen():
    return jf.scenarios.gaussian_noise(seed=3)


@pytest.fixture(scope="module")
def cost(plant, scen):
    return jf.make_cost(plant, NFTSM, scen, t_final=T)


# A smooth toy cost over NFTSM gains with its minimum inside the box at known gains. It tests
# the optimiser plumbing without the compile time of a rollout.
TOY_OPT = {"beta": 0.05, "k1": 7.0, "K": 120.0}


def toy_cost(gains):
    return (
        sum((jnp.log10(getattr(gains, n)) - np.log10(v)) ** 2 for n, v in TOY_OPT.items())
        + 0.1 * gains.phi**2
    )


# --- reparametrisation --------------------------------------------------------------------------


def test_reparametrisation_round_trips_inside_the_box():
    x = jnp.asarray([0.02, 3.0, 200.0])
    y = refine.to_unconstrained(SPACE, x)
    np.testing.assert_allclose(refine.from_unconstrained(SPACE, y), x, rtol=1e-12)


@pytest.mark.parametrize("y", [-60.0, -5.0, 0.0, 5.0, 60.0])
def test_every_unconstrained_point_maps_inside_the_box(y):
    x = np.asarray(refine.from_unconstrained(SPACE, jnp.full((3,), y)))
    assert np.all(x >= np.asarray(SPACE.lower)) and np.all(x <= np.asarray(SPACE.upper))
    assert np.all(np.isfinite(x))


def test_log_coordinates_are_geometric_in_the_reparametrisation():
    # y = 0 is the box centre in log10 space: the geometric mean of the bounds.
    x = np.asarray(refine.from_unconstrained(SPACE, jnp.zeros(3)))
    np.testing.assert_allclose(x, np.sqrt(np.asarray(SPACE.lower) * np.asarray(SPACE.upper)))
    lin = tuning.search_space(NFTSM, bounds={"k1": (1.0, 101.0)}, log={"k1": False})
    assert float(refine.from_unconstrained(lin, jnp.zeros(3))[1]) == pytest.approx(51.0)


# --- gradients through the rollout ----------------------------------------------------------


@pytest.mark.slow
def test_gradient_through_rollout_matches_central_differences(cost):
    """Finite and equal to central differences in the unconstrained space, also at phi = 0."""
    fy = jax.jit(lambda y, base: refine.reparametrize(cost, SPACE, base)(y))
    grad = jax.jit(jax.grad(fy))
    for phi, h in ((0.02, 1e-5), (0.0, 1e-6)):  # smooth boundary layer; exact sign reaching term
        base = NFTSM.gains(phi=phi)
        y0 = refine.to_unconstrained(SPACE, tuning.from_gains(SPACE, base))
        g = np.asarray(grad(y0, base))
        assert np.all(np.isfinite(g))
        fd = np.array([(fy(y0 + h * e, base) - fy(y0 - h * e, base)) / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(g, fd, rtol=1e-4, err_msg=f"phi={phi}")
        assert np.all(np.abs(g) > 0)  # every tuned gain matters to the cost


@pytest.mark.slow
def test_checkpointed_scan_bounds_reverse_mode_memory():
    """`jax.checkpoint` on the scan body shrinks the backward pass's temporary memory."""
    plant, ctrl = jf.plants.liu(), jf.controllers.get("ndo_erlsmc")  # quick to compile
    gains = jax.tree.map(lambda v: jnp.asarray(v, float), ctrl.default_gains)
    temp = {}
    for flag in (True, False):
        c = jf.make_cost(plant, ctrl, jf.scenarios.gaussian_noise(), t_final=0.2, checkpoint=flag)
        analysis = jax.jit(jax.grad(c)).lower(gains).compile().memory_analysis()
        if analysis is None:
            pytest.skip("this backend gives no memory analysis")
        temp[flag] = analysis.temp_size_in_bytes
    assert temp[True] < 0.6 * temp[False], temp


# --- the refinement guarantees ----------------------------------------------------------------


@pytest.mark.slow
def test_refine_lowers_true_cost_and_reports_true_costs(plant, scen, cost):
    """From Table 1 the true cost drops; reported costs equal independent recomputations."""
    gains0 = NFTSM.default_gains
    res = refine.refine(cost, gains0, SPACE, n_steps=8)
    assert res.true_cost_after <= res.true_cost_before
    assert res.improved, res.message
    assert res.true_cost_after < res.true_cost_before
    independent = jf.make_cost(plant, NFTSM, scen, t_final=T)  # a fresh closure, own compile
    np.testing.assert_allclose(res.true_cost_before, float(independent(gains0)), rtol=1e-10)
    np.testing.assert_allclose(res.true_cost_after, float(independent(res.gains)), rtol=1e-10)
    # The history's true costs are the costs of the iterates (no smoothing: equal to `cost`).
    np.testing.assert_array_equal(res.history.cost, res.history.true_cost)
    assert res.history.true_cost[0] == pytest.approx(res.true_cost_before, rel=1e-6)
    assert np.all(np.isfinite(res.history.grad_norm))
    assert res.n_steps_run == 8
    tuned = tuning.from_gains(SPACE, res.gains)
    assert np.all(tuned >= np.asarray(SPACE.lower)) and np.all(tuned <= np.asarray(SPACE.upper))
    # Untuned gains are untouched.
    for name in ("gamma", "p", "k2", "phi"):
        assert float(getattr(res.gains, name)) == float(getattr(gains0, name))


def test_refine_never_returns_worse_than_its_start():
    """A wildly large step only makes things worse: the start comes back, bit for bit."""
    gains0 = NFTSM.default_gains  # every corner of the box is worse than this start
    res = refine.refine(toy_cost, gains0, SPACE, optimizer=optax.sgd(1e3), n_steps=5)
    assert not res.improved
    assert res.best_step == -1
    assert res.gains is gains0
    assert res.true_cost_after == res.true_cost_before
    assert np.all(res.history.true_cost[1:] > res.true_cost_before)
    assert "returned the start unchanged" in res.message


def test_refine_converges_on_a_smooth_cost_with_any_optax_optimizer():
    gains0 = NFTSM.default_gains
    for opt, steps in ((optax.adam(0.05), 200), (optax.sgd(0.5), 200)):
        res = refine.refine(toy_cost, gains0, SPACE, optimizer=opt, n_steps=steps)
        for name, value in TOY_OPT.items():
            assert float(getattr(res.gains, name)) == pytest.approx(value, rel=2e-2), (opt, name)
        assert res.true_cost_after < 1e-4 * res.true_cost_before


def test_refine_compiles_one_step_and_never_retraces():
    calls = []

    def counted(gains):
        calls.append(1)  # runs only while tracing
        return toy_cost(gains)

    gains0 = NFTSM.default_gains
    refine.refine(counted, gains0, SPACE, n_steps=3)
    traced = len(calls)
    assert traced <= 2  # the value_and_grad step, and the true-cost evaluation
    refine.refine(counted, NFTSM.gains(k1=40.0), SPACE, n_steps=9)
    assert len(calls) == traced  # other start, more steps: same compiled programs


def test_non_finite_cost_stops_and_keeps_the_start():
    def exploding(gains):
        return jnp.where(gains.k1 > 15.0 + 1e-9, jnp.inf, toy_cost(gains))

    gains0 = NFTSM.default_gains  # k1 = 15: the first step towards larger k1 hits inf
    res = refine.refine(
        exploding, gains0, SPACE, optimizer=optax.sgd(-1.0), n_steps=10
    )  # ascent: moves k1 up
    assert res.true_cost_after <= res.true_cost_before
    assert res.n_steps_run < 10
    assert "non-finite" in res.message


# --- smoothing ----------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["linear", "geometric"])
def test_smoothing_schedule_anneals_to_the_true_value(kind):
    sm = refine.Smoothing(gain="phi", start=0.05, fraction=0.5, kind=kind)
    values = [refine.smoothing_value(sm, 0.0, k, 20) for k in range(20)]
    assert values[0] == pytest.approx(0.05)
    assert all(a >= b for a, b in zip(values, values[1:], strict=False))  # monotone
    assert values[9] > 0.0 and all(v == 0.0 for v in values[10:])  # true value after 50 %


def test_smoothed_refinement_reports_the_true_cost():
    sm = refine.Smoothing(gain="phi", start=0.02, fraction=0.5, kind="linear")
    gains0 = NFTSM.default_gains  # phi = 0 is the true value; toy_cost depends on phi
    res = refine.refine(toy_cost, gains0, SPACE, n_steps=6, smoothing=sm)
    expected = [refine.smoothing_value(sm, 0.0, k, 6) for k in range(6)]
    np.testing.assert_allclose(res.history.smoothing, expected)
    # While smoothing, the optimised and the true cost differ; once annealed they coincide.
    assert np.all(res.history.cost[:3] > res.history.true_cost[:3])
    np.testing.assert_allclose(res.history.cost[3:], res.history.true_cost[3:], rtol=1e-12)
    assert float(res.gains.phi) == 0.0  # the returned gains carry the true phi
    assert res.true_cost_after <= res.true_cost_before
    np.testing.assert_allclose(res.true_cost_after, float(toy_cost(res.gains)), rtol=1e-12)


# --- checkpoint / resume ------------------------------------------------------------------------


def test_resume_after_interrupt_equals_uninterrupted(tmp_path):
    gains0 = NFTSM.default_gains
    full = refine.refine(toy_cost, gains0, SPACE, n_steps=12)
    path = os.fspath(tmp_path / "refine.npz")

    def interrupt_at_5(k, info):
        if k == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        refine.refine(
            toy_cost, gains0, SPACE, n_steps=12, checkpoint_path=path, callback=interrupt_at_5
        )
    resumed = refine.refine(
        toy_cost, gains0, SPACE, n_steps=12, checkpoint_path=path, checkpoint_every=4, resume=True
    )
    np.testing.assert_array_equal(resumed.x, full.x)
    np.testing.assert_array_equal(resumed.y, full.y)
    assert resumed.true_cost_after == full.true_cost_after
    assert resumed.best_step == full.best_step
    for a, b in zip(resumed.history, full.history, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="does not match"):
        refine.refine(toy_cost, gains0, SPACE, n_steps=13, checkpoint_path=path, resume=True)


# --- bad input ----------------------------------------------------------------------------------


def test_bad_inputs_raise_value_errors_naming_the_parameter():
    g = NFTSM.default_gains
    with pytest.raises(ValueError, match="n_steps"):
        refine.refine(toy_cost, g, SPACE, n_steps=0)
    with pytest.raises(ValueError, match="k1"):
        refine.refine(toy_cost, NFTSM.gains(k1=1e4), SPACE, n_steps=2)  # box: k1 in [1, 1e3]
    with pytest.raises(ValueError, match="also tuned"):
        refine.refine(toy_cost, g, SPACE, n_steps=2, smoothing=refine.Smoothing(gain="beta"))
    with pytest.raises(ValueError, match="not a gain"):
        refine.refine(toy_cost, g, SPACE, n_steps=2, smoothing=refine.Smoothing(gain="zeta"))
    with pytest.raises(ValueError, match="resume"):
        refine.refine(toy_cost, g, SPACE, n_steps=2, resume=True)


# --- L-BFGS with a line search ------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("param", ["logit", "box"])
def test_lbfgs_converges_to_the_minimum_of_a_log_space_quadratic(param):
    """toy_cost is a quadratic in log10 gains with its minimum inside the box: L-BFGS finds it
    in a few steps (Adam needs about 200 at its best rate)."""
    gains0 = NFTSM.gains(beta=0.5, k1=2.0, K=400.0)
    res = refine.refine(
        toy_cost, gains0, SPACE, optimizer="lbfgs", n_steps=15, parametrization=param
    )
    assert res.optimizer == "lbfgs" and res.improved
    for name, value in TOY_OPT.items():
        assert float(getattr(res.gains, name)) == pytest.approx(value, rel=1e-6), (param, name)
    assert res.true_cost_after < 1e-12 * res.true_cost_before


@pytest.mark.slow
def test_lbfgs_box_projection_stops_on_the_face_the_minimum_lies_beyond():
    """Minimum of k1 a decade beyond the box's upper face: projected L-BFGS ends on the face,
    the other gains at their interior optimum."""
    upper = SPACE.upper[SPACE.names.index("k1")]

    def beyond(gains):
        return toy_cost(gains._replace(k1=gains.k1 * TOY_OPT["k1"] / (10 * upper)))

    res = refine.refine(
        beyond, NFTSM.default_gains, SPACE, optimizer="lbfgs", n_steps=20, parametrization="box"
    )
    assert float(res.gains.k1) == pytest.approx(upper, rel=1e-9)
    assert float(res.gains.beta) == pytest.approx(TOY_OPT["beta"], rel=1e-4)
    assert float(res.gains.K) == pytest.approx(TOY_OPT["K"], rel=1e-4)


@pytest.mark.slow
def test_lbfgs_line_search_differentiates_in_forward_mode():
    """The line search's `jax.value_and_grad` of the loss runs the custom VJP (forward-mode
    values), which equals reverse mode."""
    base = tuning.as_float_gains(NFTSM.default_gains)
    loss = lambda y, s, b, d: toy_cost(tuning.to_gains(SPACE, refine.from_box(SPACE, y), b))  # noqa: E731
    fn = refine._forward_fn(loss, None, base, ())
    y = jnp.asarray([0.3, 0.6, 0.2])
    np.testing.assert_allclose(
        jax.grad(fn)(y), jax.grad(lambda yy: loss(yy, None, base, ()))(y), rtol=1e-12
    )


@pytest.mark.slow
def test_lbfgs_never_returns_worse_than_its_start_on_a_rollout(plant, scen):
    """Real rollout (0.3 s), the sign-reaching NFTSM (phi = 0, rough): whatever L-BFGS does, the
    returned true cost is the start's or lower, and equals an independent evaluation."""
    cost = jf.make_cost(plant, NFTSM, scen, t_final=0.3)
    gains0 = NFTSM.default_gains
    res = refine.refine(
        cost,
        gains0,
        SPACE,
        optimizer="lbfgs",
        n_steps=4,
        gradient="autodiff",
        parametrization="box",
    )
    assert res.optimizer == "lbfgs"
    assert res.true_cost_after <= res.true_cost_before
    np.testing.assert_allclose(res.true_cost_after, float(cost(res.gains)), rtol=1e-10)


@pytest.mark.slow
def test_lbfgs_resume_after_interrupt_equals_uninterrupted(tmp_path):
    gains0 = NFTSM.gains(beta=0.5, k1=2.0, K=400.0)
    kw = dict(optimizer="lbfgs", n_steps=8, parametrization="box")
    full = refine.refine(toy_cost, gains0, SPACE, **kw)
    path = os.fspath(tmp_path / "lbfgs.npz")

    def interrupt_at_3(k, info):
        if k == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        refine.refine(toy_cost, gains0, SPACE, checkpoint_path=path, callback=interrupt_at_3, **kw)
    resumed = refine.refine(toy_cost, gains0, SPACE, checkpoint_path=path, resume=True, **kw)
    np.testing.assert_array_equal(resumed.y, full.y)
    assert resumed.true_cost_after == full.true_cost_after
    for a, b in zip(resumed.history, full.history, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="optimizer"):  # an Adam run cannot resume it
        refine.refine(
            toy_cost,
            gains0,
            SPACE,
            n_steps=8,
            checkpoint_path=path,
            resume=True,
            parametrization="box",
        )


def test_bad_optimizer_names_raise_value_errors():
    g = NFTSM.default_gains
    with pytest.raises(ValueError, match="optimizer must be one of"):
        refine.refine(toy_cost, g, SPACE, optimizer="bfgs", n_steps=2)
    with pytest.raises(ValueError, match="smoothed"):
        refine.refine(toy_cost, g, SPACE, optimizer="lbfgs", gradient="smoothed", n_steps=2)
    with pytest.raises(ValueError, match="learning_rate"):
        refine.refine(toy_cost, g, SPACE, optimizer=optax.sgd(0.1), learning_rate=0.1, n_steps=2)
    with pytest.raises(ValueError, match="optimizer must be one of"):  # before any PSO work
        tuning.tune(
            "finger",
            NFTSM,
            jf.scenarios.gaussian_noise(seed=0),
            key=jax.random.PRNGKey(0),
            optimizer="newton",
            refine_steps=1,
        )
