"""`--plant-file` on simulate, sweep, tune and analyse: a saved (identified) plant is run."""

from __future__ import annotations

import json

import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import cli


@pytest.fixture
def stiff(tmp_path):
    """A finger with twice the tendon stiffness, saved as a plant file."""
    plant = jf.plants.finger()
    plant = plant._replace(tendon_stiffness=plant.tendon_stiffness * 2.0)
    path = tmp_path / "stiff.json"
    jf.plants.save(plant, path, name="stiff finger")
    return plant, path


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_simulate_runs_the_plant_of_the_file(stiff, tmp_path, capsys):
    plant, path = stiff
    out = tmp_path / "sim.npz"
    argv = ["simulate", "--plant-file", str(path), "--t-final", "0.05", "--out", str(out)]
    assert cli.main(argv) == 0
    scen = jf.scenarios.gaussian_noise()  # the command's default scenario, seed 0
    want = jf.simulate(plant, "ndo_nftsm", scenario=scen, t_final=0.05)
    default = jf.simulate("finger", "ndo_nftsm", scenario=scen, t_final=0.05)
    with np.load(out) as z:
        np.testing.assert_array_equal(z["q"], np.asarray(want.q))
        assert not np.array_equal(z["q"], np.asarray(default.q))  # not the preset
        prov = json.loads(str(z["provenance"]))
    assert prov["parameters"]["plant_name"] == "stiff.json"


def test_sweep_runs_the_plant_of_the_file(stiff, tmp_path, capsys):
    plant, path = stiff
    out = tmp_path / "sweep"
    argv = ["sweep", "--plant-file", str(path), "--axis", "gains.K=10,20", "--t-final", "0.05"]
    assert cli.main([*argv, "--metric", "mse", "--quiet", "--out", str(out)]) == 0
    with np.load(out / "sweep.npz", allow_pickle=False) as z:
        got = z["mse"]
    want = jf.sweep(
        ["gains.K=10,20"],
        "ndo_nftsm",
        plant=plant,
        config=jf.SimConfig(t_final=0.05),
        metrics=("mse",),
        scenario=jf.scenarios.nominal(),
    )  # the command's default
    np.testing.assert_array_equal(got, want["mse"])


@pytest.mark.parametrize("command", ["simulate", "sweep", "tune", "analyse"])
def test_a_bad_plant_file_is_one_line_exit_2_and_nothing_written(command, tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"nope": 1}')
    out = tmp_path / "out"
    argv = {
        "simulate": ["simulate", "--t-final", "0.05", "--out", str(out) + ".npz"],
        "sweep": ["sweep", "--axis", "gains.K=1,2", "--t-final", "0.05", "--out", str(out)],
        "tune": ["tune", "--controller", "ndo_pid", "--out", str(out)],
        "analyse": ["analyse", "--out", str(out) + ".json"],
    }[command]
    for path, needle in ((bad, "bad.json"), (tmp_path / "missing.json", "missing.json")):
        assert cli.main([*argv, "--plant-file", str(path)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "--plant-file" in err and needle in err, err
        assert not any((tmp_path / f"out{ext}").exists() for ext in ("", ".npz", ".json"))
