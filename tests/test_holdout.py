"""Specifications of jaxfinger.optim.holdout: seed streams, disjointness, the noise floor, and
the robust default of `tune` (held-out report, float64 finalists, box faces)."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import jaxfinger as jf
from jaxfinger import refine, tuning
from jaxfinger.optim import holdout

T = 0.3  # s, as tests/test_tuning.py (compilations are reused)
NFTSM = jf.controllers.get("ndo_nftsm")


@pytest.fixture(scope="module")
def plant():
    return jf.plants.finger()


# --- seed streams --------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 7, 123, 2**32 - 1])
def test_training_validation_and_holdout_keys_never_overlap(plant, seed):
    scen = jf.scenarios.gaussian_noise(seed=seed)
    train = holdout.training_batch(plant, scen, 8)
    val = holdout.stream_batch(plant, scen, 8, "validation")
    held = holdout.stream_batch(plant, scen, 16, "holdout")
    keys = [holdout.noise_keys(b) for b in (train, val, held)]
    assert [len(k) for k in keys] == [8, 8, 16]  # all distinct within each set
    assert not (keys[0] & keys[1]) and not (keys[0] & keys[2]) and not (keys[1] & keys[2])
    holdout.check_disjoint(training=train, validation=val, holdout=held)  # does not raise
    # Seed 0 of the training set is the scenario itself: noise_seeds=1 is single-seed tuning.
    np.testing.assert_array_equal(np.asarray(train.scenario.key[0]), np.asarray(scen.key))


def test_overlapping_seed_sets_are_refused(plant):
    scen = jf.scenarios.gaussian_noise(seed=0)
    train = holdout.training_batch(plant, scen, 4)
    with pytest.raises(ValueError, match="training and holdout noise seeds overlap"):
        holdout.check_disjoint(training=train, holdout=holdout.training_batch(plant, scen, 2))


def test_holdout_of_a_robust_batch_keeps_common_random_numbers(plant):
    batch = tuning.robust_batch(plant, 2, (0.8, 1.2))  # seed fastest: [s0, s1, s0, s1]
    held = holdout.stream_batch(plant, batch, 4, "holdout")
    k = np.asarray(held.scenario.key)
    assert k.shape[0] == 4
    np.testing.assert_array_equal(k[0], k[2])  # the inertia variants still share a draw
    assert not np.array_equal(k[0], k[1])
    assert not holdout.noise_keys(held) & holdout.noise_keys(batch)
    np.testing.assert_array_equal(held.scenario.inertia_scale, batch.scenario.inertia_scale)


def test_training_batch_rules(plant):
    scen = jf.scenarios.gaussian_noise(seed=3)
    one = holdout.training_batch(plant, scen, 1)
    assert jf.sim.batch.batch_size(one) == 1
    # A deterministic scenario is one rollout whatever the seed count.
    assert jf.sim.batch.batch_size(holdout.training_batch(plant, jf.scenarios.nominal(), 8)) == 1
    with pytest.raises(ValueError, match="noise_seeds"):
        holdout.training_batch(plant, tuning.robust_batch(plant, 2, (1.0,)), 8)
    with pytest.raises(ValueError, match="noise_seeds"):
        holdout.training_batch(plant, scen, 0)


# --- the noise floor ---------------------------------------------------------------------------


def test_improvement_floor_is_twice_the_paired_standard_error():
    before = np.array([1.0, 2.0, 3.0, 4.0])
    after = before - np.array([0.1, 0.3, 0.2, 0.2])
    d = before - after
    expected = 2.0 * np.std(d, ddof=1) / 2.0
    assert holdout.improvement_floor(before, after) == pytest.approx(expected)
    # Not independent draws (a deterministic scenario): only float rounding remains.
    floor = holdout.improvement_floor(before, after, independent=False, dtype=np.float64)
    assert floor == pytest.approx(64 * np.finfo(np.float64).eps * np.mean(before))
    # CVaR: a paired bootstrap, positive and finite.
    assert 0 < holdout.improvement_floor(before, after, "cvar", 0.5) < 1
    assert holdout.standard_error([1.0]) != holdout.standard_error([1.0])  # NaN for B = 1
    # The best of n iterates, judged on the data that chose it: a Bonferroni-corrected z.
    assert holdout.multiple_z(1) == pytest.approx(2.0)
    assert holdout.multiple_z(31) == pytest.approx(3.18, abs=0.01)
    wide = holdout.improvement_floor(before, after, z=holdout.multiple_z(31))
    assert wide == pytest.approx(expected * holdout.multiple_z(31) / 2.0)


def _almost_flat(gains):
    """A cost whose whole variation (~5e-17, 28 ulps) lies below its rounding floor 1.4e-16."""
    return 0.01 * (1.0 + 1e-14 * (jnp.log10(gains.beta) - np.log10(0.05)) ** 2)


def test_a_change_below_the_noise_floor_is_not_an_improvement():
    space = tuning.search_space(NFTSM)
    gains0 = NFTSM.default_gains._replace(beta=0.01)
    sgd = optax.sgd(1e15)  # the gradient is ~1e-16: steps of about 0.1 in the logit space
    res = refine.refine(_almost_flat, gains0, space, optimizer=sgd, n_steps=5)
    assert not res.improved, res.message
    assert res.gains is gains0 and res.true_cost_after == res.true_cost_before
    assert res.noise_floor > 0
    # The same change with an explicit zero floor would have counted (so the test can fail).
    zero = refine.refine(_almost_flat, gains0, space, optimizer=sgd, n_steps=5, noise_floor=0)
    assert zero.improved and zero.true_cost_before - zero.true_cost_after < res.noise_floor


# --- faces of the box ----------------------------------------------------------------------------


def test_box_faces_are_detected_in_search_coordinates():
    bounds = {"kp": (1.0, 1e4), "kd": (0.1, 300.0), "K": (5.0, 500.0)}  # explicit, log10
    space = tuning.search_space("ndo_pid", bounds=bounds)
    faces = tuning.on_faces(space, np.array([9995.0, 10.0, 5.0]))
    assert faces == {"kp": "upper", "K": "lower"}
    assert tuning.on_faces(space, np.array([9000.0, 10.0, 6.0])) == {}


# --- tune: robust by default -------------------------------------------------------------------


@pytest.fixture(scope="module")
def robust_default(plant):
    kwargs = dict(key=jax.random.PRNGKey(2), n_particles=6, n_iterations=2, t_final=T)
    scen = jf.scenarios.gaussian_noise(seed=0)
    return tuning.tune(plant, NFTSM, scen, **kwargs), tuning.tune(plant, NFTSM, scen, **kwargs)


@pytest.mark.slow
def test_tune_is_robust_by_default_and_reports_held_out_costs(plant, robust_default):
    res, again = robust_default
    assert res.n_training == tuning.DEFAULT_NOISE_SEEDS
    assert res.n_holdout == tuning.DEFAULT_HOLDOUT_SEEDS
    assert np.asarray(res.per_scenario_cost).shape == (tuning.DEFAULT_NOISE_SEEDS,)
    # Held-out: an independent recomputation on the held-out stream, never the training keys.
    scen = jf.scenarios.gaussian_noise(seed=0)
    held = holdout.stream_batch(plant, scen, tuning.DEFAULT_HOLDOUT_SEEDS, "holdout")
    assert not holdout.noise_keys(held) & holdout.noise_keys(res.training.batch)
    problem = tuning.make_objective(plant, NFTSM, held, res.space, t_final=T)
    costs = problem.evaluate(res.gains)
    assert res.cost_holdout == pytest.approx(float(np.mean(costs)), rel=1e-10)
    assert res.cost_holdout_se == pytest.approx(np.std(costs, ddof=1) / 4.0, rel=1e-10)
    assert res.holdout["final"]["cost"] == res.cost_holdout and "table1" in res.holdout
    # Finalists: judged alone in float64 (here the working precision), the cheapest returned.
    labels = [c["label"] for c in res.finalists]
    assert labels[0] == "pso" and labels[-1] == "start" and res.selected in labels
    assert res.cost_x64 == min(c["cost_x64"] for c in res.finalists)
    assert res.cost_x64 == pytest.approx(res.cost.train, rel=1e-12)
    # Reproducible from its key.
    np.testing.assert_array_equal(
        tuning.from_gains(res.space, res.gains), tuning.from_gains(again.space, again.gains)
    )
    assert res.cost_holdout == again.cost_holdout


@pytest.mark.slow
def test_float64_alone_evaluation_under_float32(plant, float32):
    scen = jf.scenarios.gaussian_noise(seed=0)
    problem = tuning.make_objective(plant, NFTSM, scen, t_final=T)
    c32 = problem.evaluate(NFTSM.default_gains)
    c64 = problem.evaluate_x64(NFTSM.default_gains)
    assert c32.dtype == np.float32 and c64.dtype == np.float64
    assert jnp.zeros(()).dtype == jnp.float32  # the working precision is left as it was
    np.testing.assert_allclose(c64, c32, rtol=1e-3)  # same noise realisation, other rounding


# --- the command line ----------------------------------------------------------------------------


@pytest.mark.slow
def test_cli_summary_shows_training_and_held_out_costs(tmp_path, capsys):
    from jaxfinger import cli

    out = tmp_path / "run"
    argv = ["tune", "--controller", "ndo_nftsm", "--particles", "6", "--iterations", "2"]
    argv += ["--t-final", str(T), "--out", str(out), "--quiet", "--holdout-seeds", "4"]
    assert cli.main(argv) == 0
    stdout = capsys.readouterr().out
    assert "training cost (8 scenario(s))" in stdout and "float64 alone" in stdout
    assert "held-out cost (4 scenario(s), seeds never used in tuning)" in stdout
    summary = (out / "summary.md").read_text()
    assert "held-out cost ± SE" in summary and "Finalists" in summary
    import json

    prov = json.loads((out / "tune_provenance.json").read_text())
    res = prov["results"]
    assert res["cost_holdout"] == res["holdout"]["final"]["cost"] and res["cost_holdout_se"] > 0
    assert prov["results"]["selected"] in [c["label"] for c in res["finalists"]]


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--single-seed", "--noise-seeds", "4"], "--single-seed"),
        (["--holdout-seeds", "-1"], "--holdout-seeds"),
        (["--finalists", "-2"], "--finalists"),
        (["--gradient", "fd"], "--gradient"),
        (["--phi", "-0.1"], "--phi"),
    ],
)
def test_cli_bad_robust_options_are_one_line_and_exit_2(extra, needle, tmp_path, capsys):
    from jaxfinger import cli

    rc = cli.main(["tune", "--controller", "ndo_nftsm", *extra, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and needle in err and len(err.splitlines()) == 1, err


def test_boundary_layer_preset_is_the_table1_gains_with_phi():
    gains = tuning.boundary_layer_gains()
    assert float(gains.phi) == tuning.NFTSM_BOUNDARY_LAYER == 0.01
    assert gains._replace(phi=0.0) == NFTSM.default_gains  # the paper's law is the default
    with pytest.raises(ValueError, match="phi"):
        tuning.boundary_layer_gains("ndo_pid")


@pytest.mark.slow
def test_a_deterministic_scenario_is_one_rollout_in_every_set(plant):
    res = tuning.tune(
        plant,
        NFTSM,
        jf.scenarios.nominal(),
        key=jax.random.PRNGKey(0),
        n_particles=4,
        n_iterations=2,
        t_final=T,
    )
    assert res.n_training == 1 and res.n_holdout == 1
    assert res.cost_holdout == pytest.approx(res.cost.train, rel=1e-12)  # no noise: same rollout
