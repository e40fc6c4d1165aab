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
    # Stiffness 2, 20 and 200 N m/rad: 1, 2 and 6 substeps at 1 ms, one program each.
    assert sorted(set(small["substeps"].tolist())) == [1, 2, 6] and small.n_programs == 3
    programs = [k for k in sweep_mod._TRACES if k[0] == "ndo_pid" and k[1].t_final == T_FINAL]
    traced = {k: sweep_mod._TRACES[k] for k in programs}
    assert len(programs) == 3 and set(traced.values()) == {1}  # three chunks, one trace each
    again = jf.sweep(
        ["plant.tendon_stiffness=log:2:200:3", "gains.K=lin:20:90:2"],  # new gains, same programs
        "ndo_pid",
        config=CFG,
        metrics=("mse", "paper", "peak_torque"),
        chunk_size=2,  # the same chunk shape: a new chunk size is a new program
    )
    assert {k: sweep_mod._TRACES[k] for k in programs} == traced
    assert np.all(np.isfinite(again["mse"]))


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_a_sweep_point_equals_a_single_evaluation_at_its_defaults():
    """Automatic substeps: each point runs at its own plant's count, as simulate and make_cost."""
    ctrl = jf.controllers.get("ndo_pid")
    res = jf.sweep(
        ["plant.tendon_stiffness=2,200", "gains.K=10,100"],
        ctrl,
        config=CFG,
        metrics=("mse", "peak_torque"),
        show_progress=False,
    )
    assert sorted(set(res["substeps"].tolist())) == [1, 6]  # two counts, not the map's largest
    for i in range(len(res)):
        plant = jf.plants.finger()._replace(
            tendon_stiffness=jax.numpy.full(1, res["plant.tendon_stiffness"][i])
        )
        gains = ctrl.gains(K=res["gains.K"][i])
        assert res["substeps"][i] == CFG.resolve(plant).substeps
        cost = jf.make_cost(plant, ctrl, config=CFG, objective="mse")  # its own defaults
        np.testing.assert_allclose(res["mse"][i], cost(gains), rtol=1e-12)
        traj = jf.simulate(plant, ctrl, gains, config=CFG)
        np.testing.assert_allclose(res["peak_torque"][i], np.abs(traj.tau).max(), rtol=1e-12)
    # A lighter true plant needs more substeps than the nominal one: both resolve for it.
    res = jf.sweep(["scenario.inertia_scale=0.8,1.2"], ctrl, config=CFG, metrics=("mse",))
    assert res["substeps"].tolist() == [2, 1]
    for i, scale in enumerate(res["scenario.inertia_scale"]):
        scen = jf.scenarios.nominal()._replace(inertia_scale=scale)
        cost = jf.make_cost(jf.plants.finger(), ctrl, scen, config=CFG, objective="mse")
        assert cost.config.substeps == res["substeps"][i]
        np.testing.assert_allclose(res["mse"][i], cost(ctrl.default_gains), rtol=1e-12)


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


# --- issue 25: refused up front, one line, nothing written ------------------------------------

K_AXIS = ["gains.K=lin:10:100:2"]


def _refused(exc, match, *args, out=None, **kwargs):
    with pytest.raises(exc, match=match) as info:
        jf.sweep(*args, out=out, **kwargs)
    assert "\n" not in str(info.value)
    if out is not None:
        assert not os.path.exists(os.path.join(out, "spec.json"))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(seed=-1), r"seed must be an integer in \[0, 2\*\*32"),
        (dict(sample="random", n=2.5), "n must be an integer >= 1"),
        (dict(sample="random", n=0), "n must be an integer >= 1"),
        (dict(resume=True), "resume=True needs out"),
        (dict(out=""), "out must be a folder path"),
        (dict(controllers=None), "controllers must be a name"),
    ],
)
def test_bad_options_are_refused_naming_them(kwargs, match):
    kwargs = {"controllers": "ndo_pid", "config": CFG, **kwargs}
    _refused((ValueError, TypeError), match, K_AXIS, **kwargs)


def test_none_and_non_numbers_as_axis_values_are_refused():
    for values in ([None, 2.0], None, ["a", 1]):
        with pytest.raises(ValueError, match="axis 'gains.K'"):
            jf.sweep({"gains.K": values}, "ndo_pid", config=CFG)
    with pytest.raises(ValueError, match="axes must be"):
        jf.sweep(None, "ndo_pid", config=CFG)
    with pytest.raises(ValueError, match="ndo_pid gain kp must be a number"):
        jf.sweep(K_AXIS, "ndo_pid", gains={"ndo_pid": {"kp": None}}, config=CFG)


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_a_config_value_that_means_nothing_for_the_plant_is_an_error_not_instability():
    tendon = jf.plants.get("finger_tendon")
    for axes in (["config.model=rigid", "config.substeps=4"], ["config.model=rigid"]):
        _refused(ValueError, "'rigid' has no meaning for a tendon plant", axes, "ndo_pid",
                 plant=tendon, config=CFG)  # fmt: skip
    _refused(ValueError, "config.model='rigid' has no meaning", K_AXIS, "ndo_pid", plant=tendon,
             config=CFG.replace(model="rigid"))  # fmt: skip
    liu = jf.plants.get("liu")
    _refused(ValueError, "'flexible' needs a finite tendon_stiffness",
             ["config.model=flexible,rigid"], "ndo_pid", plant=liu, config=CFG)  # fmt: skip


def test_the_base_scenario_and_plant_are_checked_against_the_base_config(tmp_path):
    noisy = jf.scenarios.gaussian_noise()
    cfg = jf.SimConfig(t_final=0.06, dt=0.003)
    _refused(ValueError, "noise_hold=0.1 s must be a whole multiple", K_AXIS, "ndo_pid",
             scenario=noisy, config=cfg, out=str(tmp_path / "a"))  # fmt: skip
    _refused(ValueError, "axis 'config.dt'.*whole multiple", ["config.dt=0.001,0.003"], "ndo_pid",
             scenario=noisy, config=CFG)  # fmt: skip
    negative = noisy._replace(disturbance=noisy.disturbance._replace(noise_std=-0.1))
    _refused(ValueError, "noise_std must be >= 0", K_AXIS, "ndo_pid", scenario=negative,
             config=CFG)  # fmt: skip
    nan = noisy._replace(initial_error=float("nan"))
    _refused(ValueError, "initial_error must be finite", K_AXIS, "ndo_pid", scenario=nan,
             config=CFG)  # fmt: skip
    bad = jf.plants.finger()._replace(link_inertia=jax.numpy.asarray([np.inf]))
    _refused(ValueError, "plant.link_inertia must be finite", K_AXIS, "ndo_pid", plant=bad,
             config=CFG)  # fmt: skip
    # A hold that is a whole number of periods in float32 storage (0.1 s / 0.1 ms) is fine.
    held = noisy._replace(disturbance=noisy.disturbance._replace(noise_hold=np.float32(0.1)))
    jf.scenarios.check(held, 1e-4)


def test_a_huge_grid_or_sample_is_refused_with_its_size_before_allocating():
    axes = ["gains.K=lin:1:10:100000", "gains.k1=lin:1:10:100000"]
    _refused(ValueError, "10,000,000,000 rows", axes, "ndo_nftsm", config=CFG)
    _refused(ValueError, "200,000,000,000 rows", ["gains.K=lin:1:10:3"], ["ndo_nftsm", "ndo_pid"],
             sample="random", n=10**11, config=CFG)  # fmt: skip


def _other_command(folder, command):
    from jaxfinger.io import manifest

    os.makedirs(folder)
    manifest.finish(folder, command, [])


def test_results_folders_of_other_commands_and_foreign_tables_are_refused(tmp_path):
    for command in ("tune", "reproduce"):
        folder = tmp_path / command
        _other_command(str(folder), command)
        _refused(ValueError, f"results of `jaxfinger {command}`", K_AXIS, "ndo_pid", config=CFG,
                 out=str(folder))  # fmt: skip
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "sweep.csv").write_text("mine\n")
    _refused(ValueError, "holds sweep.csv but no spec.json", K_AXIS, "ndo_pid", config=CFG,
             out=str(foreign))  # fmt: skip
    assert (foreign / "sweep.csv").read_text() == "mine\n"
    # A sweep's folder is then refused by tune (it knows its command).
    from jaxfinger.io import manifest

    out = tmp_path / "swept"
    jf.sweep(K_AXIS, "ndo_pid", config=CFG, out=str(out))
    assert manifest.read(out)["command"] == "sweep"
    assert manifest.read(out)["status"] == "complete"
    with pytest.raises(ValueError, match="results of `jaxfinger sweep`"):
        manifest.claim(out, "tune")


@pytest.mark.parametrize("content", [b"{not json", b"\xff\xfe\x00binary", b"[]", b""])
def test_a_damaged_spec_is_named(tmp_path, content):
    out = tmp_path / "run"
    jf.sweep(K_AXIS, "ndo_pid", config=CFG, out=str(out))
    (out / "spec.json").write_bytes(content)
    with pytest.raises(ValueError, match=r"spec.json is damaged") as info:
        jf.sweep(K_AXIS, "ndo_pid", config=CFG, out=str(out), resume=True)
    assert "\n" not in str(info.value)


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_chunks_carry_their_rows_a_copied_chunk_is_refused_a_damaged_one_recomputed(tmp_path):
    out = tmp_path / "run"
    kwargs = dict(config=CFG, metrics=("mse",), chunk_size=2, out=str(out))
    first = jf.sweep(GRID, "ndo_pid", **kwargs)
    chunks = out / "chunks"
    names = sorted(os.listdir(chunks))
    assert len(names) == 3
    original = (chunks / names[1]).read_bytes()
    (chunks / names[1]).write_bytes((chunks / names[0]).read_bytes())  # copied over another
    with pytest.raises(ValueError, match="holds other rows than its name says") as info:
        jf.sweep(GRID, "ndo_pid", resume=True, **kwargs)
    assert names[1] in str(info.value) and "\n" not in str(info.value)
    for damage in (original[: len(original) // 2], b"", original[:100] + b"\x00" + original[101:]):
        (chunks / names[1]).write_bytes(damage)
        res = jf.sweep(GRID, "ndo_pid", resume=True, **kwargs)
        np.testing.assert_array_equal(res["mse"], first["mse"])


def test_cli_sweep_refuses_an_empty_out_and_a_liu_model_axis(tmp_path, capsys, monkeypatch):
    from jaxfinger.cli import main

    monkeypatch.chdir(tmp_path)
    base = ["sweep", "--quiet", "--t-final", str(T_FINAL), "--controller", "ndo_pid"]
    assert main([*base, "--axis", "gains.K=1,2", "--out", ""]) == 2
    assert "--out must be a folder path" in capsys.readouterr().err
    argv = [*base, "--plant", "liu", "--axis", "config.model=flexible,rigid", "--out", "o"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "config.model='flexible'" in err and "infs or NaNs" not in err
    assert os.listdir(tmp_path) == []
