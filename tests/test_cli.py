"""The `jaxfinger` command line: reproduce --quick (run once), simulate, and every error path."""

import contextlib
import csv
import io
import json
import math
import os
import re
import subprocess
import sys

import jax
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import cli, paper
from jaxfinger.io.provenance import as_array
from jaxfinger.paper import pso as paper_pso
from jaxfinger.paper import rules

VERDICTS = {"holds", "does not hold", "not comparable", "not run"}


def _strict_json(text):
    def reject(token):
        raise ValueError(f"non-standard JSON token {token}")

    return json.loads(text, parse_constant=reject)


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# --- reproduce --quick, run once for the whole module ------------------------------------------


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "results"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        rc = cli.main(["reproduce", "--quick", "--out", str(out), "--seed", "0"])
    return {"out": out, "rc": rc, "stdout": stdout.getvalue(), "stderr": stderr.getvalue()}


@pytest.mark.slow
def test_reproduce_exits_zero_and_writes_every_file(reproduction):
    assert reproduction["rc"] == 0, reproduction["stderr"]
    out = reproduction["out"]
    expected = [
        *paper.FIGURES,
        "tables.md",
        "claims.md",
        "provenance.json",
        "table2_inertia.csv",
        "table3_controllers.csv",
        "table_variants.csv",
        "table_disturbances.csv",
        "table_transient.csv",
    ]
    for name in expected:
        assert (out / name).is_file(), name
        assert (out / name).stat().st_size > 100, name
    # Atomic writes leave no temporary or probe files behind.
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]


@pytest.mark.slow
def test_figures_are_200_dpi_pngs(reproduction):
    from PIL import Image

    for name in paper.FIGURES:
        path = reproduction["out"] / name
        with open(path, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
        with Image.open(path) as im:
            assert im.info["dpi"] == pytest.approx((200, 200), abs=0.5)
            assert im.size[0] >= 1000 and im.size[1] >= 800  # publication size at 200 dpi


@pytest.mark.slow
def test_progress_line_per_experiment(reproduction):
    err = reproduction["stderr"]
    for name in paper.FIGURES:
        assert re.search(rf"{name[:-4]}: \d+\.\d s", err), name
    assert re.search(r"simulate NDO-NFTSM: \d+ rollouts in one compiled call, \d+\.\d s", err)
    assert "tables and claims" in err and "done in" in err


@pytest.mark.slow
def test_table2_has_three_inertias_with_finite_values(reproduction):
    rows = _csv(reproduction["out"] / "table2_inertia.csv")
    assert [float(r["inertia_scale"]) for r in rows] == [0.8, 1.0, 1.2]
    for r in rows:
        for key in ("mse_mean", "mse_std", "mae_mean", "mae_std"):
            assert math.isfinite(float(r[key])), key
        assert int(r["n_seeds"]) == 3
        assert int(r["n_diverged"]) == 0
        # MSE <= MAE^2 is impossible to violate the wrong way: mean(e^2) >= mean(|e|)^2.
        assert float(r["mse_mean"]) >= float(r["mae_mean"]) ** 2
    paper = [float(r["paper_mse"]) for r in rows]
    assert paper == [0.0523, 0.0479, 0.0446]


@pytest.mark.slow
def test_table3_has_four_controllers_with_finite_values(reproduction):
    rows = _csv(reproduction["out"] / "table3_controllers.csv")
    assert [r["controller"] for r in rows] == ["NDO-NFTSM", "NDO-ERLSMC", "NA-SMC", "NDO-PID"]
    for r in rows:
        for key in ("mse_mean", "mse_std", "mae_mean", "mae_std", "chattering_index_mean_Nm"):
            assert math.isfinite(float(r[key])) and float(r[key]) >= 0, key
        assert float(r["mse_std"]) > 0  # three different noise seeds really differ
        assert int(r["n_seeds"]) == 3
    variants = _csv(reproduction["out"] / "table_variants.csv")
    assert len(variants) == 4
    assert any("multiplies" in r["controller"] for r in variants)
    assert any("tanh" in r["controller"] for r in variants)


@pytest.mark.slow
def test_tables_md_lists_every_table_and_the_pso_placeholder(reproduction):
    text = (reproduction["out"] / "tables.md").read_text()
    for title in ("Table 2", "Table 3", "Variants", "Figs. 8-10", "Fig. 7 / Fig. 11"):
        assert title in text
    assert "PSO experiment: not run" in text
    assert "Jbar / J_liu" in text  # the scaled step is stated
    assert " ± " in text
    # Without PSO the tuned rows of Tables 2 and 3 are not run, and say so (once per table).
    assert text.count("PSO-tuned rows (NDO-NFTSM, PSO-tuned (ours)): not run (") == 2
    assert "PSO-tuned (ours) |" not in text


@pytest.mark.slow
def test_tuned_columns_absent_without_pso(reproduction):
    out = reproduction["out"]
    for name in ("table2_inertia.csv", "table3_controllers.csv"):
        header = _csv(out / name)[0].keys()
        assert not [c for c in header if c.startswith(paper.PSO_PREFIX)], name
    tuned = _strict_json((out / "provenance.json").read_text())["parameters"]["pso"]["tuned_rows"]
    assert tuned["status"].startswith("not run (") and tuned["gains"] is None


@pytest.mark.slow
def test_provenance_holds_the_parameters_actually_used(reproduction):
    record = _strict_json((reproduction["out"] / "provenance.json").read_text())
    par = record["parameters"]
    assert par["settings"]["t_final"] == 2.0
    assert par["settings"]["n_seeds"] == 3 and par["settings"]["quick"] is True
    assert record["seeds"] == [0, 1, 2]
    assert par["config"]["n_steps"] == 2000 and par["config"]["dt"] == 1e-3
    assert par["dtype"] == "float64"
    plant = jf.plants.finger()
    for field, value in plant._asdict().items():
        np.testing.assert_allclose(as_array(par["plant"][field]), np.asarray(value), rtol=1e-12)
    gains = {c["name"]: c["gains"] for c in par["controllers"] if not c["options"]}
    assert gains["ndo_nftsm"]["k2"] == 400.0 and gains["ndo_pid"]["kp"] == 50.0
    scaled = as_array(par["step_disturbance_scaled_Nm"])
    np.testing.assert_allclose(scaled, -5.0 * np.asarray(plant.jbar) * 133.0)
    env = record["environment"]
    assert env["jax"] == jax.__version__ and env["numpy"] == np.__version__
    assert env["jax_enable_x64"] is True and env["device_kind"]
    assert record["wall_times_s"]["total"] > 0
    assert set(record["verdicts"].values()) <= VERDICTS


@pytest.mark.slow
def test_claims_md_rows_and_verdicts_follow_the_tables(reproduction):
    out = reproduction["out"]
    text = (out / "claims.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ") and "**" in line]
    numbers = [r.split("|")[1].strip() for r in rows]
    for n in ("1", "2", "3", "4a", "4b", "4c", "4a'", "5", "5b", "6a", "6b"):
        assert n in numbers, n
    verdicts = dict(
        zip(numbers, [re.search(r"\*\*(.+?)\*\*", r).group(1) for r in rows], strict=True)
    )
    assert set(verdicts.values()) <= VERDICTS
    # Quick runs skip the PSO hook; the report says why.
    assert verdicts["5"] == "not run"
    assert re.search(r"PSO experiment:\*\* not run \(", text)
    assert verdicts["5b"] == "not comparable" and "3.988" in text
    assert verdicts["4a'"] == "not comparable"  # -5 N m is 5.6x the 0.9 N m torque limit
    assert "diverged" in text
    # Claim 2 is decided by the Table 3 CSV: NDO-NFTSM lowest mean MSE and MAE.
    t3 = _csv(out / "table3_controllers.csv")
    lowest = all(
        float(t3[0][k]) <= min(float(r[k]) for r in t3[1:]) for k in ("mse_mean", "mae_mean")
    )
    assert verdicts["2"] == ("holds" if lowest else "does not hold")
    # Claim 3 is decided by the Table 2 CSV and the documented ratio.
    t2 = _csv(out / "table2_inertia.csv")
    ratio = max(
        max(float(r[k]) for r in t2) / min(float(r[k]) for r in t2)
        for k in ("mse_mean", "mae_mean")
    )
    assert verdicts["3"] == ("holds" if ratio <= rules.CLAIM3_MAX_RATIO else "does not hold")
    # Claim 6a from the transient table.
    tt = _csv(out / "table_transient.csv")
    chat = [float(r["chattering_index_Nm"]) for r in tt]
    assert verdicts["6a"] == ("holds" if chat[0] <= max(chat[1:]) else "does not hold")
    # The stdout summary lists the same verdicts.
    for n, v in verdicts.items():
        assert re.search(rf"claim {re.escape(n)}\s+{v}", reproduction["stdout"]), n


@pytest.mark.slow
def test_reproduce_with_pso_adds_the_tuned_rows(tmp_path, monkeypatch):
    """`--pso` with a stand-in PSO hook (the real one is slow): the tuned rows are written."""
    hist = np.r_[np.linspace(10, 4, 12), np.full(18, 4.0)]
    fake = paper.PSOOutcome(
        {"beta": 0.02, "k1": 30.0, "K": 80.0},
        4.0,
        hist,
        hist + 1,
        np.tile([0.02, 30.0, 80.0], (30, 1)),
        ("beta", "k1", "K"),
        "stand-in",
        {},
        table1_fitness=6.0,
    )
    monkeypatch.setattr(paper_pso, "pso_for_reproduction", lambda plant, s: fake)
    out = tmp_path / "pso"
    argv = ["reproduce", "--quick", "--pso", "--t-final", "0.6", "--seeds", "2", "--out", str(out)]
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert cli.main(argv) == 0
    t2 = _csv(out / "table2_inertia.csv")
    assert [float(r["inertia_scale"]) for r in t2] == [0.8, 1.0, 1.2]
    t3 = _csv(out / "table3_controllers.csv")
    assert [r["controller"] for r in t3] == ["NDO-NFTSM", "NDO-ERLSMC", "NA-SMC", "NDO-PID"]
    for r in [*t2, t3[0]]:
        for c in ("mse_mean", "mse_std", "mae_mean", "mae_std"):
            assert math.isfinite(float(r[paper.PSO_PREFIX + c])), c
        assert int(r["pso_tuned_n_diverged"]) == 0
    assert all(r["pso_tuned_mse_mean"] == "" for r in t3[1:])
    text = (out / "tables.md").read_text()
    assert "| 1 J0, NDO-NFTSM, PSO-tuned (ours) | 0.0479 |" in text
    assert "| NDO-NFTSM, PSO-tuned (ours) | 1.44e-04 |" in text
    assert "| paper (its plant) | 0.01 | 15 | 40.205 | 3.988 |" in text
    claims = (out / "claims.md").read_text()
    assert re.search(r"Table 3 mean MSE over 2 seeds: PSO-tuned \S+ ± \S+ vs Table 1 gains", claims)
    par = _strict_json((out / "provenance.json").read_text())["parameters"]
    assert par["pso"]["tuned_rows"]["status"].startswith("run (PSO-best beta=0.02")
    assert par["pso"]["tuned_rows"]["gains"]["k1"] == 30.0
    assert (out / "table_pso.csv").is_file()
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # atomic writes


# --- simulate ----------------------------------------------------------------------------------


def test_simulate_list_prints_every_name(capsys):
    assert cli.main(["simulate", "--list"]) == 0
    out = capsys.readouterr().out
    for name in [*jf.plants.PRESETS, *jf.controllers.NAMES, *jf.scenarios.PRESETS]:
        assert name in out
    assert "surface=sig|tanh" in out and "adaptation=divide|multiply" in out
    assert "k2 = 400" in out


@pytest.mark.slow
def test_simulate_round_trip(tmp_path, capsys):
    out, png = tmp_path / "run.npz", tmp_path / "run.png"
    argv = [
        "simulate",
        "--plant",
        "finger",
        "--controller",
        "ndo_erlsmc",
        "--scenario",
        "initial_error",
        "--gains",
        '{"k": 12.5, "K": 60}',
        "--t-final",
        "0.5",
        "--seed",
        "2",
        "--out",
        str(out),
        "--plot",
        str(png),
    ]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    assert "mse" in printed and "chattering_index" in printed
    assert png.is_file() and png.stat().st_size > 10_000
    with np.load(out, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    prov = _strict_json(str(data.pop("provenance")))
    par = prov["parameters"]
    assert set(data) == set(jf.Trajectory._fields)
    assert data["q"].shape == (500, 1) and data["tau_d"].shape == (500, par["substeps"], 1)
    assert par["gains"]["k"] == 12.5 and par["gains"]["K"] == 60.0 and par["gains"]["c"] == 15.0
    assert par["scenario"]["key"] == np.asarray(jax.random.PRNGKey(2)).tolist()
    assert par["scenario"]["initial_error"] == 1.0
    assert par["dtype"] == "float64" and par["integrator"] == "rk4"
    assert prov["summary"]["mse"] == pytest.approx(np.mean((data["q_ref"] - data["q"]) ** 2))
    # Re-running from the provenance alone gives the same trajectory, bit for bit.
    ctrl = jf.controllers.get(par["controller"])
    gains = ctrl.gains(**par["gains"])
    scen = jf.scenarios.get(par["scenario_name"])._replace(
        key=jax.numpy.asarray(par["scenario"]["key"], dtype=jax.numpy.uint32)
    )
    traj = jf.simulate(
        jf.plants.get(par["plant_name"]),
        ctrl,
        gains,
        scen,
        t_final=par["t_final"],
        dt=par["dt"],
        substeps=par["substeps"],
    )
    for name in jf.Trajectory._fields:
        np.testing.assert_array_equal(np.asarray(getattr(traj, name)), data[name], err_msg=name)


@pytest.mark.slow
def test_simulate_reads_gains_files(tmp_path, capsys):
    flat = tmp_path / "best_gains.json"
    flat.write_text(json.dumps({"k1": 20.0, "beta": 0.02}))
    nested = tmp_path / "nested.json"
    nested.write_text(json.dumps({"controller": "ndo_nftsm", "gains": {"k2": 300}}))
    for path, key, value in ((flat, "k1", 20.0), (nested, "k2", 300.0)):
        out = tmp_path / f"{path.stem}.npz"
        argv = ["simulate", "--t-final", "0.2", "--gains", str(path), "--out", str(out)]
        assert cli.main(argv) == 0
        with np.load(out) as z:
            assert _strict_json(str(z["provenance"]))["parameters"]["gains"][key] == value
    capsys.readouterr()


# --- error paths: one line on stderr, exit 2, nothing written ----------------------------------


def _bad_cases(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"controller": "ndo_pid", "gains": {"kp": 1}}))
    out = str(tmp_path / "out" / "x.npz")
    os.makedirs(tmp_path / "out")
    sim = ["simulate", "--t-final", "0.2"]
    return {
        "bad plant": [*sim, "--plant", "thumb", "--out", out],
        "bad controller": [*sim, "--controller", "lqr", "--out", out],
        "bad scenario": [*sim, "--scenario", "storm", "--out", out],
        "bad option": [*sim, "--option", "surface=cubic", "--out", out],
        "option syntax": [*sim, "--option", "surface", "--out", out],
        "malformed json": [*sim, "--gains", '{"k1": 20,}', "--out", out],
        "json not object": [*sim, "--gains", "[1, 2]", "--out", out],
        "unknown gain": [*sim, "--gains", '{"kk": 1}', "--out", out],
        "gain out of range": [*sim, "--gains", '{"gamma": 2.5}', "--out", out],
        "gain not a number": [*sim, "--gains", '{"k1": "fast"}', "--out", out],
        "gain bool": [*sim, "--gains", '{"k1": true}', "--out", out],
        "gains file of another controller": [*sim, "--gains", str(wrong), "--out", out],
        "missing gains file": [*sim, "--gains", str(tmp_path / "nope.json"), "--out", out],
        "no out": [*sim],
        "unwritable out": [*sim, "--out", str(afile / "x.npz")],
        "missing folder": [*sim, "--out", str(tmp_path / "no" / "such" / "x.npz")],
        "out is a directory": [*sim, "--out", str(tmp_path / "out")],
        "unwritable plot": [*sim, "--out", out, "--plot", str(afile / "x.png")],
        "bad t-final": [*sim, "--t-final", "-1", "--out", out],
        "t-final not a number": [*sim, "--t-final", "soon", "--out", out],
        "unknown flag": [*sim, "--speed", "3", "--out", out],
        "unknown command": ["simulat"],
        "reproduce bad plant": ["reproduce", "--plant", "thumb", "--out", str(tmp_path / "r")],
        "reproduce zero seeds": ["reproduce", "--seeds", "0", "--out", str(tmp_path / "r")],
        "reproduce negative seed": ["reproduce", "--seed", "-1", "--out", str(tmp_path / "r")],
        "reproduce short horizon": ["reproduce", "--t-final", "0.3", "--out", str(tmp_path / "r")],
        "reproduce out is a file": ["reproduce", "--quick", "--out", str(afile)],
        "reproduce out under a file": ["reproduce", "--quick", "--out", str(afile / "r")],
    }


ERROR_NAMES = [
    "bad plant",
    "bad controller",
    "bad scenario",
    "bad option",
    "option syntax",
    "malformed json",
    "json not object",
    "unknown gain",
    "gain out of range",
    "gain not a number",
    "gain bool",
    "gains file of another controller",
    "missing gains file",
    "no out",
    "unwritable out",
    "missing folder",
    "out is a directory",
    "unwritable plot",
    "bad t-final",
    "t-final not a number",
    "unknown flag",
    "unknown command",
    "reproduce bad plant",
    "reproduce zero seeds",
    "reproduce negative seed",
    "reproduce short horizon",
    "reproduce out is a file",
    "reproduce out under a file",
]


def test_error_case_list_is_complete(tmp_path):
    assert ERROR_NAMES == list(_bad_cases(tmp_path))


@pytest.mark.parametrize("case", ERROR_NAMES)
def test_user_errors_exit_2_with_one_line(tmp_path, capsys, case):
    argv = _bad_cases(tmp_path)[case]
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    rc = cli.main(argv)
    captured = capsys.readouterr()
    assert rc == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("jaxfinger: error: ")
    assert "Traceback" not in captured.err and captured.out == ""
    after = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    assert after == before  # nothing written, no temporary file left


def test_error_messages_name_the_problem(tmp_path, capsys):
    cases = _bad_cases(tmp_path)
    expect = {
        "bad plant": "valid names",
        "unknown gain": "valid gains",
        "gain out of range": "outside its allowed range",
        "malformed json": "malformed JSON",
        "unwritable out": "not a directory",
    }
    for case, text in expect.items():
        assert cli.main(cases[case]) == 2
        assert text in capsys.readouterr().err, case


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write into read-only folders")
def test_read_only_folder_is_a_clean_error(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert cli.main(["simulate", "--t-final", "0.2", "--out", str(ro / "x.npz")]) == 2
        assert "not writable" in capsys.readouterr().err
    finally:
        ro.chmod(0o700)


def _help(capsys, *argv):
    with pytest.raises(SystemExit) as info:
        cli.build_parser().parse_args([*argv, "--help"])
    assert info.value.code == 0
    return capsys.readouterr().out


def test_parser_has_subcommands_and_help(capsys):
    text = _help(capsys, "reproduce")
    for flag in ("--out", "--quick", "--plant", "--seed", "--seeds", "--x64"):
        assert flag in text
    top = _help(capsys)
    for command in ("simulate", "reproduce", "tune"):
        assert command in top
        assert "--x64" in _help(capsys, command), command


# --- `python -m jaxfinger`: a real process, its exit status and its stderr ---------------------


def _run_module(*argv, cwd=None):
    """`python -m jaxfinger ARGV` in a fresh process, float32 unless `--x64` says otherwise."""
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    return subprocess.run(
        [sys.executable, "-m", "jaxfinger", *argv],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
        env=env,
    )


@pytest.mark.slow
def test_python_m_jaxfinger_version():
    proc = _run_module("--version")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"jaxfinger {jf.__version__}"


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["simulate", "--t-final", "soon"], "invalid float value: 'soon'"),
        (["reproduce", "--seeds", "many"], "invalid int value: 'many'"),
        (["tune", "--iterations", "3"], "--controller"),  # a required option is missing
        (["tune", "--controller", "ndo_pid", "--particles", "0"], "--particles must be >= 1"),
    ],
)
@pytest.mark.slow
def test_usage_error_of_each_subcommand_is_one_line_exit_2(tmp_path, argv, needle):
    proc = _run_module(*argv, cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("jaxfinger: error: ") and needle in lines[0]
    assert proc.stdout == "" and not list(tmp_path.iterdir())


@pytest.mark.slow
def test_x64_applies_to_a_fresh_process(tmp_path):
    """`--x64` must take effect before the first array exists (this process is float64 already)."""
    out = tmp_path / "x64.npz"
    proc = _run_module("simulate", "--x64", "--t-final", "0.01", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    with np.load(out) as z:
        assert z["q"].dtype == np.float64
        assert _strict_json(str(z["provenance"]))["parameters"]["dtype"] == "float64"


@pytest.mark.parametrize("t_final", ["1e9", "601", "0.4"])
def test_reproduce_refuses_a_horizon_out_of_range_up_front_and_writes_nothing(
    tmp_path, capsys, t_final
):
    out = tmp_path / "r"
    assert cli.main(["reproduce", "--out", str(out), "--t-final", t_final]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "t_final must be in (0.5, 600] s" in err, err
    assert not out.exists()  # no manifest.json left behind


def test_a_binary_gains_file_is_named_as_damaged(tmp_path, capsys):
    path = tmp_path / "gains.json"
    path.write_bytes(b"\xff\xfe\x00\x01")
    out = tmp_path / "a.npz"
    assert cli.main(["simulate", "--gains", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"--gains file {path} is damaged or binary" in err, err
    assert not out.exists()


@pytest.mark.slow
def test_cli_sweep_names_a_damaged_spec(tmp_path, capsys):
    out = tmp_path / "s"
    argv = ["sweep", "--quiet", "--t-final", "0.05", "--axis", "gains.K=1,2", "--out", str(out)]
    assert cli.main(argv) == 0
    capsys.readouterr()
    (out / "spec.json").write_bytes(b"\xff\x00 not json")
    before = sorted(os.listdir(out))
    assert cli.main([*argv, "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "spec.json is damaged" in err, err
    assert sorted(os.listdir(out)) == before
