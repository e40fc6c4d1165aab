"""The paper package: experiments as data, the batched runner, analysis, claims and tables."""

import csv
import io
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import provenance
from jaxfinger.paper import (
    analysis,
    claims,
    formatting,
    pso,
    report,
    rules,
    run,
    specs,
    tables,
    tuned,
)
from jaxfinger.sim.rollout import Trajectory

# --- experiments as data -----------------------------------------------------------------------


@pytest.mark.slow
def test_experiments_cover_the_paper():
    papers = {e.paper for e in specs.EXPERIMENTS}
    assert {"Fig. 7", "Table 2", "Fig. 8", "Fig. 9", "Fig. 10", "Table 3", "Fig. 11"} <= papers
    assert specs.TABLE2.inertia_scales == (0.8, 1.0, 1.2)
    assert [c.name for c in specs.TABLE3.controllers] == list(jf.controllers.PAPER_CONTROLLERS)
    assert specs.TABLE2.seeded and specs.TABLE3.seeded and not specs.FIG07.seeded
    # Every controller spec builds, with its options.
    assert specs.NFTSM_TANH.build().name == "ndo_nftsm_tanh"
    assert specs.NASMC_MULTIPLY.build().name == "na_smc_multiply"
    for exp in specs.EXPERIMENTS:
        for scen in exp.scenarios:
            scen.build(jf.plants.finger())
    assert {
        f"{e.name}.png" for e in (specs.FIG07, specs.FIG08, specs.FIG09, specs.FIG10, specs.FIG11)
    } == set(report.FIGURES)


def test_settings_quick_and_validation():
    assert specs.settings().t_final == 6.0 and specs.settings().n_seeds == 10
    quick = specs.settings(quick=True)
    assert quick.t_final == 2.0 and quick.n_seeds == 3 and quick.quick
    assert specs.seeds_of(specs.settings(seed=5, n_seeds=3)) == (5, 6, 7)
    for bad in ({"n_seeds": 0}, {"seed": -1}, {"plant": "thumb"}, {"t_final": 0.4}):
        with pytest.raises(ValueError):
            specs.settings(**bad)


def test_step_disturbance_is_scaled_by_the_inertia_ratio():
    finger = jf.plants.finger()
    value = specs.step_value_for(finger)
    np.testing.assert_allclose(value, -5.0 * np.asarray(finger.jbar) * 133.0)
    assert -0.26 < float(value[0]) < -0.23  # "about -0.24 N m" (task brief)
    # On Liu's plant, the paper's own, the scaling is the identity.
    np.testing.assert_allclose(specs.step_value_for(jf.plants.liu()), [-5.0])
    scen = specs.STEP_SCALED.build(finger, seed=4)
    np.testing.assert_allclose(scen.disturbance.constant, value)
    np.testing.assert_array_equal(scen.key, jax.random.PRNGKey(4))
    assert specs.STEP_UNSCALED.build(finger).disturbance.constant == -5.0


def test_plan_deduplicates_and_groups_by_controller():
    seeds = (0, 1, 2)
    groups = run.plan(specs.EXPERIMENTS, seeds)
    assert list(groups) == [*specs.PAPER_SPECS, specs.NASMC_MULTIPLY, specs.NFTSM_TANH]
    for exp in specs.EXPERIMENTS:
        for r in run.experiment_runs(exp, seeds):
            assert r in groups[r.controller]
    for runs in groups.values():
        assert len(runs) == len(set(runs))
    # NDO-NFTSM: Fig. 7 (noisy + clean, seed 0) + Table 2 (3 inertias x 3 seeds, the 1.0/seed-0
    # run shared with Fig. 7) + Fig. 8 (2) + Fig. 9 (1) + Table 3 (3 seeds; Fig. 10 is its seed
    # 0); Fig. 11 and the variants table reuse runs. 2 + 8 + 2 + 1 + 3 = 16.
    assert len(groups[specs.NFTSM]) == 16
    # The others: Fig. 7 (2) + Table 3 (3).
    assert [len(groups[c]) for c in (specs.ERLSMC, specs.NASMC, specs.PID)] == [5, 5, 5]
    assert len(groups[specs.NASMC_MULTIPLY]) == 3


def test_stack_scenarios_broadcasts_per_joint_fields():
    plant = jf.plants.finger3()
    scens = [specs.STEP_SCALED.build(plant, seed=1), specs.SINE.build(plant, seed=2)]
    batch = jf.sim.batch.stack(scens)  # per-joint and scalar fields: broadcast to (n,)
    assert batch.disturbance.constant.shape == (2, 3)  # per-joint in one scenario
    assert batch.disturbance.sine_amplitude.shape == (2,)  # scalar in both
    assert batch.inertia_scale.shape == (2,)
    assert batch.key.shape == (2, 2) and batch.key.dtype == jnp.uint32
    np.testing.assert_allclose(batch.disturbance.constant[0], specs.step_value_for(plant))
    np.testing.assert_allclose(batch.disturbance.sine_amplitude[1], [0.05] * 3)


@pytest.mark.slow
def test_simulate_batch_equals_a_loop_and_compiles_once():
    plant = jf.plants.finger()
    ctrl = jf.controllers.get("ndo_nftsm")
    cfg = jf.rollout.simulation_config(plant, t_final=0.3, inertia_scales=(0.8, 1.2))
    scens = [
        specs.INITIAL_ERROR.build(plant, seed=0, inertia_scale=0.8),
        specs.GAUSSIAN.build(plant, seed=1, inertia_scale=1.2),
        specs.STEP_SCALED.build(plant, seed=2),
    ]
    before = jf.rollout._run_batch._cache_size()
    batch = jf.rollout.simulate_batch(plant, ctrl, ctrl.default_gains, scens, cfg)
    gains2 = ctrl.gains(k1=20.0)
    other = jf.rollout.simulate_batch(
        plant, ctrl, gains2, scens[::-1], cfg
    )  # new data, same shapes
    assert jf.rollout._run_batch._cache_size() == before + 1
    for i, scen in enumerate(scens):
        one = jf.simulate(plant, ctrl, ctrl.default_gains, scen, t_final=0.3, substeps=cfg.substeps)
        for name in Trajectory._fields:
            np.testing.assert_allclose(
                np.asarray(getattr(batch, name))[i],
                np.asarray(getattr(one, name)),
                rtol=1e-10,
                atol=1e-12,
                err_msg=name,
            )
    assert not np.allclose(other.q[2], batch.q[0])  # the gains really are an argument
    parts = run.unbatch(batch)
    assert len(parts) == 3 and parts[1].q.shape == (300, 1) and isinstance(parts[1].q, np.ndarray)


def test_simulation_config_is_stable_for_every_inertia():
    plant = jf.plants.finger()
    cfg = jf.rollout.simulation_config(plant, t_final=1.0, inertia_scales=(0.8, 1.0, 1.2))
    for f in (0.8, 1.0, 1.2):
        true = jf.plants.scale_inertia(plant, f)
        assert jf.stability.step_spectral_radius(true, cfg.dt / cfg.substeps, "rk4") <= 1.0


def test_simulate_batch_rejects_bad_inputs():
    plant = jf.plants.finger()
    ctrl = jf.controllers.get("ndo_pid")
    cfg = jf.rollout.simulation_config(plant, t_final=0.1)
    bad = specs.GAUSSIAN.build(plant)._replace(inertia_scale=-1.0)
    with pytest.raises(ValueError, match="inertia_scale"):
        jf.rollout.simulate_batch(plant, ctrl, ctrl.default_gains, [bad], cfg)
    with pytest.raises(ValueError, match="kp"):
        jf.rollout.simulate_batch(plant, ctrl, ctrl.default_gains._replace(kp=-1.0), [bad], cfg)


# --- metric helpers ----------------------------------------------------------------------------


def _traj(t, e, d=None, d_hat=None, q_ref=None):
    n = t.size
    z = np.zeros((n, 1))
    q_ref = np.ones((n, 1)) if q_ref is None else q_ref
    d = z if d is None else d
    return Trajectory(
        t=t,
        q=q_ref - e,
        qd=z,
        theta=z,
        thetad=z,
        tau=z,
        q_ref=q_ref,
        qd_ref=z,
        qdd_ref=z,
        tau_d=z[:, None, :],
        d=d,
        d_hat=z if d_hat is None else d_hat,
        s=z,
        diverged=np.asarray(False),
        t_diverged=np.asarray(np.inf),
    )


def test_first_entry_time():
    t = np.arange(100) * 0.01
    e = np.exp(-t / 0.1)[:, None]  # |e| <= 0.02 from t = 0.1 ln 50 = 0.391 s
    assert analysis.first_entry_time(_traj(t, e)) == pytest.approx(0.40, abs=1e-9)
    assert analysis.first_entry_time(_traj(t, np.ones((100, 1)))) == math.inf
    assert analysis.first_entry_time(_traj(t, np.zeros((100, 1)))) == 0.0


def test_moving_average():
    x = np.tile([1.0, -1.0], 50)[:, None]
    y = analysis.moving_average(x, 4)
    assert np.max(np.abs(y[3:-3])) < 1e-12  # an alternating signal averages out
    np.testing.assert_allclose(analysis.moving_average(np.full((10, 2), 3.0), 5), 3.0)  # edges too
    np.testing.assert_array_equal(analysis.moving_average(x, 1), x)


def test_observer_relative_error():
    t = np.arange(1000) * 1e-3
    d = (0.2 + 0.1 * np.sin(2 * np.pi * t))[:, None]
    zero = np.zeros_like(d)
    assert analysis.observer_relative_error(_traj(t, zero, d, d)) == pytest.approx(0.0, abs=1e-12)
    assert analysis.observer_relative_error(_traj(t, zero, d, zero)) == pytest.approx(1.0)
    # Chattering far above the 50 ms window is ignored; a lag is not.
    chatter = d + 0.3 * np.where(np.arange(1000) % 2, 1.0, -1.0)[:, None]
    assert analysis.observer_relative_error(_traj(t, zero, chatter, d)) < 0.02
    assert analysis.observer_relative_error(_traj(t, zero, d, 0.5 * d)) == pytest.approx(
        0.5, rel=1e-6
    )


def test_stats_use_the_sample_std():
    s = analysis.stats([1.0, 2.0, 3.0])
    assert s.mean == 2.0 and s.std == pytest.approx(1.0) and s.values == (1.0, 2.0, 3.0)
    assert analysis.stats([4.0]).std == 0.0


def test_pso_plateau_rule():
    flat = np.r_[np.linspace(10, 5, 15), np.full(15, 5.0)]
    assert claims.pso_plateau(flat) == (True, 0.0)
    improving = np.linspace(10, 5, 30)
    ok, gain = claims.pso_plateau(improving)
    assert not ok and gain > 0.1
    # Iterations after the paper's 30 do not count.
    late = np.r_[np.full(30, 5.0), np.linspace(5, 1, 10)]
    assert claims.pso_plateau(late)[0]
    assert not claims.pso_plateau([np.inf, np.inf, 3.0])[0]
    assert not claims.pso_plateau([1.0])[0]


def test_pso_outcome_from_a_tuning_result():
    result = {
        "names": ["beta", "k1", "K"],
        "best_gains": {"beta": 0.01, "k1": 15.0, "K": 40.0},
        "history": {
            "best_fitness": [3.0, 2.0, 2.0],
            "mean_fitness": [5.0, 4.0, 3.0],
            "best_position": [[0.01, 15.0, 40.0]] * 3,
        },
        "settings": {"n_particles": 20, "n_iterations": 3},
    }
    out = pso.pso_outcome(result)
    assert out.best_fitness == 2.0 and out.names == ("beta", "k1", "K")
    assert out.position_history.shape == (3, 3)
    assert "n_particles 20" in out.description
    provenance.dumps(out.provenance)  # JSON-safe


# --- tables ------------------------------------------------------------------------------------


def test_fmt_and_csv():
    assert (
        formatting.fmt(math.inf) == "inf"
        and formatting.fmt(math.nan) == "nan"
        and formatting.fmt(True) == "yes"
    )
    assert (
        formatting.fmt(1.44e-4) == "1.44e-04"
        and formatting.fmt(0.0873) == "0.0873"
        and formatting.fmt(0) == "0"
    )
    table = formatting.Table(
        "t", "T", ("a", "b", "c"), ({"a": 0.1 + 0.2, "b": math.inf, "c": "x, y"},)
    )
    lines = formatting.table_csv(table).splitlines()
    assert lines[0] == "a,b,c"
    a, b, c = lines[1].split(",", 2)
    assert float(a) == 0.1 + 0.2  # full precision
    assert b == "inf" and c == '"x, y"'
    md = formatting.markdown_table(["x", "y"], [["max |e| 1", "2"]])
    assert md.splitlines()[1] == "|---|---|"
    assert md.splitlines()[2] == "| max \\|e\\| 1 | 2 |"  # a pipe in a cell is escaped


# --- claim rules on hand-made results -----------------------------------------------------------


def _results(plant=None):
    """A `Results` with hand-made summaries on which every claim holds."""
    st = analysis.stats
    names = [c.name for c in specs.PAPER_SPECS]
    transient = {
        n: {
            "settling_time_noise_free_s": 0.3 if n == "ndo_nftsm" else 1.0,
            "first_entry_noisy_s": 0.2,
            "chattering_index_Nm": 2.0,
            "peak_torque_Nm": 0.5 if n == "ndo_pid" else 0.3,
        }
        for n in names
    }
    table3 = {
        c: {
            "mse": st([1e-4 if c.name == "ndo_nftsm" else 1e-3] * 2),
            "mae": st([1e-2 if c.name == "ndo_nftsm" else 2e-2] * 2),
            "paper_cost": st([0.05, 0.06]),
            "n_diverged": 0,
        }
        for c in specs.PAPER_SPECS
    }
    table2 = {f: {"mse": st([0.05]), "mae": st([0.08])} for f in (0.8, 1.0, 1.2)}
    row = {
        "rms_error_rad": 0.005,
        "max_abs_error_rad": 0.01,
        "observer_relative_error": 0.1,
        "diverged": False,
        "t_diverged_s": math.inf,
    }
    dist = {s: dict(row) for s in (specs.STEP_SCALED, specs.SINE, specs.GAUSSIAN)}
    dist[specs.STEP_UNSCALED] = dict(row, diverged=True, t_diverged_s=1.4)
    summaries = {"transient": transient, "table3": table3, "table2": table2, "disturbances": dist}
    plant = jf.plants.finger() if plant is None else plant
    cfg = jf.rollout.simulation_config(plant, t_final=2.0)
    return analysis.Results(specs.settings(quick=True), plant, cfg, (0, 1), {}, {}, summaries)


def _verdicts(res, **kw):
    return {c.number: c.verdict for c in claims.claims(res, **kw)}


def test_claims_hold_when_the_numbers_say_so():
    v = _verdicts(_results(), pso_status="not run (tuning module absent)")
    for n in ("1", "2", "3", "4a", "4b", "4c", "6a", "6b"):
        assert v[n] == "holds", n
    assert v["4a'"] == "not comparable"  # 5 N m > 0.9 N m limit
    assert v["5"] == "not run" and v["5b"] == "not comparable"


def _set(key, value):
    def change(summaries):
        *path, last = key
        node = summaries
        for k in path:
            node = node[k]
        node[last] = value

    return change


BREAKS = {
    "1": _set(
        ("transient", "ndo_nftsm", "settling_time_noise_free_s"), rules.CLAIM1_LIMIT_S + 0.01
    ),
    "2": _set(("table3", specs.NFTSM, "mae"), analysis.stats([1.0, 1.0])),  # lowest MSE, not MAE
    "3": _set(("table2", 1.2, "mse"), analysis.stats([0.05 * (rules.CLAIM3_MAX_RATIO + 0.01)])),
    "4a": _set(
        ("disturbances", specs.STEP_SCALED, "observer_relative_error"),
        rules.CLAIM4_MAX_OBSERVER_ERROR + 0.01,
    ),
    "4b": _set(("disturbances", specs.SINE, "diverged"), True),
    "4c": _set(("disturbances", specs.GAUSSIAN, "rms_error_rad"), rules.CLAIM4_MAX_RMS_ERROR * 1.1),
    "6a": _set(("transient", "ndo_nftsm", "chattering_index_Nm"), 100.0),
    "6b": _set(("transient", "ndo_nftsm", "peak_torque_Nm"), 0.8),
}


@pytest.mark.parametrize("number", list(BREAKS))
def test_each_claim_fails_on_its_own_rule(number):
    res = _results()
    BREAKS[number](res.summaries)
    v = _verdicts(res)
    assert v[number] == "does not hold"
    assert all(v[n] == "holds" for n in set(BREAKS) - {number}), v


def test_literal_step_is_judged_on_a_plant_that_can_hold_it():
    res = _results(plant=jf.plants.liu())  # torque limit 1e3 N m
    assert _verdicts(res)["4a'"] == "does not hold"  # the hand-made run diverged
    res.summaries["disturbances"][specs.STEP_UNSCALED]["diverged"] = False
    assert _verdicts(res)["4a'"] == "holds"


def test_claim5_with_a_pso_outcome():
    hist = np.r_[np.linspace(10, 4, 12), np.full(18, 4.0)]
    out = pso.PSOOutcome(
        {"beta": 0.01, "k1": 15.0, "K": 40.0},
        4.0,
        hist,
        hist + 1,
        np.ones((30, 3)),
        ("beta", "k1", "K"),
        "20 particles",
        {},
    )
    assert _verdicts(_results(), pso=out, pso_status="run")["5"] == "holds"
    still = out._replace(best_fitness_history=np.linspace(10, 4, 30))
    assert _verdicts(_results(), pso=still, pso_status="run")["5"] == "does not hold"


def test_pso_table_and_report_section():
    hist = np.r_[np.linspace(10, 4, 12), np.full(18, 4.0)]
    out = pso.PSOOutcome(
        {"beta": 0.02, "k1": 30.0, "K": 80.0},
        4.0,
        hist,
        hist + 1,
        np.tile([0.02, 30.0, 80.0], (30, 1)),
        ("beta", "k1", "K"),
        "20 particles",
        {},
        table1_fitness=6.0,
    )
    table = tables.pso_table(out)
    assert len(table.rows) == 30 and table.columns[-3:] == ("beta", "k1", "K")
    assert table.rows[-1]["best_fitness"] == 4.0 and table.rows[0]["mean_fitness"] == 11.0
    res = _results()
    res.summaries["variants"] = {
        c: {"mse": analysis.stats([1.0]), "mae": analysis.stats([1.0])}
        for c in (specs.NASMC, specs.NASMC_MULTIPLY, specs.NFTSM, specs.NFTSM_TANH)
    }
    res = res._replace(tables=_fake_tables())
    text = tables.tables_markdown(res, "run", out)
    assert "| ours: PSO best | 0.02 | 30 | 80 | 4 |" in text
    assert "| ours: Table 1 gains | 0.01 | 15 | 40.2 | 6 |" in text
    assert "| paper (its plant) | 0.01 | 15 | 40.205 | 3.988 |" in text  # beside ours, in full
    assert "a plateau" in text


def _fake_tables():
    def table(name, columns):
        return formatting.Table(
            name, name, columns, ({c: 1.0 for c in columns} | {"controller": "X"},)
        )

    t3 = (
        "controller",
        "paper_mse",
        "mse_mean",
        "mse_std",
        "paper_mae",
        "mae_mean",
        "mae_std",
        "chattering_index_mean_Nm",
        "n_diverged",
        "n_seeds",
    )
    t2 = (
        "inertia_scale",
        "paper_mse",
        "mse_mean",
        "mse_std",
        "paper_mae",
        "mae_mean",
        "mae_std",
        "n_diverged",
        "n_seeds",
    )
    return {
        "table2_inertia": table("table2_inertia", t2),
        "table3_controllers": table("table3_controllers", t3),
        "table_variants": table("table_variants", t3),
        "table_transient": table("table_transient", ("controller", "mse")),
        "table_disturbances": table("table_disturbances", ("figure", "rms_error_rad")),
    }


# --- PSO-tuned rows of Tables 2 and 3 -------------------------------------------------------------


def _outcome(best=None):
    hist = np.r_[np.linspace(10, 4, 12), np.full(18, 4.0)]
    best = {"beta": 0.02, "k1": 30.0, "K": 80.0} if best is None else best
    return pso.PSOOutcome(
        best, 4.0, hist, hist + 1, np.tile([0.02, 30.0, 80.0], (30, 1)), tuple(best), "fake", {}
    )


def _csv_rows(table):
    return list(csv.DictReader(io.StringIO(formatting.table_csv(table))))


def test_tuned_runs_are_the_table_runs_with_the_pso_gains():
    seeds = (3, 4)
    runs = run.plan(specs.TUNED_EXPERIMENTS, seeds)
    assert list(runs) == [specs.NFTSM_PSO]  # one controller: one compiled call
    table1 = set(run.experiment_runs(specs.TABLE2, seeds)) | set(
        run.experiment_runs(specs.TABLE3, seeds)
    )
    tuned_set = {r._replace(controller=specs.NFTSM) for r in runs[specs.NFTSM_PSO]}
    ndo = {r for r in table1 if r.controller == specs.NFTSM}
    assert tuned_set == ndo and len(runs[specs.NFTSM_PSO]) == 2 + 3 * 2  # same scenarios and seeds
    g = tuned.tuned_gains(_outcome())
    table1_gains = specs.NFTSM.build().default_gains
    assert (float(g.beta), float(g.k1), float(g.K)) == (0.02, 30.0, 80.0)
    assert float(g.k2) == table1_gains.k2 and float(g.gamma) == table1_gains.gamma


@pytest.fixture(scope="module")
def tuned_runs():
    """Tuned rows on a 0.6 s horizon, 2 seeds, and Table 1-style tables from the same runs."""
    s = specs.settings(quick=True, t_final=0.6, n_seeds=2)
    plant = jf.plants.finger()
    cfg = jf.rollout.simulation_config(
        plant, t_final=s.t_final, inertia_scales=specs.TABLE2.inertia_scales
    )
    out = _outcome()
    before = jf.rollout._run_batch._cache_size()
    trajs, _ = tuned.evaluate_tuned(plant, s, cfg, out)
    compiled = jf.rollout._run_batch._cache_size() - before
    # Tables of "Table 1" rows built from the very same runs: the tuned columns must equal them.
    same = {r._replace(controller=specs.NFTSM): tr for r, tr in trajs.items()}
    seeds = specs.seeds_of(s)
    t2, _ = analysis.analyse_table2(same, seeds)
    rows3, st3 = analysis.analyse_table3(
        same, seeds, specs.TABLE3._replace(controllers=(specs.NFTSM,))
    )
    rows3 = [*rows3, dict(rows3[0], controller="NDO-PID")]
    table_set = _fake_tables() | {
        t2.name: t2,
        specs.TABLE3.name: formatting.Table.from_rows(specs.TABLE3.name, "Table 3", rows3, "notes"),
    }
    res = _results()._replace(settings=s, config=cfg, seeds=seeds, tables=table_set)
    res.summaries["table3"][specs.NFTSM] = st3[specs.NFTSM]
    res.summaries["variants"] = {
        c: {"mse": analysis.stats([1.0]), "mae": analysis.stats([1.0])}
        for c in (specs.NASMC, specs.NASMC_MULTIPLY, specs.NFTSM, specs.NFTSM_TANH)
    }
    return {"res": res, "out": out, "trajs": trajs, "compiled": compiled, "plant": plant}


@pytest.mark.slow
def test_tuned_rows_simulate_the_pso_gains_in_one_compiled_call(tuned_runs):
    trajs, plant, res = tuned_runs["trajs"], tuned_runs["plant"], tuned_runs["res"]
    assert tuned_runs["compiled"] <= 1
    assert set(trajs) == set(run.plan(specs.TUNED_EXPERIMENTS, res.seeds)[specs.NFTSM_PSO])
    one_run = specs.Run(specs.NFTSM_PSO, specs.GAUSSIAN, 1.0, res.seeds[1])
    ctrl = jf.controllers.get("ndo_nftsm")
    scen = specs.GAUSSIAN.build(plant, seed=one_run.seed)
    one = jf.simulate(
        plant,
        ctrl,
        tuned.tuned_gains(tuned_runs["out"]),
        scen,
        t_final=0.6,
        substeps=res.config.substeps,
    )
    np.testing.assert_allclose(trajs[one_run].q, np.asarray(one.q), rtol=1e-10, atol=1e-12)
    for traj in trajs.values():
        assert np.all(np.isfinite(traj.q)) and not bool(traj.diverged)


@pytest.mark.slow
def test_tuned_rows_are_added_to_tables_2_and_3(tuned_runs):
    res, out = tuned_runs["res"], tuned_runs["out"]
    new, _ = tuned.add_tuned_rows(res, out, "run")
    assert tuned.tuned_status(new).startswith("run (PSO-best beta=0.02, k1=30, K=80")
    # CSV: one row per inertia / per Table 1 controller, as before, plus pso_tuned_* columns.
    t2 = _csv_rows(new.tables[specs.TABLE2.name])
    assert [float(r["inertia_scale"]) for r in t2] == [0.8, 1.0, 1.2]
    for r in t2:
        for c in tuned.TABLE2_PSO_COLUMNS:
            assert math.isfinite(float(r[tuned.PSO_PREFIX + c])), c
        # Same runs as the "Table 1" columns here, so the same numbers.
        assert float(r["pso_tuned_mse_mean"]) == float(r["mse_mean"])
        assert float(r["pso_tuned_mae_std"]) == float(r["mae_std"])
    t3 = _csv_rows(new.tables[specs.TABLE3.name])
    assert [r["controller"] for r in t3] == ["NDO-NFTSM", "NDO-PID"]
    for c in tuned.TABLE3_PSO_COLUMNS:
        assert math.isfinite(float(t3[0][tuned.PSO_PREFIX + c])), c
        assert t3[1][tuned.PSO_PREFIX + c] == ""  # only NDO-NFTSM is tuned
    assert float(t3[0]["pso_tuned_mse_mean"]) == float(t3[0]["mse_mean"]) > 0
    # Markdown: labelled rows, the paper's values beside ours.
    text = tables.tables_markdown(new, "run", out)
    assert "| 0.8 J0, NDO-NFTSM, PSO-tuned (ours) | 0.0523 |" in text
    assert "| 1.2 J0, NDO-NFTSM, PSO-tuned (ours) | 0.0446 |" in text
    assert "| NDO-NFTSM, PSO-tuned (ours) | 1.44e-04 |" in text
    assert "PSO-tuned rows (NDO-NFTSM, PSO-tuned (ours)): run (" in text
    # Claim 5 states the Table 3 MSE of the tuned gains vs the Table 1 gains (here: equal).
    c5 = {c.number: c for c in claims.claims(new, out, "run")}["5"]
    assert "Table 3 mean MSE over 2 seeds: PSO-tuned" in c5.ours and "(ratio 1)" in c5.ours
    assert c5.verdict == "holds"  # the convergence rule is unchanged


@pytest.mark.slow
def test_tuned_rows_not_run_without_pso(tuned_runs):
    res = tuned_runs["res"]
    status = "not run (skipped: --quick without --pso, or --no-pso)"
    new, wall = tuned.add_tuned_rows(res, None, status)
    assert wall == {} and "tuned" not in new.summaries
    assert (
        tuned.tuned_status(new)
        == "not run (no PSO outcome; skipped: --quick without --pso, or --no-pso)"
    )
    for name in (specs.TABLE2.name, specs.TABLE3.name):
        assert new.tables[name] == res.tables[name]  # CSVs unchanged
        assert not any(c.startswith(tuned.PSO_PREFIX) for c in new.tables[name].columns)
    text = tables.tables_markdown(new, status)
    assert text.count("PSO-tuned rows (NDO-NFTSM, PSO-tuned (ours)): not run (") == 2
    assert "PSO-tuned (ours) |" not in text
    assert {c.number: c for c in claims.claims(new, None, status)}["5"].verdict == "not run"


@pytest.mark.slow
def test_tuned_rows_failure_is_reported_not_raised(tuned_runs):
    new, _ = tuned.add_tuned_rows(tuned_runs["res"], _outcome({"kk": 1.0}), "run")
    assert tuned.tuned_status(new).startswith("not run (evaluation failed: ValueError")
    assert "tuned" not in new.summaries
