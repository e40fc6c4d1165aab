"""Plants drawn from an identification's covariance (`jf.identify.draw_plants`) and robust
tuning over them (`robust_batch(plants=)`, `jaxfinger tune --robust-from`)."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import cli
from jaxfinger.identify import response
from jaxfinger.io import provenance
from jaxfinger.optim import tuning

# A record as `identified.json` holds it: finger3's tendon stiffness per joint (log, joint 0
# with a 50 % spread: a Gaussian on the value itself would go negative in ~2 % of the draws)
# and a shared upper joint limit (signed; it leaves the plant's modes alone), correlated; and
# a torque offset (not a plant field, marginalised out).
LABELS = ["tendon_stiffness[0]", "tendon_stiffness[1]", "tendon_stiffness[2]", "q_max",
          "torque_offset[0]", "torque_offset[1]", "torque_offset[2]"]  # fmt: skip
STD = np.array([0.5, 0.2, 0.1, 0.05, 1e-3, 1e-3, 1e-3])
CORR = np.eye(7)
CORR[0, 1] = CORR[1, 0] = 0.6
CORR[0, 3] = CORR[3, 0] = -0.5
COV = CORR * np.outer(STD, STD)
VALUES = {"tendon_stiffness": [4.0, 5.0, 6.0], "q_max": [1.5, 1.5, 1.5],
          "torque_offset": [0.01, 0.0, -0.01]}  # fmt: skip


def _record(cov=COV):
    return {
        "plant": "finger3",
        "free": ["tendon_stiffness", "q_max", "torque_offset"],
        "labels": LABELS,
        "parameters": {k: {"value": v} for k, v in VALUES.items()},
        "covariance": cov,
    }


def _z(plants):
    return np.array(
        [np.r_[np.log(np.asarray(p.tendon_stiffness)), np.asarray(p.q_max)[:1]] for p in plants]
    )


def test_draws_have_the_fitted_mean_and_covariance_and_stay_positive():
    plant = jf.plants.finger3()
    n = 400
    draws = jf.identify.draw_plants(_record(), jax.random.PRNGKey(0), n, plant=plant)
    assert len(draws) == n and all(type(d) is type(plant) for d in draws)
    ks = np.array([np.asarray(d.tendon_stiffness) for d in draws])
    assert np.all(ks > 0)
    rest = np.array([np.asarray(d.q_max) for d in draws])
    assert np.all(rest == rest[:, :1])  # one shared value per draw
    z = _z(draws)
    mean = np.r_[np.log(VALUES["tendon_stiffness"]), 1.5]
    # Mean within 4 standard errors of the mean; standard deviations within 15 % (the sampling
    # error from 400 draws is ~3.5 %), correlations within 0.12 (~0.04): a missing square root
    # or transpose of the covariance's root fails them.
    assert np.all(np.abs(z.mean(0) - mean) < 4 * STD[:4] / np.sqrt(n)), z.mean(0) - mean
    sample = np.cov(z.T)
    np.testing.assert_allclose(np.sqrt(np.diag(sample)), STD[:4], rtol=0.15)
    np.testing.assert_allclose(np.corrcoef(z.T)[0, 1], 0.6, atol=0.12)
    np.testing.assert_allclose(np.corrcoef(z.T)[0, 3], -0.5, atol=0.12)
    # Every other field is the plant's; the draws are a pure function of the key.
    np.testing.assert_array_equal(draws[0].link_damping, plant.link_damping)
    again = jf.identify.draw_plants(_record(), jax.random.PRNGKey(0), 3, plant=plant)
    np.testing.assert_array_equal(again[2].tendon_stiffness, draws[2].tendon_stiffness)


@pytest.mark.parametrize(
    ("record", "n", "needle"),
    [
        (_record(), 0, "n (plants to draw) must be an integer >= 1, got 0"),
        ({k: v for k, v in _record().items() if k != "covariance"}, 2, "no 'covariance'"),
        (_record(np.where(np.eye(7) * np.arange(7) == 1, np.inf, COV)), 2,
         "tendon_stiffness[1] not identifiable"),
    ],
)  # fmt: skip
def test_bad_input_is_a_one_line_error(record, n, needle):
    with pytest.raises(ValueError) as err:
        jf.identify.draw_plants(record, jax.random.PRNGKey(0), n, plant=jf.plants.finger3())
    assert needle in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ValueError, match="tendon_stiffness has 3 identified values, the plant"):
        jf.identify.draw_plants(_record(), jax.random.PRNGKey(0), 2, plant=jf.plants.finger())


def test_a_robust_batch_over_drawn_plants():
    plant = jf.plants.finger3()
    draws = jf.identify.draw_plants(_record(), jax.random.PRNGKey(1), 3, plant=plant)
    batch = tuning.robust_batch(plant, 2, (1.0,), plants=draws)
    ks = np.asarray(batch.plant.tendon_stiffness)
    assert ks.shape == (6, 3)
    for i, d in enumerate(draws):  # each drawn plant under both noise seeds (seed fastest)
        np.testing.assert_array_equal(ks[2 * i], np.asarray(d.tendon_stiffness))
        np.testing.assert_array_equal(ks[2 * i + 1], np.asarray(d.tendon_stiffness))
    # plants=(plant,) is the default batch, leaf for leaf.
    a, b = tuning.robust_batch(plant, 2), tuning.robust_batch(plant, 2, plants=(plant,))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)


def _finger_record():
    """A one-joint record for `finger` (the command-line tests: the cheapest plant to tune)."""
    return {
        "plant": "finger",
        "free": ["tendon_stiffness", "tendon_damping"],
        "labels": ["tendon_stiffness", "tendon_damping"],
        "parameters": {"tendon_stiffness": {"value": [5.0]}, "tendon_damping": {"value": [0.01]}},
        "covariance": [[0.04, 0.01], [0.01, 0.09]],
    }


@pytest.fixture
def ident_dir(tmp_path):
    """An identified.json (a one-joint record) and the plant.json beside it."""
    folder = tmp_path / "ident"
    folder.mkdir()
    provenance.atomic_write_json(folder / "identified.json", _finger_record())
    jf.plants.save(jf.plants.finger(), folder / "plant.json", name="finger (identified)")
    return folder


@pytest.mark.slow
def test_tune_robust_from_an_identification(ident_dir, tmp_path, capsys):
    out = tmp_path / "tuned"
    argv = ["tune", "--controller", "ndo_pid", "--plant-file", str(ident_dir / "plant.json"),
            "--robust-from", str(ident_dir / "identified.json"), "--robust-draws", "2",
            "--noise-seeds", "1", "--particles", "3", "--iterations", "1", "--finalists", "0",
            "--holdout-seeds", "0", "--t-final", "0.1", "--quiet", "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0, capsys.readouterr().err
    prov = json.loads((out / "tune_provenance.json").read_text())
    text = json.dumps(prov)
    assert '"robust_draws": 2' in text and '"training_scenarios": 2' in text
    assert (out / "best_gains.json").exists()
    # The batch is the two plants the same key draws, each under noise seed 0.
    key = jax.random.fold_in(jax.random.PRNGKey(0), 1)
    draws = jf.identify.draw_plants(ident_dir / "identified.json", key, 2)
    assert float(draws[0].tendon_stiffness[0]) != float(draws[1].tendon_stiffness[0])


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--robust-draws", "0"], "--robust-draws must be >= 1, got 0"),
        (["--robust-from", "NOCOV"], "no 'covariance' to draw plants from"),
        (["--robust-from", "MISSING"], "no such identification file"),
        (["--robust-from", "OK", "--scenario", "nominal"], "--scenario and --robust-from"),
    ],
)
def test_bad_robust_from_input_is_one_line_exit_2(ident_dir, tmp_path, capsys, extra, needle):
    nocov = tmp_path / "nocov.json"
    nocov.write_text(json.dumps({k: v for k, v in _finger_record().items() if k != "covariance"}))
    paths = {"NOCOV": str(nocov), "MISSING": str(tmp_path / "missing.json"),
             "OK": str(ident_dir / "identified.json")}  # fmt: skip
    extra = [paths.get(a, a) for a in extra]
    if "--robust-from" not in extra:
        extra = ["--robust-from", str(ident_dir / "identified.json"), *extra]
    out = tmp_path / "tuned"
    argv = ["tune", "--controller", "ndo_pid", "--plant-file", str(ident_dir / "plant.json")]
    assert cli.main([*argv, *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err
    assert not out.exists()
    assert cli.main(["tune", "--controller", "ndo_pid", "--robust-draws", "2"]) == 2
    assert "--robust-draws needs --robust-from" in capsys.readouterr().err


@pytest.mark.slow
def test_draws_of_a_real_fit_follow_its_covariance_and_survive_its_file(tmp_path):
    plant = jf.plants.finger()
    true = plant._replace(tendon_stiffness=plant.tendon_stiffness * 1.3)
    t, tau = jf.identify.excitation(true, t_final=0.3)
    st0 = response.initial_state(true, jnp.asarray([0.6]), jnp.zeros(1))
    q, _ = response.angles(true, st0, jnp.asarray(tau), 1e-3, 2)
    noise = 1e-4 * np.asarray(jax.random.normal(jax.random.PRNGKey(0), q.shape))
    free = ("tendon_stiffness", "tendon_damping")
    ident = jf.identify(plant, [jf.Recording(t, tau, np.asarray(q) + noise)], free=free)
    draws = jf.identify.draw_plants(ident, jax.random.PRNGKey(2), 300)
    z = np.log([[float(d.tendon_stiffness[0]), float(d.tendon_damping[0])] for d in draws])
    std_z = np.array([ident.std[k][0] / ident.values[k][0] for k in free])
    mean = np.log([ident.values[k][0] for k in free])
    assert np.all(np.abs(z.mean(0) - mean) < 4 * std_z / np.sqrt(300))
    np.testing.assert_allclose(z.std(0, ddof=1), std_z, rtol=0.2)
    ident.save(tmp_path)
    again = jf.identify.draw_plants(tmp_path / "identified.json", jax.random.PRNGKey(2), 300)
    np.testing.assert_allclose(
        [float(d.tendon_damping[0]) for d in again], [float(d.tendon_damping[0]) for d in draws],
        rtol=1e-12,
    )  # fmt: skip
