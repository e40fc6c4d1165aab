"""Specifications of jaxfinger.tuning and the `jaxfinger tune` command (float64)."""

import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import cli, provenance, tuning
from jaxfinger.paper import pso as paper_pso

T = 0.3  # s: every rollout here is short; the same T everywhere lets compilations be reused
NFTSM = jf.controllers.get("ndo_nftsm")
PARTICLES, ITERATIONS = 6, 3


@pytest.fixture(scope="module")
def plant():
    return jf.plants.finger()


@pytest.fixture(scope="module")
def scen():
    return jf.scenarios.gaussian_noise(seed=0)


@pytest.fixture(scope="module")
def batch(plant):
    return tuning.robust_batch(plant, 2, (0.8, 1.2))


# --- search spaces ------------------------------------------------------------------------------


def test_default_search_spaces_are_the_declared_ones():
    space = tuning.search_space(NFTSM)
    assert space.names == ("beta", "k1", "K")  # the paper's tuned gains (Sec. 4)
    assert space.log == (True, True, True)
    for name, lo, hi in zip(space.names, space.lower, space.upper, strict=True):
        assert (lo, hi) == (NFTSM.search_space[name].lower, NFTSM.search_space[name].upper)
    for name in jf.controllers.PAPER_CONTROLLERS:
        ctrl = jf.controllers.get(name)
        assert tuning.search_space(name).names == tuple(ctrl.search_space)
        assert tuning.search_space(name).dim == 3  # same budget dimension for all four


def test_search_space_overrides_and_additions():
    space = tuning.search_space(
        NFTSM, bounds={"k1": (2.0, 50.0), "k2": (10.0, 1000.0)}, log={"k2": False}
    )
    assert space.names == ("beta", "k1", "K", "k2")
    assert space.lower[1:] == (2.0, 5.0, 10.0) and space.upper[3] == 1000.0
    assert space.log == (True, True, True, False)
    only = tuning.search_space(NFTSM, names=["K"])
    assert only.names == ("K",) and only.dim == 1


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"names": ["beta", "zeta"]}, "zeta"),  # unknown gain
        ({"bounds": {"k1": (10.0, 10.0)}}, "k1"),  # lower >= upper
        ({"bounds": {"k1": (20.0, 10.0)}}, "k1"),
        ({"bounds": {"beta": (0.0, 1.0)}}, "beta"),  # log-scaled bound <= 0
        ({"bounds": {"K": (-1.0, 10.0)}, "log": {"K": False}}, "K"),  # outside K > 0
        ({"names": ["beta", "gamma"], "bounds": {"gamma": (1.2, 2.5)}}, "gamma"),  # (1, 2)
        ({"names": ["beta", "k2"]}, "k2"),  # no declared range
        ({"names": ["beta"], "bounds": {"k1": (1.0, 2.0)}}, "k1"),  # override not tuned
        ({"bounds": {"k1": (1.0, float("inf"))}}, "k1"),
    ],
)
def test_bad_search_spaces_raise_value_errors_naming_the_gain(kwargs, name):
    with pytest.raises(ValueError, match=name):
        tuning.search_space(NFTSM, **kwargs)


def test_to_gains_and_from_gains_round_trip():
    space = tuning.search_space(NFTSM)
    x = jnp.asarray([0.02, 30.0, 80.0])
    gains = tuning.to_gains(space, x, NFTSM.default_gains)
    assert isinstance(gains, type(NFTSM.default_gains))
    assert (float(gains.beta), float(gains.k1), float(gains.K)) == (0.02, 30.0, 80.0)
    assert gains.k2 == NFTSM.default_gains.k2 and gains.phi == NFTSM.default_gains.phi
    np.testing.assert_array_equal(tuning.from_gains(space, gains), x)
    with pytest.raises(ValueError, match="shape"):
        tuning.to_gains(space, jnp.ones(2), NFTSM.default_gains)


# --- aggregation --------------------------------------------------------------------------------


@pytest.mark.slow
def test_aggregates_match_hand_computation():
    c = np.array([3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0])
    agg = tuning.aggregate_costs
    assert float(agg(c, "mean")) == pytest.approx(c.mean())
    assert float(agg(c, "worst")) == 9.0
    assert float(agg(c, "cvar", 0.25)) == pytest.approx((9 + 6) / 2)  # the worst 2 of 8
    # alpha B = 2.4: the worst 2 with weight 1/2.4, the third worst (5) with 0.4/2.4.
    assert float(agg(c, "cvar", 0.3)) == pytest.approx((9 + 6 + 0.4 * 5) / 2.4)
    assert float(agg(c, "cvar", 1.0)) == pytest.approx(c.mean())
    assert float(agg(c, "cvar", 0.01)) == 9.0
    batched = agg(np.stack([c, c[::-1] * 2]), "cvar", 0.25)
    np.testing.assert_allclose(batched, [7.5, 15.0])
    assert float(agg(np.array([1.0, np.nan]), "mean")) == np.inf  # a NaN rollout never wins
    with pytest.raises(ValueError, match="alpha"):
        agg(c, "cvar", 0.0)
    with pytest.raises(ValueError, match="aggregate"):
        agg(c, "median")


def test_robust_batch_is_the_full_product_with_common_seeds(plant):
    b = tuning.robust_batch(
        plant, 2, (0.8, 1.0, 1.2), tendon_stiffness=(0.5, 1.0), disturbances=("noise", "step")
    )
    assert jf.sim.batch.batch_size(b) == 3 * 2 * 2 * 2
    s = b.scenario
    np.testing.assert_allclose(s.inertia_scale, np.repeat([0.8, 1.0, 1.2], 8))
    ks = np.asarray(b.plant.tendon_stiffness)[:, 0] / float(plant.tendon_stiffness[0])
    np.testing.assert_allclose(ks, np.tile(np.repeat([0.5, 1.0], 4), 3))
    step = np.asarray(s.disturbance.constant)
    np.testing.assert_allclose(step, np.tile(np.repeat([0.0, -0.1], 2), 6))
    keys = np.asarray(s.key)
    # Seed varies fastest, and every variant reuses the same two keys (common random numbers).
    np.testing.assert_array_equal(keys[0::2], np.broadcast_to(keys[0], keys[0::2].shape))
    np.testing.assert_array_equal(keys[1::2], np.broadcast_to(keys[1], keys[1::2].shape))
    assert not np.array_equal(keys[0], keys[1])
    assert len(tuning.describe_batch(plant, b)) == 24
    with pytest.raises(ValueError, match="disturbance"):
        tuning.robust_batch(plant, 1, disturbances=("wind",))
    with pytest.raises(ValueError, match="inertia"):
        tuning.robust_batch(plant, 1, inertia=(0.0,))


@pytest.mark.slow
def test_robust_objective_aggregates_the_per_scenario_costs(plant, batch):
    space = tuning.search_space(NFTSM)
    problem = tuning.make_objective(
        plant, NFTSM, batch, space, aggregate="cvar", alpha=0.5, t_final=T
    )
    f, data = problem.fitness, problem.data
    x = tuning.from_gains(space, NFTSM.default_gains)
    per = np.asarray(jax.jit(f.per_scenario)(NFTSM.default_gains, data.batch))
    assert per.shape == (4,) and np.all(np.isfinite(per))
    assert np.ptp(per) > 1e-3 * per.mean()  # the scenarios really differ
    worst_two = np.sort(per)[-2:]
    np.testing.assert_allclose(float(jax.jit(f)(x, data)), worst_two.mean(), rtol=1e-12)
    np.testing.assert_allclose(problem.evaluate(NFTSM.default_gains), per, rtol=1e-12)
    np.testing.assert_allclose(float(tuning.aggregate_costs(per, "mean")), per.mean())
    assert float(tuning.aggregate_costs(per, "worst")) == per.max()


@pytest.mark.slow
def test_particles_x_scenarios_vmap_equals_loops(plant, batch):
    space = tuning.search_space(NFTSM)
    problem = tuning.make_objective(plant, NFTSM, batch, space, t_final=T)
    f, data = problem.fitness, problem.data
    xs = jnp.asarray([[0.01, 15.0, 40.205], [0.003, 5.0, 200.0], [0.1, 60.0, 8.0]])

    def per_scenario(x, data):
        return f.per_scenario(tuning.to_gains(space, x, data.base_gains), data.batch)

    per = jax.jit(jax.vmap(per_scenario, in_axes=(0, None)))(xs, data)
    assert per.shape == (3, 4)
    swarm = np.asarray(jax.jit(jax.vmap(f, in_axes=(0, None)))(xs, data))
    loop = np.zeros((3, 4))
    for i in range(3):
        gains = tuning.to_gains(space, xs[i], NFTSM.default_gains)
        for b in range(4):
            true_plant = jax.tree.map(lambda v, b=b: v[b], batch.plant)
            sc = jax.tree.map(lambda v, b=b: v[b], batch.scenario)
            traj = jf.simulate(true_plant, NFTSM, gains, sc, t_final=T, substeps=f.config.substeps)
            loop[i, b] = float(jf.metrics.paper_cost(traj))
    np.testing.assert_allclose(np.asarray(per), loop, rtol=1e-9)
    np.testing.assert_allclose(swarm, loop.mean(axis=1), rtol=1e-9)


@pytest.mark.slow
def test_one_compiled_fitness_serves_every_data_of_the_same_shapes(plant, scen):
    """The fitness is static and compared by value; plant and scenarios are data."""
    a = tuning.make_objective(plant, NFTSM, scen, t_final=T)
    b = tuning.make_objective(plant, NFTSM, jf.scenarios.gaussian_noise(seed=1), t_final=T)
    c = tuning.make_objective(plant, NFTSM, scen, t_final=T, objective="mse")
    assert a.fitness == b.fitness and hash(a.fitness) == hash(b.fitness)
    assert a.fitness != c.fitness
    traces = []

    def fitness_cost(x, data):
        traces.append(1)  # runs only while tracing
        return a.fitness(x, data)

    fn = jax.jit(jax.vmap(fitness_cost, in_axes=(0, None)))
    xs = jnp.asarray([[0.01, 15.0, 40.205], [0.003, 5.0, 200.0]])
    costs_a, costs_b = np.asarray(fn(xs, a.data)), np.asarray(fn(xs, b.data))
    assert len(traces) == 1  # another noise seed: data, not a new program
    assert np.all(costs_a != costs_b)  # ...and it really is other data


# --- tune ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tuned(plant, scen):
    return tuning.tune(
        plant,
        NFTSM,
        scen,
        key=jax.random.PRNGKey(0),
        n_particles=PARTICLES,
        n_iterations=ITERATIONS,
        refine_steps=3,
        t_final=T,
        # Single-seed tuning, chosen on the training cost (the robust default is tested below).
        noise_seeds=1,
        validation_seeds=0,
    )


@pytest.mark.slow
def test_tune_beats_the_table1_gains_and_reports_true_costs(plant, scen, tuned):
    res = tuned
    assert res.cost_pso < res.cost_default_gains
    assert res.cost.train <= res.cost_pso  # refinement never makes it worse
    independent = jf.make_cost(plant, NFTSM, scen, t_final=T)
    np.testing.assert_allclose(res.cost_default_gains, float(independent(NFTSM.default_gains)))
    np.testing.assert_allclose(res.cost.train, float(independent(res.gains)), rtol=1e-10)
    pso_gains = tuning.to_gains(res.space, res.pso_result.best_position, NFTSM.default_gains)
    np.testing.assert_allclose(res.cost_pso, float(independent(pso_gains)), rtol=1e-10)
    np.testing.assert_allclose(res.refine_result.true_cost_before, res.cost_pso, rtol=1e-10)
    best = np.asarray(res.pso_result.history.best_fitness)
    assert np.all(np.diff(best) <= 0)  # the global best never gets worse
    x = tuning.from_gains(res.space, res.gains)
    assert np.all(x >= np.asarray(res.space.lower)) and np.all(x <= np.asarray(res.space.upper))
    np.testing.assert_allclose(res.per_scenario_cost, [res.cost.train], rtol=1e-10)
    json.dumps(provenance.to_jsonable(res.settings))  # provenance is JSON-ready


@pytest.mark.slow
def test_resume_equals_uninterrupted(plant, scen, tuned, tmp_path):
    """Interrupted in PSO, then in refinement, then resumed: the uninterrupted result, exactly."""
    kwargs = dict(
        key=jax.random.PRNGKey(0),
        n_particles=PARTICLES,
        n_iterations=ITERATIONS,
        refine_steps=3,
        t_final=T,
        checkpoint_dir=tmp_path,
        checkpoint_every=1,
        noise_seeds=1,
        validation_seeds=0,
    )

    def interrupt_at(stage, count):
        def callback(s, k):
            if (s, k) == (stage, count):
                raise KeyboardInterrupt

        return callback

    with pytest.raises(KeyboardInterrupt):
        tuning.tune(plant, NFTSM, scen, callback=interrupt_at("pso", 2), **kwargs)
    assert (tmp_path / "pso.npz").exists() and not (tmp_path / "refine.npz").exists()
    with pytest.raises(KeyboardInterrupt):
        tuning.tune(plant, NFTSM, scen, resume=True, callback=interrupt_at("refine", 2), **kwargs)
    assert (tmp_path / "refine.npz").exists()
    res = tuning.tune(plant, NFTSM, scen, resume=True, **kwargs)
    leaves = jax.tree.leaves(res.pso_result.history), jax.tree.leaves(tuned.pso_result.history)
    for a, b in zip(*leaves, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(res.pso_result.best_position, tuned.pso_result.best_position)
    np.testing.assert_array_equal(res.refine_result.x, tuned.refine_result.x)
    for a, b in zip(res.refine_result.history, tuned.refine_result.history, strict=True):
        np.testing.assert_array_equal(a, b)
    assert res.cost.train == tuned.cost.train


def test_tune_rejects_bad_arguments(plant, scen):
    with pytest.raises(ValueError, match="refine_steps"):
        tuning.tune(plant, NFTSM, scen, key=jax.random.PRNGKey(0), refine_steps=-1, t_final=T)
    with pytest.raises(ValueError, match="checkpoint_dir"):
        tuning.tune(plant, NFTSM, scen, key=jax.random.PRNGKey(0), resume=True, t_final=T)
    with pytest.raises(ValueError, match="aggregate"):
        tuning.make_objective(plant, NFTSM, scen, aggregate="median", t_final=T)
    with pytest.raises(ValueError, match="scenarios"):
        tuning.make_objective(plant, NFTSM, "gaussian_noise", t_final=T)


SHARDED_SCRIPT = textwrap.dedent(
    """
    import json, jax
    jax.config.update("jax_enable_x64", True)
    import jaxfinger as jf
    from jaxfinger import tuning
    plant, scen = jf.plants.finger(), jf.scenarios.gaussian_noise(seed=0)
    batch = tuning.robust_batch(plant, 1, (0.9, 1.1))
    out = {"n_devices": len(jax.devices())}
    for sharded in (False, True):
        res = tuning.tune(plant, "ndo_nftsm", batch, key=jax.random.PRNGKey(1), n_particles=6,
                          n_iterations=3, t_final=0.2, sharded=sharded)
        out[str(sharded)] = {
            "best": res.pso_result.best_position.tolist(),
            "history": res.pso_result.history.best_fitness.tolist(),
            "positions": res.pso_result.history.positions.tolist(),
            "cost": res.cost.train,
        }
    print("RESULT" + json.dumps(out))
    """
)


@pytest.mark.slow
def test_sharded_tune_equals_unsharded_on_four_cpu_devices():
    env = dict(os.environ)
    env["XLA_FLAGS"] = env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    env["JAX_PLATFORMS"] = "cpu"
    proc = subprocess.run(
        [sys.executable, "-c", SHARDED_SCRIPT], env=env, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(s for s in proc.stdout.splitlines() if s.startswith("RESULT"))
    out = json.loads(line[len("RESULT") :])
    assert out["n_devices"] == 4
    plain, sharded = out["False"], out["True"]
    # 6 particles are padded to 8 over 4 devices; every particle's rollout is the same program.
    np.testing.assert_allclose(sharded["positions"], plain["positions"], rtol=1e-12)
    np.testing.assert_allclose(sharded["history"], plain["history"], rtol=1e-12)
    np.testing.assert_allclose(sharded["best"], plain["best"], rtol=1e-12)
    assert sharded["cost"] == pytest.approx(plain["cost"], rel=1e-12)


# --- the command line ---------------------------------------------------------------------------


@pytest.mark.slow
def test_cli_writes_loadable_gains_and_provenance(plant, scen, tmp_path):
    out = tmp_path / "run"
    argv = ["tune", "--controller", "ndo_nftsm", "--particles", str(PARTICLES)]
    argv += ["--iterations", "2", "--refine-steps", "2", "--t-final", str(T), "--out", str(out)]
    argv += ["--single-seed"]  # the cost is replayed on the one scenario of --seed below
    assert cli.main([*argv, "--quiet"]) == 0
    expected = {
        "best_gains.json",
        "tune_provenance.json",
        "history.csv",
        "history.npz",
        "refine_history.csv",
        "fig05_pso_fitness.png",
        "fig06_pso_parameters.png",
        "refinement.png",
        "summary.md",
    }
    assert expected <= set(os.listdir(out))
    for name in expected:
        assert (out / name).stat().st_size > 0
    raw = json.loads((out / "best_gains.json").read_text())
    assert set(raw) == set(NFTSM.default_gains._fields)  # flat: every gain, a plain number
    assert all(isinstance(v, float) for v in raw.values())
    gains = jf.controllers.gains_from_dict(NFTSM, raw)
    prov = json.loads((out / "tune_provenance.json").read_text())
    assert prov["results"]["best_gains"] == raw
    assert "environment" in prov and prov["seeds"]["pso_key"] == [0, 0]
    cost = jf.make_cost(plant, NFTSM, scen, t_final=T)
    np.testing.assert_allclose(float(cost(gains)), prov["results"]["cost"], rtol=1e-9)
    rows = (out / "history.csv").read_text().strip().splitlines()
    assert rows[0].startswith("iteration,best_fitness,mean_fitness,best_beta")
    assert len(rows) == 1 + 2
    # the round trip through `jaxfinger simulate --gains FILE`

    npz = tmp_path / "sim.npz"
    rc = cli.main(
        ["simulate", "--controller", "ndo_nftsm", "--gains", str(out / "best_gains.json")]
        + ["--t-final", str(T), "--out", str(npz)]
    )
    assert rc == 0
    with np.load(npz) as data:
        sim_prov = json.loads(str(data["provenance"]))
        e = data["q_ref"] - data["q"]
        replayed = 0.999 * np.sum(np.abs(e)) * 1e-3 + 0.001 * np.sum(np.abs(data["tau"])) * 1e-3
    assert sim_prov["parameters"]["gains"] == raw
    np.testing.assert_allclose(replayed, prov["results"]["cost"], rtol=1e-9)


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--controller", "pid9"], "pid9"),
        (["--controller", "ndo_pid", "--particles", "0"], "--particles"),
        (["--controller", "ndo_pid", "--t-final", "-1"], "--t-final"),
        (["--controller", "ndo_pid", "--plant", "hand"], "hand"),
        (["--controller", "ndo_pid", "--scenario", "nominal", "--robust"], "--robust"),
        (["--controller", "ndo_pid", "--aggregate", "median"], "median"),
        (["--controller", "ndo_pid", "--smooth-phi", "0.1"], "phi"),
        (["--controller", "ndo_pid", "--inertia", "1,x"], "--inertia"),
        (["--controller", "ndo_pid", "--iterations", "many"], "--iterations"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(extra, needle, tmp_path, capsys):
    rc = cli.main(["tune", *extra, "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and needle in err and err.startswith("jaxfinger: error:")


# --- the paper's PSO experiment -----------------------------------------------------------------


@pytest.mark.slow
def test_pso_experiment_quick_returns_the_report_data(tmp_path):
    out = paper_pso.pso_experiment(quick=True, seed=0)
    hist = out["history"]
    n_it = out["settings"]["n_iterations"]
    assert len(hist["best_fitness"]) == n_it and len(hist["best_position"]) == n_it
    assert out["names"] == ["beta", "k1", "K"]
    assert out["paper_optimum"] == paper_pso.PAPER_OPTIMUM
    assert out["cost_refined"] <= out["cost_tuned"] <= hist["best_fitness"][0]
    assert out["cost_tuned"] == pytest.approx(hist["best_fitness"][-1])
    assert out["compile_time_s"] > 0 and out["run_time_s"] > 0
    for label in ("table1", "tuned", "refined"):
        assert out["metrics"][label]["mse"] > 0
    json.dumps(out)  # JSON-ready as it stands
    paths = paper_pso.plot_pso_experiment(out, tmp_path)
    assert [os.path.basename(p) for p in paths] == [
        "fig05_pso_fitness.png",
        "fig06_pso_parameters.png",
    ]
    assert all(os.path.getsize(p) > 0 for p in paths)
