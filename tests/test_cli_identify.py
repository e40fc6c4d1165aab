"""`jaxfinger identify`: files written, one-line errors with nothing written, plant.json loads."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import cli
from jaxfinger.identify import response


@pytest.fixture(scope="module")
def run_csv(tmp_path_factory):
    """A 0.3 s synthetic recording of a perturbed `finger()` (noise 1e-4 rad), as CSV."""
    plant = jf.plants.finger()
    true = plant._replace(tendon_stiffness=plant.tendon_stiffness * 1.2)
    t, tau = jf.identify.excitation(true, t_final=0.3)
    st0 = response.initial_state(true, jnp.asarray([0.6]), jnp.zeros(1))
    q, theta = response.angles(true, st0, jnp.asarray(tau), 1e-3, 2)
    noise = 1e-4 * np.asarray(jax.random.normal(jax.random.PRNGKey(0), q.shape))
    path = tmp_path_factory.mktemp("data") / "run.csv"
    jf.Recording(t, tau, np.asarray(q) + noise).save(path)
    return path


@pytest.mark.slow
def test_identify_writes_its_files_and_a_plant_that_loads(run_csv, tmp_path, capsys):
    out = tmp_path / "ident"
    argv = ["identify", "--data", str(run_csv), "--free", "tendon_stiffness,tendon_damping"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    assert "converged" in capsys.readouterr().out
    record = json.loads((out / "identified.json").read_text())
    assert record["plant"] == "finger" and record["free"] == ["tendon_stiffness", "tendon_damping"]
    assert record["converged"] is True and "provenance" in record
    ks = record["parameters"]["tendon_stiffness"]
    assert abs(ks["value"][0] - 6.0) < 3 * ks["std"][0]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete"
    assert set(manifest["files"]) >= {"identified.json", "plant.json", "summary.md", "fit.png"}
    plant = jf.plants.load(out / "plant.json")
    assert float(plant.tendon_stiffness[0]) == pytest.approx(ks["value"][0])
    assert "| tendon_stiffness[0] |" in (out / "summary.md").read_text()
    # Again into the same folder: refused without --force, then replaced with it.
    assert cli.main([*argv, "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert cli.main([*argv, "--out", str(out), "--force", "--quiet"]) == 0


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--free", "stiffness"], "no parameter 'stiffness'"),
        (["--plant", "finger3"], "q has 1 joints, the plant has 3"),
        (["--plant", "nope"], "unknown plant 'nope'"),
        (["--data", "missing.csv"], "no such recording"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(run_csv, tmp_path, capsys, extra, needle):
    out = tmp_path / "ident"
    data = [] if "--data" in extra else ["--data", str(run_csv)]
    assert cli.main(["identify", *data, *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err
    assert not out.exists()


def test_a_bad_file_is_one_line_naming_it(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,tau_0\n0,1\n0.001,1\n0.002,1\n")
    assert cli.main(["identify", "--data", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.csv: missing column q_0" in err and err.count("\n") == 1
