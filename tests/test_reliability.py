"""Nothing a user types, resumes or interrupts gives a wrong result, a traceback or a stale file.

Issue 11: fingerprinted checkpoints, damaged checkpoint files, numeric ranges, failures reported
as failures, output folders (manifests, --force), signals, the compilation cache, README blocks.
"""

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import cli, tuning
from jaxfinger.io import checkpoint, fingerprint
from jaxfinger.optim import pso

T = 0.3  # s, as in test_tuning (compilations shared)
NFTSM = jf.controllers.get("ndo_nftsm")
SMALL = dict(n_particles=4, n_iterations=3, refine_steps=2, checkpoint_every=1)


def _cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli.main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def _one_line_error(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert lines and lines[-1].startswith("jaxfinger: error: "), stderr
    assert "Traceback" not in stderr, stderr
    return lines[-1]


# --- fingerprints -------------------------------------------------------------------------------


def test_digest_tells_data_shapes_dtypes_and_settings_apart():
    a = {"x": np.zeros(3), "k": "paper"}
    assert fingerprint.digest(a) == fingerprint.digest({"k": "paper", "x": np.zeros(3)})
    assert fingerprint.digest(a) != fingerprint.digest({"x": np.zeros(4), "k": "paper"})
    assert fingerprint.digest(a) != fingerprint.digest({"x": np.zeros(3, np.float32), "k": "paper"})
    assert fingerprint.digest(a) != fingerprint.digest({"x": np.zeros(3), "k": "mse"})
    b = np.zeros(3)
    b[1] = 1e-300
    assert fingerprint.digest(a) != fingerprint.digest({"x": b, "k": "paper"})
    plant = jf.plants.finger()
    assert fingerprint.digest(plant) == fingerprint.digest(jf.plants.finger())
    assert fingerprint.digest(plant) != fingerprint.digest(plant._replace(mass=plant.mass * 1.01))
    assert fingerprint.digest(jax.random.key(1)) != fingerprint.digest(jax.random.key(2))
    diff = fingerprint.differences({"a": "1", "b": "2"}, {"a": "1", "b": "3"})
    assert diff == ["b: checkpoint 2 vs now 3"]


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A finished small tune with checkpoints (PSO and refinement), and its settings."""
    folder = tmp_path_factory.mktemp("tune_ckpt")
    plant, scen = jf.plants.finger(), jf.scenarios.gaussian_noise(seed=0)
    kwargs = dict(key=jax.random.PRNGKey(0), t_final=T, checkpoint_dir=folder, **SMALL)
    res = tuning.tune(plant, NFTSM, scen, **kwargs)
    return {"res": res, "plant": plant, "scen": scen, "kwargs": kwargs, "folder": folder}


@pytest.mark.parametrize(
    "change, component",
    [
        (dict(t_final=0.4), "config"),
        (dict(scen_seed=1), "batch"),
        (dict(objective="mse"), "objective"),
        (dict(plant_mass=1.1), "plant"),
        (dict(learning_rate=0.2), "refine"),  # tune's default is 5e-2
        (dict(aggregate="worst"), "objective"),
        (dict(controller="ndo_nftsm_tanh"), "controller"),
    ],
)
@pytest.mark.slow
def test_resume_of_another_problem_names_what_differs(finished_run, change, component):
    plant, scen, kwargs = finished_run["plant"], finished_run["scen"], dict(finished_run["kwargs"])
    ctrl = NFTSM
    if "scen_seed" in change:
        scen = jf.scenarios.gaussian_noise(seed=change.pop("scen_seed"))
    if "plant_mass" in change:
        plant = plant._replace(mass=plant.mass * change.pop("plant_mass"))
    if "controller" in change:
        change.pop("controller")
        ctrl = jf.controllers.get("ndo_nftsm", surface="tanh")
    kwargs.update(change)
    with pytest.raises(ValueError, match=rf"\b{component}: checkpoint \w+ vs now \w+") as info:
        tuning.tune(plant, ctrl, scen, resume=True, **kwargs)
    assert "\n" not in str(info.value)
    assert "remove the file" in str(info.value)


@pytest.mark.slow
def test_resume_with_the_same_settings_is_the_uninterrupted_run(finished_run, tmp_path):
    plant, scen, kwargs = finished_run["plant"], finished_run["scen"], dict(finished_run["kwargs"])
    kwargs["checkpoint_dir"] = tmp_path

    def interrupt(stage, k):
        if (stage, k) == ("pso", 2):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tuning.tune(plant, NFTSM, scen, callback=interrupt, **kwargs)
    res = tuning.tune(plant, NFTSM, scen, resume=True, **kwargs)
    ref = finished_run["res"]
    np.testing.assert_array_equal(res.pso_result.best_position, ref.pso_result.best_position)
    np.testing.assert_array_equal(
        res.pso_result.history.positions, ref.pso_result.history.positions
    )
    np.testing.assert_array_equal(res.refine_result.x, ref.refine_result.x)
    assert res.cost.train == ref.cost.train and res.fingerprint == ref.fingerprint
    meta = checkpoint.load_metadata(tmp_path / "pso.npz")
    assert set(meta["fingerprint"]) >= {"plant", "batch", "objective", "config", "controller"}
    assert set(meta["fingerprint"]) >= {"space", "base_gains", "pso", "version"}
    assert "refine" in checkpoint.load_metadata(tmp_path / "refine.npz")["fingerprint"]


@pytest.mark.slow
def test_minimize_fingerprint_is_checked(tmp_path):
    path = tmp_path / "p.npz"
    kw = dict(key=jax.random.PRNGKey(0), n_particles=3, n_iterations=2, checkpoint_path=path)
    pso.minimize(_sphere, -np.ones(2), np.ones(2), fingerprint={"data": "aaa"}, **kw)
    with pytest.raises(ValueError, match="data: checkpoint aaa vs now bbb"):
        pso.minimize(
            _sphere, -np.ones(2), np.ones(2), fingerprint={"data": "bbb"}, resume=True, **kw
        )
    res = pso.minimize(
        _sphere, -np.ones(2), np.ones(2), fingerprint={"data": "aaa"}, resume=True, **kw
    )
    assert res.n_iterations_run == 2


def _sphere(x):
    return jnp.sum(x**2)


# --- damaged or misplaced checkpoint files ------------------------------------------------------


def _good_checkpoint(path):
    checkpoint.save(path, {"x": jnp.arange(50.0)}, metadata={"iteration": 3})
    return path


def _truncate(p):
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def _empty(p):
    p.write_bytes(b"")


def _flip_in_data(p):
    data = bytearray(p.read_bytes())
    i = data.find(np.arange(50.0)[7:8].tobytes())  # a byte inside leaf_0's array
    assert i > 0
    data[i] ^= 0x40
    p.write_bytes(bytes(data))


def _flip_in_header(p):
    data = bytearray(p.read_bytes())
    i = data.find("jaxfinger.checkpoint".encode("utf-32-le"))  # numpy stores str as UTF-32
    assert i > 0
    data[i] ^= 0x01
    p.write_bytes(bytes(data))


def _garbage(p):
    p.write_bytes(b"not a zip file at all\n" * 10)


def _folder(p):
    p.unlink()
    p.mkdir()


@pytest.mark.parametrize(
    "damage", [_truncate, _empty, _flip_in_data, _flip_in_header, _garbage, _folder]
)
def test_damaged_checkpoint_is_one_line_error_that_says_what_to_do(tmp_path, damage):
    path = _good_checkpoint(tmp_path / "c.npz")
    damage(path)
    for call in (
        lambda: checkpoint.load_metadata(path),
        lambda: checkpoint.load(path, {"x": jnp.arange(50.0)}),
    ):
        with pytest.raises(checkpoint.CheckpointError, match="remove it") as info:
            call()
        assert isinstance(info.value, ValueError) and "\n" not in str(info.value)
        assert str(path) in str(info.value)


def test_misplaced_checkpoints_fail_before_any_work(tmp_path):
    folder_in_place = tmp_path / "p.npz"
    folder_in_place.mkdir()
    kw = dict(key=jax.random.PRNGKey(0), n_particles=3, n_iterations=2)
    for resume in (False, True):
        with pytest.raises(ValueError, match="is a folder"):
            pso.minimize(_sphere, -1.0, 1.0, checkpoint_path=folder_in_place, resume=resume, **kw)
    file_in_place = tmp_path / "ckpt"
    file_in_place.write_text("x")
    with pytest.raises(ValueError, match="is a file, not a folder"):
        pso.minimize(_sphere, -1.0, 1.0, checkpoint_path=file_in_place / "p.npz", **kw)
    plant, scen = jf.plants.finger(), jf.scenarios.gaussian_noise(seed=0)
    with pytest.raises(ValueError, match="is a file, not a folder"):
        tuning.tune(
            plant,
            NFTSM,
            scen,
            key=jax.random.PRNGKey(0),
            t_final=T,
            checkpoint_dir=file_in_place,
            resume=True,
        )


@pytest.mark.parametrize("damage", [_truncate, _empty, _flip_in_data, _folder])
@pytest.mark.slow
def test_cli_tune_resume_of_a_damaged_checkpoint(tmp_path, damage):
    out = tmp_path / "out"
    (out / "checkpoints").mkdir(parents=True)
    path = _good_checkpoint(out / "checkpoints" / "pso.npz")
    damage(path)
    rc, _, err = _cli(
        "tune",
        "--controller",
        "ndo_pid",
        "--t-final",
        str(T),
        "--particles",
        "3",
        "--iterations",
        "2",
        "--out",
        str(out),
        "--resume",
        "--quiet",
    )
    line = _one_line_error(err)
    assert rc == 2 and "pso.npz" in line and "remove it" in line
    assert not (out / "best_gains.json").exists()


def test_cli_tune_checkpoints_folder_is_a_file(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "checkpoints").write_text("x")
    rc, _, err = _cli(
        "tune",
        "--controller",
        "ndo_pid",
        "--t-final",
        str(T),
        "--out",
        str(out),
        "--resume",
        "--quiet",
    )
    assert rc == 2 and "is a file, not a folder" in _one_line_error(err)


@pytest.mark.slow
def test_cli_tune_resume_with_another_horizon_is_one_line_exit_2(tmp_path):
    out = str(tmp_path / "out")
    args = [
        "tune",
        "--controller",
        "ndo_pid",
        "--particles",
        "3",
        "--iterations",
        "2",
        "--out",
        out,
        "--quiet",
    ]
    rc, _, err = _cli(*args, "--t-final", str(T))
    assert rc == 0, err
    for extra, component in (
        (["--t-final", "0.4"], "config"),
        (["--seed", "1"], "batch"),
        (["--objective", "mse"], "objective"),
        (["--plant", "liu"], "plant"),
    ):
        rc, _, err = _cli(*args, "--t-final", str(T), *extra, "--resume")
        args_line = _one_line_error(err)
        assert rc == 2 and f"{component}: checkpoint" in args_line, (extra, err)
    rc, _, err = _cli(*args, "--t-final", str(T), "--resume")
    assert rc == 0, err


# --- numbers ------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [-1, 2**32, 2**40, 2**63, 2**64, True, 1.5])
def test_seeds_outside_what_a_key_holds_are_refused(seed):
    with pytest.raises(ValueError, match=r"seed must be an integer in \[0, 2\*\*32"):
        jf.scenarios.gaussian_noise(seed=seed)
    assert jf.scenarios.gaussian_noise(seed=2**32 - 1).key.tolist() == [0, 2**32 - 1]


@pytest.mark.parametrize("command", ["simulate", "tune", "reproduce"])
@pytest.mark.parametrize("seed", ["-1", str(2**32), str(2**63), str(2**64)])
def test_cli_seeds_same_message_in_every_subcommand(tmp_path, command, seed):
    extra = {
        "simulate": ["--out", str(tmp_path / "a.npz")],
        "tune": ["--controller", "ndo_pid", "--out", str(tmp_path / "t")],
        "reproduce": ["--quick", "--out", str(tmp_path / "r")],
    }[command]
    rc, out, err = _cli(command, "--seed", seed, *extra)
    line = _one_line_error(err)
    assert rc == 2 and "--seed must be an integer in [0, 2**32" in line and out == ""
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_cli_seed_range_covers_every_seed_of_the_run(tmp_path):
    rc, _, err = _cli(
        "reproduce", "--seed", str(2**32 - 2), "--seeds", "3", "--out", str(tmp_path / "r")
    )
    assert rc == 2 and "--seed + --seeds - 1" in _one_line_error(err)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--t-final", "1e9"], "int32 step counter"),
        (["--t-final", "1e300"], "int32 step counter"),
        (["--t-final", "1e5"], "GB of memory"),
        (["--t-final", "inf"], "--t-final must be a finite number"),
        (["--gains", '{"k1": [20, 30]}', "--t-final", "0.1"], "gain k1 has shape (2,)"),
        (["--gains", '{"k1": [[20], [30]]}', "--t-final", "0.1"], "gain k1 has shape (2, 1)"),
        (["--gains", '{"k1": []}', "--t-final", "0.1"], "gain 'k1'"),
    ],
)
def test_cli_simulate_numbers_are_checked_before_any_work(tmp_path, argv, needle):
    rc, out, err = _cli("simulate", *argv, "--out", str(tmp_path / "a.npz"))
    assert rc == 2 and needle in _one_line_error(err), err
    assert list(tmp_path.iterdir()) == []


def test_gain_shapes_against_the_plant():
    plant = jf.plants.finger()  # one joint
    with pytest.raises(ValueError, match=r"gain k1 has shape \(2,\); expected \(\) or \(1,\)"):
        NFTSM.gains(k1=[1.0, 2.0], n_joints=1)
    with pytest.raises(ValueError, match=r"gain k1 has shape \(2, 2\)"):
        NFTSM.gains(k1=[[1.0, 2.0], [3.0, 4.0]])
    with pytest.raises(ValueError, match="gain k1 must be a number"):
        NFTSM.gains(k1=[1.0, [2.0]])
    loose = NFTSM.gains(k1=[1.0, 2.0])  # no plant known yet: checked where it is used
    for call in (
        lambda: jf.simulate(plant, NFTSM, loose, t_final=0.1),
        lambda: jf.make_cost(plant, NFTSM, jf.scenarios.nominal(), t_final=0.1)(loose),
        lambda: tuning.tune(
            plant,
            NFTSM,
            jf.scenarios.nominal(),
            key=jax.random.PRNGKey(0),
            base_gains=loose,
            t_final=0.1,
        ),
    ):
        with pytest.raises(ValueError, match=r"gain k1 has shape \(2,\); expected \(\) or \(1,\)"):
            call()
    assert NFTSM.gains(k1=[15.0], n_joints=1).k1.shape == (1,)


def test_sim_config_horizon_types():
    assert jf.SimConfig(t_final=np.float32(0.2), dt=1e-3).n_steps == 200
    assert jf.SimConfig(t_final=np.int64(1), dt=np.float64(1e-3)).n_steps == 1000
    for bad in (True, "1", None, float("nan"), -1.0):
        with pytest.raises(ValueError, match="t_final"):
            jf.SimConfig(t_final=bad, dt=1e-3)
    with pytest.raises(ValueError, match="int32 step counter"):
        jf.SimConfig(t_final=1e9, dt=1e-3)


# --- failure is failure -------------------------------------------------------------------------


@pytest.mark.slow
def test_pso_on_nan_everywhere_warns_and_reports_inf():
    with pytest.warns(RuntimeWarning, match="no finite fitness"):
        res = pso.minimize(
            lambda x: jnp.nan * jnp.sum(x),
            -np.ones(2),
            np.ones(2),
            key=jax.random.PRNGKey(0),
            swarm=pso.Swarm(n_particles=3, n_iterations=2),
        )
    assert res.best_fitness == np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a finite run does not warn
        pso.minimize(
            _sphere,
            -np.ones(2),
            np.ones(2),
            key=jax.random.PRNGKey(0),
            swarm=pso.Swarm(n_particles=3, n_iterations=2),
        )


@pytest.mark.slow
def test_x0_seeds_particle_0_and_none_changes_nothing():
    key, lo, hi = jax.random.PRNGKey(3), -np.ones(3), np.ones(3)
    plain = pso.init(key, lo, hi, 5, n_iterations=4)
    same = pso.init(key, lo, hi, 5, n_iterations=4, x0=None)
    for a, b in zip(plain, same, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    x0 = np.array([0.5, -0.25, 0.0])
    seeded = pso.init(key, lo, hi, 5, n_iterations=4, x0=x0)
    np.testing.assert_array_equal(pso.ask(seeded)[0], x0)
    np.testing.assert_array_equal(seeded.position[1:], plain.position[1:])
    # the start is a candidate: the result is never worse than f(x0)
    res = pso.minimize(_sphere, lo, hi, key=key, n_particles=2, n_iterations=1, x0=np.zeros(3))
    assert float(res.best_fitness) == 0.0
    for bad, needle in (
        (np.ones(2), "shape"),
        (np.array([2.0, 0, 0]), "inside"),
        (np.array([np.nan, 0, 0]), "finite"),
    ):
        with pytest.raises(ValueError, match=needle):
            pso.init(key, lo, hi, 5, x0=bad)
    log = pso.init(key, 1e-3, 1e1, 4, scale=np.array([True]), x0=np.array([0.5]))
    np.testing.assert_allclose(pso.ask(log)[0], [0.5], rtol=1e-12)


@pytest.mark.slow
def test_tune_never_returns_worse_than_the_start():
    plant, scen = jf.plants.finger(), jf.scenarios.gaussian_noise(seed=0)
    res = tuning.tune(
        plant, NFTSM, scen, key=jax.random.PRNGKey(0), n_particles=2, n_iterations=1, t_final=T
    )
    assert res.cost.train <= res.cost_start
    assert res.cost_start == pytest.approx(res.cost_default_gains)
    np.testing.assert_allclose(
        res.pso_result.history.positions[0, 0],
        tuning.from_gains(res.space, NFTSM.default_gains),
        rtol=1e-12,
    )


def _diverging(monkeypatch):
    from jaxfinger.sim import scenarios

    def huge_step(**kwargs):
        return scenarios.step_disturbance(value=-1e6, **kwargs)

    monkeypatch.setitem(scenarios.PRESETS, "step_disturbance", huge_step)


@pytest.mark.slow
def test_cli_tune_where_everything_diverges_fails(tmp_path, monkeypatch):
    _diverging(monkeypatch)
    out = tmp_path / "t"
    rc, stdout, err = _cli(
        "tune",
        "--controller",
        "ndo_pid",
        "--scenario",
        "step_disturbance",
        "--particles",
        "3",
        "--iterations",
        "2",
        "--t-final",
        str(T),
        "--out",
        str(out),
        "--quiet",
    )
    line = _one_line_error(err)
    assert rc == 1 and "no finite cost" in line and "no best_gains.json" in line
    assert not (out / "best_gains.json").exists() and not (out / "tune_provenance.json").exists()
    assert json.loads((out / "manifest.json").read_text())["status"] == "failed"


@pytest.mark.slow
def test_empty_metric_windows_are_errors():
    plant = jf.plants.finger()
    traj = jf.simulate(plant, NFTSM, None, t_final=0.2)
    with pytest.raises(ValueError, match="window|t_start|t_end"):
        jf.metrics.mse(traj, t_start=1.0, t_end=0.5)
    with pytest.raises(ValueError, match="window"):
        jf.Objective(window=(5.0, 1.0))
    with pytest.raises(ValueError, match="window|t_final"):
        jf.make_cost(
            plant,
            NFTSM,
            jf.scenarios.nominal(),
            t_final=0.2,
            objective=jf.Objective(window=(1.0, None)),
        )(NFTSM.default_gains)


# --- output folders -----------------------------------------------------------------------------


def _sha256(path):
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


TINY_TUNE = [
    "tune",
    "--controller",
    "ndo_pid",
    "--particles",
    "2",
    "--iterations",
    "1",
    "--t-final",
    str(T),
    "--quiet",
]


@pytest.mark.slow
def test_tune_folder_manifest_force_and_stale_files(tmp_path):
    out = tmp_path / "t"
    rc, _, err = _cli(*TINY_TUNE, "--refine-steps", "1", "--out", str(out))
    assert rc == 0, err
    first = json.loads((out / "manifest.json").read_text())
    assert first["status"] == "complete" and first["command"] == "tune"
    assert {
        "best_gains.json",
        "refinement.png",
        "refine_history.csv",
        "checkpoints/refine.npz",
        "tune_provenance.json",
    } <= set(first["files"])
    for name, entry in first["files"].items():
        assert entry["bytes"] == (out / name).stat().st_size
        assert entry["sha256"] == _sha256(out / name)
    (out / "notes.txt").write_text("mine")
    rc, _, err = _cli(*TINY_TUNE, "--out", str(out))  # a result set is there: refuse
    assert rc == 2 and "--force" in _one_line_error(err)
    rc, _, err = _cli(*TINY_TUNE, "--out", str(out), "--force")
    assert rc == 0, err
    second = json.loads((out / "manifest.json").read_text())
    for stale in ("refinement.png", "refine_history.csv", "checkpoints/refine.npz"):
        assert not (out / stale).exists() and stale not in second["files"]
    assert (out / "notes.txt").read_text() == "mine"  # never touched
    rc, _, err = _cli("reproduce", "--quick", "--out", str(out), "--force")
    assert rc == 2 and "jaxfinger tune" in _one_line_error(err)


def test_tune_force_and_resume_exclude_each_other(tmp_path):
    rc, _, err = _cli(*TINY_TUNE, "--out", str(tmp_path / "t"), "--force", "--resume")
    assert rc == 2 and "exclude" in _one_line_error(err)


def test_tune_refuses_an_old_result_set_without_manifest(tmp_path):
    out = tmp_path / "t"
    out.mkdir()
    (out / "best_gains.json").write_text("{}")
    rc, _, err = _cli(*TINY_TUNE, "--out", str(out))
    assert rc == 2 and "--force" in _one_line_error(err)
    assert sorted(p.name for p in out.iterdir()) == ["best_gains.json"]


def test_interrupted_reproduce_leaves_a_partial_manifest_and_no_provenance(tmp_path, monkeypatch):
    from jaxfinger import paper

    out = tmp_path / "r"
    out.mkdir()
    (out / "manifest.json").write_text(
        json.dumps(
            {
                "format": "jaxfinger.manifest/1",
                "command": "reproduce",
                "status": "complete",
                "files": {"provenance.json": {}, "fig05_pso_fitness.png": {}, "../outside.txt": {}},
            }
        )
    )
    for name in ("provenance.json", "fig05_pso_fitness.png", "fig07_tracking.png"):
        (out / name).write_text("old")
    (tmp_path / "outside.txt").write_text("not ours")

    def interrupted(out_dir, s, *, command, pso, written, equal_effort=None):
        path = os.path.join(out_dir, "fig07_tracking.png")
        with open(path, "w") as fh:
            fh.write("new")
        written.append(path)
        raise KeyboardInterrupt

    monkeypatch.setattr(paper, "reproduce", interrupted)
    rc, _, err = _cli("reproduce", "--quick", "--out", str(out))
    assert rc == 2 and "--force" in _one_line_error(err)
    rc, _, err = _cli("reproduce", "--quick", "--out", str(out), "--force")
    assert rc == 130 and err.strip().splitlines()[-1] == "jaxfinger: interrupted"
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "partial" and list(m["files"]) == ["fig07_tracking.png"]
    assert not (out / "provenance.json").exists()  # stale provenance removed, none written
    assert not (out / "fig05_pso_fitness.png").exists()  # stale output of the last run removed
    assert (tmp_path / "outside.txt").read_text() == "not ours"  # outside the folder: untouched


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--out", "run.csv"], "--out must name a .npz file"),
        (["--out", "a.npz", "--plot", "p.txt"], "--plot must name a .png"),
        (["--out", "a.npz", "--plot", "a.npz"], "--plot must name"),
    ],
)
def test_simulate_formats_are_checked_before_any_work(tmp_path, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    rc, _, err = _cli("simulate", "--t-final", "0.1", *argv)
    assert rc == 2 and needle in _one_line_error(err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_simulate_does_not_overwrite_without_force(tmp_path):
    out = tmp_path / "a.npz"
    out.write_bytes(b"precious")
    rc, _, err = _cli("simulate", "--t-final", "0.1", "--out", str(out))
    assert rc == 2 and "--force" in _one_line_error(err) and out.read_bytes() == b"precious"
    rc, _, err = _cli("simulate", "--t-final", "0.1", "--out", str(out), "--force")
    assert rc == 0, err
    with np.load(out) as z:
        assert z["q"].shape[0] == 100


# --- signals ------------------------------------------------------------------------------------


def _spawn(*argv, cwd):
    env = {**os.environ, "JAXFINGER_NO_CACHE": "1", "PYTHONUNBUFFERED": "1"}
    # Children of a background job inherit an ignored SIGINT; a user's shell does not. The
    # wrapper restores it (a `preexec_fn` would fork a multithreaded JAX process).
    launch = (
        "import signal, sys, runpy; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "sys.argv[0] = 'jaxfinger'; runpy.run_module('jaxfinger', run_name='__main__')"
    )
    return subprocess.Popen(
        [sys.executable, "-c", launch, *argv],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(proc, text, timeout=120.0):
    """Read stderr lines until one contains `text`; returns what was read."""
    seen, t_end = [], time.monotonic() + timeout
    while time.monotonic() < t_end:
        line = proc.stderr.readline()
        if not line:
            break
        seen.append(line)
        if text in line:
            return "".join(seen)
    proc.kill()
    proc.wait()
    raise AssertionError(f"never saw {text!r}: {''.join(seen)[-2000:]}")


def _finish(proc, timeout=60):
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out, err


@pytest.mark.slow
@pytest.mark.parametrize(
    "sig, status, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "interrupted")]
)
def test_signal_during_tune_saves_a_checkpoint(tmp_path, sig, status, word):
    args = [
        "tune",
        "--controller",
        "ndo_pid",
        "--particles",
        "4",
        "--iterations",
        "5000",
        "--t-final",
        "2",
        "--checkpoint-every",
        "10000",
        "--progress",  # stderr is a pipe here: progress only when asked
        "--out",
        "t",
    ]
    proc = _spawn(*args, cwd=tmp_path)
    _wait_for(proc, "/5000")
    proc.send_signal(sig)
    rc, out, err = _finish(proc)
    progress = ("PSO ", "tune: ")  # progress and phase lines
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(progress)]
    assert rc == status and len(lines) == 1 and word in lines[0] and "Traceback" not in err
    meta = checkpoint.load_metadata(tmp_path / "t" / "checkpoints" / "pso.npz")
    assert 1 <= meta["iteration"] < 5000  # saved on the signal, not at a cadence
    m = json.loads((tmp_path / "t" / "manifest.json").read_text())
    assert m["status"] == "partial" and "best_gains.json" not in m["files"]


@pytest.mark.slow
@pytest.mark.parametrize("delay", [1.0, "main"])
def test_ctrl_c_at_any_moment_of_simulate_is_one_line_and_130(tmp_path, delay):
    # 3000 s (3e6 steps, about 14 s here): still running 6 s in, however fast the rollout is.
    t_final = "3000" if delay == "main" else "100"
    proc = _spawn("simulate", "--t-final", t_final, "--out", "a.npz", cwd=tmp_path)
    if delay == "main":
        time.sleep(6.0)  # imports done: in compilation or the run
    else:
        time.sleep(delay)  # `import jaxfinger.cli` takes 0.3 s; JAX loads later, inside main
    proc.send_signal(signal.SIGINT)
    rc, out, err = _finish(proc)
    assert rc == 130 and err.strip().splitlines() == ["jaxfinger: interrupted"], err
    assert not (tmp_path / "a.npz").exists()


def test_a_signal_inside_an_import_is_delivered_after_the_import(tmp_path, monkeypatch):
    """A KeyboardInterrupt raised while a C extension initialises aborts the process, so
    `_Signals` defers a signal that lands inside an import until the import has finished.

    Deterministic under load and whoever started pytest: a run started in the background (`&`,
    `nohup`) inherits SIGINT ignored, which `_Signals` rightly leaves alone, so the test installs
    Python's own handler first (this was the flake: "DID NOT RAISE"); and it waits for the
    deferred signal up to 60 s instead of a fixed 2 s sleep."""
    (tmp_path / "jf_slow_module.py").write_text(
        "import os, signal, time\n"
        "os.kill(os.getpid(), signal.SIGINT)\n"
        "t0 = time.monotonic()\n"
        "while time.monotonic() - t0 < 0.2:  # the signal is re-sent every 10 ms meanwhile\n"
        "    pass\n"
        "DONE = True\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with cli._Signals() as signals, pytest.raises(KeyboardInterrupt):
            try:
                import jf_slow_module  # noqa: F401
            except KeyboardInterrupt:
                pytest.fail("the signal was raised inside the import")
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline:  # the deferred signal lands here
                time.sleep(0.01)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert sys.modules.pop("jf_slow_module").DONE and signals.received == signal.SIGINT


def test_signals_leave_an_inherited_ignored_sigint_alone():
    """`nohup` / a background job starts us with SIGINT ignored: `_Signals` keeps it so."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with cli._Signals():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


# --- the README runs as pasted ------------------------------------------------------------------

README = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "README.md")


def _python_blocks(text):
    import re

    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_readme_has_python_blocks():
    with open(README, encoding="utf-8") as fh:
        assert len(_python_blocks(fh.read())) >= 1


def _needs_missing_names(code):
    """The `jf.X` names of `code` that this jaxfinger does not have (a README written for an
    API that has not landed yet)."""
    import re

    import jaxfinger as jf

    return sorted({n for n in re.findall(r"\bjf\.([A-Za-z_]\w*)", code) if not hasattr(jf, n)})


@pytest.mark.slow
@pytest.mark.parametrize("index", range(4))
def test_every_readme_python_block_runs_as_pasted(tmp_path, index):
    """Each ```python block of README.md, pasted alone into a fresh interpreter in an empty
    folder (float32 unless the block says otherwise, as a user runs it), runs and writes only
    into folders it names."""
    with open(README, encoding="utf-8") as fh:
        blocks = _python_blocks(fh.read())
    if index >= len(blocks):
        pytest.skip(f"README has {len(blocks)} python blocks")
    code = blocks[index]
    assert not _needs_missing_names(code), f"README block {index + 1} names what jf lacks"
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    proc = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, f"README python block {index + 1}:\n{proc.stderr[-4000:]}"
    written = {p.relative_to(tmp_path).parts[0] for p in tmp_path.rglob("*")}
    assert written <= {"results"}, f"README block {index + 1} wrote {sorted(written)}"


def test_the_readme_has_the_four_everyday_blocks():
    with open(README, encoding="utf-8") as fh:
        blocks = _python_blocks(fh.read())
    assert len(blocks) == 4
    for block, needle in zip(
        blocks, ("jf.simulate(", "jf.evaluate(", "jf.tune(", "jf.sweep("), strict=True
    ):
        assert needle in block and "import jaxfinger as jf" in block, needle


def test_force_over_an_old_result_set_removes_only_its_provenance(tmp_path, monkeypatch):
    from jaxfinger import paper

    out = tmp_path / "r"
    out.mkdir()
    (out / "provenance.json").write_text(json.dumps({"environment": {"jaxfinger": "0.0.9"}}))
    (out / "fig07_tracking.png").write_text("old, unknown origin")

    def interrupted(out_dir, s, *, command, pso, written, equal_effort=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(paper, "reproduce", interrupted)
    rc, _, _ = _cli("reproduce", "--quick", "--out", str(out), "--force")
    assert rc == 130 and not (out / "provenance.json").exists()
    assert (out / "fig07_tracking.png").read_text() == "old, unknown origin"
    assert json.loads((out / "manifest.json").read_text())["status"] == "partial"
