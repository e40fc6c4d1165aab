"""Both plant models everywhere a plant goes: costs, gradients, batches, tuning, sweeps, reports.

The tendon-level finger (`jf.tendons`) and the flexible-joint finger (`jf.plants`) share one
closed-loop construction (`jaxfinger.sim.scan.loop_setup`, `freeze`) and one dispatch
(`jaxfinger.dynamics.models`); these tests check that every consumer gives the tendon plant the
same meaning it gives the joint plant.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger.dynamics import models, tendons
from jaxfinger.paper import specs
from jaxfinger.paper.tendon_behaviour import tendon_claims_note, tendon_markdown, tendon_table
from jaxfinger.sim import tendon_rollout


@pytest.fixture(scope="module")
def tp():
    return tendons.finger_tendon()


CTRL = jf.controllers.get("ndo_pid")
SCEN = jf.scenarios.gaussian_noise()


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_models_dispatch(tp):
    finger = jf.plants.finger()
    assert models.n_joints(tp) == 1 and models.n_joints(tendons.finger3_tendon()) == 3
    assert models.is_tendon(tp) and not models.is_tendon(finger)
    assert models.is_plant(tp) and models.is_plant(finger) and not models.is_plant([finger])
    heavy = models.scale_inertia(tp, 1.2)
    np.testing.assert_allclose(heavy.link.mass, 1.2 * tp.link.mass)
    np.testing.assert_allclose(heavy.motor_inertia, 1.2 * tp.motor_inertia)
    np.testing.assert_array_equal(heavy.jbar, tp.jbar)  # the nominal model is kept
    assert float(models.with_nominal(tp, jnp.asarray([1.0])).jbar[0]) == 1.0
    assert models.field_path(tp, "mass") == "link.mass"
    assert models.field_path(tp, "tendon_stiffness") == "tendon_stiffness"  # N/m, its own
    assert models.field_path(finger, "tendon_stiffness") == "tendon_stiffness"  # N m/rad
    with pytest.raises(ValueError, match="no parameter 'f_internal'.*valid"):
        models.field_path(finger, "f_internal")


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_config_resolve_dispatches_and_rejects_mixed_models(tp):
    cfg = jf.SimConfig(t_final=0.1)
    assert cfg.resolve(tp) == tendons.resolve_config(cfg, tp)
    with pytest.raises(ValueError, match="plants of one model"):
        cfg.resolve(tp, jf.plants.finger())


@pytest.mark.slow
def test_cost_path_equals_trajectory_metric_on_the_tendon_plant(tp):
    """The cost scan (no stored trajectory) is the eq. (38) integral of the recorded rollout."""
    cost = jf.make_cost(tp, CTRL, SCEN, t_final=0.4)
    traj = jf.simulate(tp, CTRL, CTRL.default_gains, SCEN, t_final=0.4)
    assert isinstance(traj, tendon_rollout.TendonTrajectory)
    w1, w2 = jf.Objective().weights
    expected = jnp.sum(w1 * jnp.abs(traj.e) + w2 * jnp.abs(traj.tau)) * traj.dt
    np.testing.assert_allclose(float(cost(CTRL.default_gains)), float(expected), rtol=1e-12)


@pytest.mark.slow
def test_tendon_cost_gradient_matches_finite_differences(tp):
    """Smooth tensions (softplus width 0.5 N) and a boundary layer: d cost / d kp by autodiff
    (forward and reverse) equals a central difference, float64."""
    smooth = tp._replace(tension_width=jnp.asarray(0.5))
    cost = jf.make_cost(smooth, CTRL, jf.scenarios.nominal(), t_final=0.1)

    def f(kp):
        return cost(CTRL.default_gains._replace(kp=kp))

    kp, h = 50.0, 1e-3
    fd = (f(kp + h) - f(kp - h)) / (2 * h)
    for mode in ("forward", "reverse"):
        _, g = jf.value_and_grad(f, mode=mode)(jnp.asarray(kp))
        assert np.isfinite(float(g))
        np.testing.assert_allclose(float(g), float(fd), rtol=1e-5)


@pytest.mark.slow
def test_simulate_batch_equals_single_rollouts(tp):
    scens = [SCEN._replace(key=jax.random.PRNGKey(k)) for k in (0, 1)]
    cfg = jf.SimConfig(t_final=0.2)
    batch = jf.rollout.simulate_batch(tp, CTRL, CTRL.default_gains, scens, cfg)
    assert isinstance(batch, tendon_rollout.TendonTrajectory) and batch.q.shape == (2, 200, 1)
    for i, s in enumerate(scens):
        one = jf.simulate(tp, CTRL, CTRL.default_gains, s, cfg)
        np.testing.assert_allclose(batch.q[i], one.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.tension[i], one.tension, rtol=0, atol=1e-9)


@pytest.mark.slow
def test_tune_on_the_tendon_plant_is_never_worse_than_its_start(tp):
    res = jf.tune(
        tp, CTRL, SCEN, key=jax.random.PRNGKey(3), n_particles=6, n_iterations=2,
        t_final=0.3, noise_seeds=2, holdout_seeds=2,
    )  # fmt: skip
    assert res.cost.train <= res.cost_start + 1e-12
    assert np.isfinite(res.cost_holdout) and res.n_holdout == 2
    assert models.is_tendon(res.problem.plant)


@pytest.mark.slow
def test_sweep_over_link_and_tendon_fields(tp):
    """A link field (`mass`, under `link`) and a tendon field (`f_internal`) as sweep axes; each
    point equals the cost of the plant built by hand."""
    res = jf.sweep(
        ["plant.mass=lin:0.05:0.08:2", "plant.f_internal=lin:5:20:2"], "ndo_pid", plant=tp,
        scenario=SCEN, config=jf.SimConfig(t_final=0.2),
    )  # fmt: skip
    assert list(res.columns["status"]) == ["ok"] * 4
    for i in (0, 3):
        mass, f_int = res.columns["plant.mass"][i], res.columns["plant.f_internal"][i]
        plant_i = tp._replace(
            link=tp.link._replace(mass=jnp.asarray([mass])), f_internal=jnp.asarray(f_int)
        )
        cost = jf.make_cost(plant_i, CTRL, SCEN, t_final=0.2)
        np.testing.assert_allclose(res.columns["paper"][i], float(cost(CTRL.default_gains)), 1e-6)
    with pytest.raises(ValueError, match="plant.*mass|unknown plant field"):
        jf.sweep(["plant.nonsense=lin:1:2:2"], "ndo_pid", plant=tp)


@pytest.mark.slow
def test_tendon_table_counts_stops_and_slack(tp):
    """The paper's 1 rad initial error starts the finger 0.74 rad past its extension stop
    (q_min = -0.26 rad): the report must show the stop entry at t = 0; the sine-disturbance
    run inside the range must show none."""
    cfg = jf.SimConfig(t_final=0.3)
    runs = {}
    for scen_spec in (specs.INITIAL_ERROR, specs.SINE):
        scen = scen_spec.build(tp, seed=0)
        runs[specs.Run(specs.NFTSM, scen_spec, 1.0, 0)] = jax.tree.map(
            np.asarray, jf.simulate(tp, specs.NFTSM.build(), None, scen, cfg)
        )
    table = tendon_table(runs)
    rows = {r["scenario"]: r for r in table.rows}
    start = rows[specs.INITIAL_ERROR.label]
    assert start["limit_entries"] >= 1 and start["limit_time_s"] > 0
    assert rows[specs.SINE.label]["limit_entries"] == 0
    assert all(r["min_tension_N"] >= 0 for r in table.rows)  # tendons never push
    assert "stop entr" in tendon_claims_note(table) and "| NDO-NFTSM |" in tendon_markdown(table)
    joint = {specs.Run(specs.NFTSM, specs.SINE, 1.0, 0): jf.simulate(
        jf.plants.finger(), specs.NFTSM.build(), None, specs.SINE.build(jf.plants.finger()), cfg
    )}  # fmt: skip
    assert tendon_table(joint) is None and tendon_markdown(None) == ""


@pytest.mark.slow
def test_cli_tune_accepts_a_tendon_preset(tmp_path, capsys):
    from jaxfinger.cli import main

    out = tmp_path / "tune"
    argv = ["tune", "--controller", "ndo_pid", "--plant", "finger_tendon", "--particles", "4",
            "--iterations", "1", "--t-final", "0.2", "--noise-seeds", "2", "--holdout-seeds", "2",
            "--out", str(out), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    assert (out / "best_gains.json").exists()
    assert "held-out" in capsys.readouterr().out
    bad = ["tune", "--controller", "ndo_pid", "--plant", "finger_nope", "--out", str(out)]
    assert main(bad) == 2
    assert "unknown plant 'finger_nope'; valid:" in capsys.readouterr().err


@pytest.mark.slow
def test_tension_figure_draws_every_controller(tp, tmp_path):
    from jaxfinger import plotting

    cfg = jf.SimConfig(t_final=0.2)
    trajs = {
        spec.label: jf.simulate(tp, spec.build(), None, specs.INITIAL_ERROR.build(tp), cfg)
        for spec in specs.PAPER_SPECS[:2]
    }
    fig = plotting.tension_figure(trajs, f_min=2.0, f_max=90.0, q_min=-0.26, q_max=1.57)
    assert len(fig.axes) == 4
    assert any("slack" in t.get_text() for ax in fig.axes for t in ax.get_legend().get_texts())
    path = plotting.save_figure(fig, tmp_path / "t.png")
    assert (tmp_path / "t.png").stat().st_size > 1000 and str(path).endswith("t.png")


@pytest.mark.slow
def test_reproduce_on_the_tendon_finger_reports_the_tendons(tmp_path):
    """`jaxfinger reproduce --plant finger_tendon` adds the tendon table, figure and note."""
    from jaxfinger.cli import main

    out = tmp_path / "rt"
    argv = ["reproduce", "--quick", "--plant", "finger_tendon", "--t-final", "0.6", "--seeds",
            "1", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    rows = (out / "table_tendons.csv").read_text().splitlines()
    assert rows[0].startswith("scenario,controller,seeds,diverged,slack_time_s")
    assert len(rows) == 1 + 11  # 4 controllers x 2 seeded scenarios + 3 NFTSM disturbance runs
    assert (out / "fig_tendons.png").exists()
    assert "**Tendon-level finger.**" in (out / "claims.md").read_text()
    assert "what the tendons did" in (out / "tables.md").read_text()
