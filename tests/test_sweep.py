"""`jf.sweep`, its axis specs and samplers, the `jaxfinger sweep` command and sensitivities."""

import json
import os

import jax
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger.scale import axes as axes_mod
from jaxfinger.scale import sweep as sweep_mod
from jaxfinger.sim.cost import make_cost

T_FINAL = 0.05  # short horizons keep the compilations small
CFG = jf.SimConfig(t_final=T_FINAL)
GRID = ["plant.tendon_stiffness=log:2:200:3", "gains.K=lin:10:100:2"]


@pytest.fixture(scope="module")
def small():
    """A 3 x 2 grid for one smooth controller, 3 chunks."""
    return jf.sweep(
        GRID, "ndo_pid", config=CFG, metrics=("mse", "paper", "peak_torque"), chunk_size=2
    )


# --- axis specs ----------------------------------------------------------------------------


def test_parse_axis_ranges_and_lists():
    a = axes_mod.parse_axis("plant.tendon_stiffness=log:1:1000:4")
    np.testing.assert_allclose(a.values, [1, 10, 100, 1000])
    assert a.scale == "log" and not a.static
    assert axes_mod.parse_axis("gains.K=lin:5:500:10").values[-1] == 500
    assert axes_mod.parse_axis("config.dt=0.001,0.002,0.005").static
    assert axes_mod.parse_axis("config.integrator=rk4,euler").values == ("rk4", "euler")
    assert axes_mod.parse_axis("config.substeps=auto,2").values == (None, 2)
    assert axes_mod.parse_axis("scenario.noise_std=0,0.1").name == "scenario.disturbance.noise_std"
    assert axes_mod.parse_axis(a.spec()) == a


@pytest.mark.parametrize(
    "spec, words",
    [
        ("plant.stiffness=1,2", "unknown plant field"),
        ("scenario.disturbance.noise=1,2", "unknown scenario field"),
        ("gains.K=lin:5:5:10", "empty range"),
        ("gains.K=lin:5:50:1", "empty range"),
        ("gains.K=", "expected NAME"),
        ("plant.tendon_stiffness=log:-1:10:3", "log bounds must be > 0"),
        ("config.dt=0.001,-0.002", "dt must be"),
        ("config.substeps=0,2", "substeps must be"),
        ("config.integrator=rk4,rk5", "unknown integrator"),
        ("config.model=stiff", "unknown model"),
        ("config.t_final=1,2", "unknown config field"),
        ("config.dt=lin:0.001:0.002:3", "list of values"),
    ],
)
def test_bad_axis_specs_give_one_line_errors_naming_the_axis(spec, words):
    with pytest.raises(ValueError) as err:
        jf.sweep([spec], "ndo_pid", config=CFG)
    message = str(err.value)
    assert "\n" not in message
    assert words in message
    assert spec.split("=")[0] in message


@pytest.mark.parametrize(
    "spec, controller, words",
    [
        ("gains.K=lin:5:50:3", "na_smc", "na_smc has no gain 'K'"),
        ("gains.kp=lin:-5:50:3", "ndo_pid", "outside the allowed range"),
        ("plant.tendon_stiffness=lin:-5:50:3", "ndo_pid", "tendon_stiffness must be"),
        ("scenario.inertia_scale=0,1", "ndo_pid", "inertia_scale must be > 0"),
        ("config.dt=0.5", "ndo_pid", "dt must be"),  # > t_final
        ("config.dt=0.003", "ndo_pid", "noise_hold"),  # 0.1 s hold is no multiple of 3 ms
    ],
)
def test_values_out_of_range_name_the_axis(spec, controller, words):
    scen = jf.scenarios.gaussian_noise()
    with pytest.raises(ValueError, match=words) as err:
        jf.sweep([spec], controller, config=CFG, scenario=scen)
    assert str(err.value).startswith(f"axis '{spec.split('=')[0]}'")


def test_repeated_axis_and_bad_metric():
    with pytest.raises(ValueError, match="given twice"):
        jf.sweep(["gains.K=1,2", "gains.K=3,4"], "ndo_pid", config=CFG)
    with pytest.raises(ValueError, match="metrics must be"):
        jf.sweep(["gains.K=1,2"], "ndo_pid", config=CFG, metrics=("rmse",))
    with pytest.raises(ValueError, match="window starts at"):
        jf.sweep(["gains.K=1,2"], "ndo_pid", config=CFG, window=(1.0, None))
    with pytest.raises(ValueError, match="chunk_size"):
        jf.sweep(["gains.K=1,2"], "ndo_pid", config=CFG, chunk_size=0)


# --- samplers ------------------------------------------------------------------------------


def test_sobol_matches_the_known_sequence_and_stratifies():
    s = axes_mod.sobol(8, 2)
    expected = [
        [0, 0],
        [0.5, 0.5],
        [0.75, 0.25],
        [0.25, 0.75],
        [0.375, 0.375],
        [0.875, 0.875],
        [0.625, 0.125],
        [0.125, 0.625],
    ]
    np.testing.assert_array_equal(s, expected)
    s = axes_mod.sobol(512, 10)
    for m in (2, 16, 512):  # every 2^k block puts one point in each 1/2^k interval
        for j in range(10):
            assert len(np.unique(np.floor(s[:m, j] * m))) == m
    with pytest.raises(ValueError, match="at most 10 axes"):
        axes_mod.sobol(4, 11)


def test_random_and_sobol_points_respect_the_ranges():
    ax = axes_mod.as_axes(["plant.tendon_stiffness=log:1:1000:4", "config.integrator=rk4,euler"])
    for sample in ("random", "sobol"):
        pts = axes_mod.points(ax, sample, n=64, seed=3)
        ks = pts["plant.tendon_stiffness"]
        assert ks.shape == (64,) and ks.min() >= 1 and ks.max() <= 1000
        assert np.mean(ks < np.sqrt(1000)) == pytest.approx(0.5, abs=0.2)  # log-uniform
        assert set(pts["config.integrator"]) == {"rk4", "euler"}
    a = axes_mod.points(ax, "random", n=8, seed=1)
    b = axes_mod.points(ax, "random", n=8, seed=1)
    np.testing.assert_array_equal(a["plant.tendon_stiffness"], b["plant.tendon_stiffness"])
    with pytest.raises(ValueError, match="n must be"):
        axes_mod.points(ax, "sobol")


# --- the sweep -----------------------------------------------------------------------------


@pytest.mark.slow
def test_sweep_equals_the_points_evaluated_one_by_one(small):
    ctrl = jf.controllers.get("ndo_pid")
    run = jax.jit(lambda p, g, s, c: jf.rollout.run(p, ctrl, g, s, c), static_argnums=3)
    plant0, scen = jf.plants.finger(), jf.scenarios.nominal()
    assert len(small) == 6 and list(small["status"]) == ["ok"] * 6
    for i in range(len(small)):
        ks, k_obs = small["plant.tendon_stiffness"][i], small["gains.K"][i]
        plant = plant0._replace(tendon_stiffness=jax.numpy.full(1, ks))
        gains = ctrl.gains(K=k_obs)
        cfg = CFG.replace(substeps=int(small["substeps"][i]), model="flexible")
        for kind in ("mse", "paper"):
            want = jax.jit(make_cost(ctrl, cfg, jf.Objective(kind)))(gains, plant, scen)
            np.testing.assert_allclose(small[kind][i], want, rtol=1e-12)
        traj = run(plant, gains, scen, cfg)
        np.testing.assert_allclose(small["peak_torque"][i], np.abs(traj.tau).max(), rtol=1e-12)
    grid = small.grid("mse")
    assert grid.shape == (3, 2)
    np.testing.assert_array_equal(grid.ravel(), small["mse"])


@pytest.mark.slow
def test_no_retracing_across_chunks_or_sweeps(small):
    programs = [k for k in sweep_mod._TRACES if k[0] == "ndo_pid" and k[1].t_final == T_FINAL]
    assert small.n_programs == 1 and len(programs) == 1
    assert sweep_mod._TRACES[programs[0]] == 1  # three chunks, one trace
    again = jf.sweep(
        ["plant.tendon_stiffness=log:3:300:3", "gains.K=lin:20:90:2"],
        "ndo_pid",
        config=CFG,
        metrics=("mse", "paper", "peak_torque"),
        chunk_size=2,
    )
    assert sweep_mod._TRACES[programs[0]] == 1 and np.all(np.isfinite(again["mse"]))


class _Stop(Exception):
    pass


@pytest.mark.slow
def test_resume_after_an_interruption_gives_the_identical_table(small, tmp_path):
    out = tmp_path / "run"
    calls = []

    def stop_after_one(done, total):
        calls.append(done)
        if done == 1:
            raise KeyboardInterrupt

    kwargs = dict(config=CFG, metrics=("mse", "paper", "peak_torque"), chunk_size=2, out=out)
    with pytest.raises(KeyboardInterrupt):
        jf.sweep(GRID, "ndo_pid", callback=stop_after_one, **kwargs)
    assert sorted(os.listdir(out / "chunks")) == ["chunk_000000.npz"]
    assert not (out / "sweep.csv").exists()
    with pytest.raises(ValueError, match="resume=True"):
        jf.sweep(GRID, "ndo_pid", **kwargs)
    stamp = os.stat(out / "chunks" / "chunk_000000.npz").st_mtime_ns
    res = jf.sweep(GRID, "ndo_pid", resume=True, **kwargs)
    assert os.stat(out / "chunks" / "chunk_000000.npz").st_mtime_ns == stamp  # not recomputed
    for name, column in small.columns.items():
        np.testing.assert_array_equal(res[name], column, err_msg=name)
    text = (out / "sweep.csv").read_text().splitlines()
    assert text[0].split(",")[:3] == ["controller", "plant.tendon_stiffness", "gains.K"]
    assert len(text) == 7
    with np.load(out / "sweep.npz") as data:
        np.testing.assert_array_equal(data["mse"], small["mse"])
        assert json.loads(str(data["provenance"]))["parameters"]["fingerprint"]
    other = ["plant.tendon_stiffness=log:2:200:3", "gains.K=lin:10:101:2"]
    with pytest.raises(ValueError, match="another sweep"):
        jf.sweep(other, "ndo_pid", resume=True, **kwargs)


@pytest.mark.slow
def test_an_unstable_static_value_is_reported_and_the_rest_computed():
    res = jf.sweep(
        ["config.substeps=1,4", "plant.tendon_stiffness=2,1000"],
        "ndo_pid",
        config=CFG,
        metrics=("mse",),
    )
    status = dict(
        zip(
            zip(res["config.substeps"], res["plant.tendon_stiffness"], strict=True),
            res["status"],
            strict=True,
        )
    )
    assert status == {(1, 2.0): "ok", (1, 1000.0): "unstable", (4, 2.0): "ok", (4, 1000.0): "ok"}
    bad = res["status"] == "unstable"
    assert np.isnan(res["mse"][bad]).all() and np.isfinite(res["mse"][~bad]).all()
    plant = jf.plants.finger()._replace(tendon_stiffness=jax.numpy.full(1, 1000.0))
    with pytest.raises(ValueError, match=f"substeps >= {res['stable_substeps'][bad][0]} "):
        CFG.replace(substeps=1).resolve(plant)
    assert res["stable_substeps"][bad][0] > 1 and (res["stable_substeps"][~bad] == 0).all()
    assert res.n_programs == 2


@pytest.mark.slow
def test_diverged_points_are_rows_with_their_time():
    # A derivative gain far past the sampled loop's limit on an unlimited actuator blows up.
    plant = jf.plants.finger()._replace(torque_limit=jax.numpy.full(1, 1e6))
    res = jf.sweep(
        ["gains.kd=2,2e4"],
        "ndo_pid",
        plant=plant,
        config=jf.SimConfig(t_final=0.2),
        metrics=("mse", "peak_torque"),
    )
    div = res["diverged"]
    assert list(div) == [False, True]
    assert res["status"][1] == "diverged" and 0 < res["t_diverged"][1] <= 0.2
    assert np.isinf(res["mse"][1]) and np.isfinite(res["mse"][0])
    assert res["t_diverged"][0] == np.inf


# --- the command line ----------------------------------------------------------------------


def test_cli_bad_axis_is_one_line_exit_2_and_touches_no_file(tmp_path, capsys):
    from jaxfinger.cli import main

    out = tmp_path / "never"
    for argv in (
        ["--axis", "plant.stiffness=1,2"],
        ["--axis", "gains.K=log:0:10:3"],
        ["--axis", "config.dt=0.001,0"],
        ["--axis", "gains.K=1,2", "--sample", "sobol"],
        ["--axis", "gains.K=1,2", "--metric", "rmse"],
    ):
        assert main(["sweep", *argv, "--out", str(out), "--controller", "ndo_pid"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("jaxfinger: error: ") and err.count("\n") == 1, err
    assert not out.exists()


@pytest.mark.slow
def test_cli_sweep_writes_table_and_figure_and_resumes(tmp_path, capsys):
    from jaxfinger.cli import main

    out = tmp_path / "maps"
    argv = [
        "sweep",
        "--controller",
        "ndo_pid",
        "--controller",
        "ndo_erlsmc",
        "--axis",
        "plant.tendon_stiffness=log:2:200:3",
        "--axis",
        "gains.K=lin:10:100:2",
        "--metric",
        "mse",
        "--metric",
        "max_error",
        "--t-final",
        str(T_FINAL),
        "--chunk-size",
        "4",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "12 rows" in printed and "12 ok" in printed
    png = (out / "sweep.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    table = (out / "sweep.csv").read_text()
    header = table.splitlines()[0].split(",")
    assert header == [
        "controller",
        "plant.tendon_stiffness",
        "gains.K",
        "mse",
        "max_error",
        "diverged",
        "t_diverged",
        "substeps",
        "status",
        "stable_substeps",
    ]
    assert main(argv) == 2  # the folder holds this sweep: continuing needs --resume
    assert "--resume" in capsys.readouterr().err
    os.remove(out / "chunks" / "chunk_000001.npz")  # as if killed during the second chunk
    assert main([*argv, "--resume"]) == 0
    assert (out / "sweep.csv").read_text() == table
    line = jf.sweep(["config.integrator=rk4,euler"], "ndo_pid", config=CFG, metrics=("mse",))
    from jaxfinger.plotting import maps

    assert maps.plot_sweep(line, "mse", tmp_path / "line.png").endswith("line.png")


# --- sensitivities -------------------------------------------------------------------------


@pytest.mark.slow
def test_sensitivity_matches_finite_differences_on_a_smooth_law(tmp_path):
    from jaxfinger.scale import sensitivity as sens_mod

    cfg = jf.SimConfig(t_final=0.1)
    rep = jf.sensitivity("ndo_pid", config=cfg, objective="ise")
    assert "plant.tendon_stiffness" in rep.names and "scenario.inertia_scale" in rep.names
    assert "scenario.disturbance.noise_std" in rep.names and len(rep.names) == 36
    assert all(m == "autodiff" for m in rep.method) and rep.trusted.all()
    normalised = lambda g: g * rep.scale / rep.cost  # noqa: E731
    np.testing.assert_allclose(normalised(rep.autodiff), normalised(rep.central), atol=1e-6)
    moved = [n for n, g in zip(rep.names, rep.autodiff, strict=True) if abs(g) > 0]
    assert {"plant.jbar", "plant.mass", "scenario.inertia_scale"} <= set(moved)
    # The same point again: one compiled gradient, no retrace.
    grad, _ = sens_mod._programs(
        jf.controllers.get("ndo_pid"), cfg.resolve(jf.plants.finger()), jf.Objective("ise")
    )
    jf.sensitivity(
        "ndo_pid", config=cfg, objective="ise", gains=jf.controllers.get("ndo_pid").gains(kp=60.0)
    )
    assert grad._cache_size() == 1
    assert "plant.jbar" in rep.table()
    from jaxfinger.plotting import maps

    assert maps.plot_tornado(rep, tmp_path / "tornado.png").endswith(".png")


def test_sensitivity_rejects_bad_steps():
    with pytest.raises(ValueError, match="rel_step < smooth"):
        jf.sensitivity("ndo_pid", config=jf.SimConfig(t_final=0.1), rel_step=0.1, smooth=0.05)


@pytest.mark.slow
def test_two_devices_give_the_table_of_one(small, tmp_path):
    import subprocess
    import sys

    script = (
        "import jax, numpy as np, jaxfinger as jf\n"
        "assert len(jax.local_devices()) == 2\n"
        f"res = jf.sweep({GRID!r}, 'ndo_pid', config=jf.SimConfig(t_final={T_FINAL}),\n"
        "               metrics=('mse', 'paper', 'peak_torque'), chunk_size=2)\n"
        f"np.savez({str(tmp_path / 'two.npz')!r}, mse=res['mse'], paper=res['paper'])\n"
    )
    env = {
        **os.environ,
        "JAX_ENABLE_X64": "1",
        "JAX_PLATFORMS": "cpu",
        "XLA_FLAGS": "--xla_force_host_platform_device_count=2",
    }
    subprocess.run([sys.executable, "-c", script], env=env, check=True, timeout=600)
    with np.load(tmp_path / "two.npz") as two:
        np.testing.assert_allclose(two["mse"], small["mse"], rtol=1e-12)
        np.testing.assert_allclose(two["paper"], small["paper"], rtol=1e-12)
