"""Ours: the four controllers tuned with equal effort (`jaxfinger.paper.equal_effort`).

One tiny comparison (0.4 s horizon, 6 particles x 2 iterations, 2 training and 3 held-out
seeds) is run once for the module; the statistics are checked against their definitions.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math

import jax
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import cli, paper
from jaxfinger.optim import tuning
from jaxfinger.paper import equal_effort as ee_lib
from jaxfinger.paper import report

TINY = ee_lib.EffortSettings(
    n_particles=6,
    n_iterations=2,
    noise_seeds=2,
    holdout_seeds=3,
    finalists=0,  # PSO's own best: no float64 program to compile in a test
    t_final=0.4,
)
LABELS = [spec.label for spec in paper.PAPER_SPECS]


@pytest.fixture(scope="module")
def tiny():
    return ee_lib.equal_effort(jf.plants.finger(), paper.settings(quick=True), es=TINY)


@pytest.mark.slow
def test_table_has_the_four_controllers_ranked_by_heldout_mse(tiny):
    rows = tiny.table.rows
    assert [r["controller"] for r in rows] == LABELS
    assert sorted(tiny.ranking) == sorted(LABELS)
    means = {r["controller"]: r["heldout_mse_mean"] for r in rows}
    assert [means[lb] for lb in tiny.ranking] == sorted(means.values())
    assert {r["controller"]: r["rank_heldout_mse"] for r in rows} == {
        lb: i + 1 for i, lb in enumerate(tiny.ranking)
    }
    for r in rows:
        assert r["n_heldout_seeds"] == TINY.holdout_seeds and r["n_diverged"] == 0
        # mean(e^2) >= mean(|e|)^2 on every run, so also on the means over runs.
        assert r["heldout_mse_mean"] >= r["heldout_mae_mean"] ** 2
        # Particle 0 starts at Table 1 and tune returns the start if PSO did worse: never loses.
        assert r["training_cost"] <= r["table1_training_cost"]
    assert "paper" in tiny.observation and "not one of the paper's claims" in tiny.observation


@pytest.mark.slow
def test_heldout_keys_are_disjoint_from_the_training_keys_of_every_controller(tiny):
    prov = tiny.provenance
    hold = {tuple(k) for k in prov["heldout_keys"]}
    assert len(hold) == TINY.holdout_seeds
    by_ctrl = prov["training_keys_by_controller"]
    assert list(by_ctrl) == LABELS
    for label, keys in by_ctrl.items():
        train = {tuple(k) for k in keys}
        assert len(train) == TINY.noise_seeds, label
        assert not train & hold, label
        assert keys == by_ctrl[LABELS[0]], label  # common random numbers: the same batch
    assert prov["training_keys"] == by_ctrl[LABELS[0]]
    assert prov["training_keys"][0] == [0, TINY.seed]  # training seed 0: PRNGKey(seed)


@pytest.mark.slow
def test_intervals_contain_the_mean_and_have_positive_width(tiny):
    for label, ivs in tiny.intervals.items():
        for name, iv in ivs.items():
            assert iv.low < iv.mean < iv.high, (label, name)
            assert iv.n == TINY.holdout_seeds
    for r in tiny.table.rows:
        for m in ee_lib.METRICS:
            lo, mean, hi = (r[f"heldout_{m}_{k}"] for k in ("ci_low", "mean", "ci_high"))
            assert lo < mean < hi
            assert mean - lo == pytest.approx(hi - mean, rel=1e-9)  # symmetric t interval


def test_t_quantile_and_interval_match_their_definitions():
    # Student t 0.975 quantiles (standard tables) and the normal limit.
    for df, value in ((1, 12.7062), (2, 4.3027), (3, 3.1824), (15, 2.1314), (30, 2.0423)):
        assert ee_lib.t_quantile(0.975, df) == pytest.approx(value, abs=1e-4)
    assert ee_lib.t_quantile(0.975, 10_000) == pytest.approx(1.95996, abs=1e-3)
    assert ee_lib.t_quantile(0.5 + 0.6826894921 / 2, 10_000) == pytest.approx(1.0, abs=1e-3)
    iv = ee_lib.interval([1.0, 2.0, 3.0, 4.0])
    half = 3.182446 * np.std([1, 2, 3, 4], ddof=1) / 2.0
    assert (iv.mean, iv.low, iv.high) == pytest.approx((2.5, 2.5 - half, 2.5 + half), rel=1e-6)
    # Coverage: 95 % of intervals from 5 normal draws contain the true mean.
    rng = np.random.default_rng(0)
    hits = [
        (lambda v: v.low <= 3.0 <= v.high)(ee_lib.interval(x)) for x in rng.normal(3, 2, (4000, 5))
    ]
    assert 0.94 <= np.mean(hits) <= 0.96
    with pytest.raises(ValueError, match="df >= 1"):
        ee_lib.t_quantile(0.975, 0)


@pytest.mark.slow
def test_equal_budgets(tiny):
    rows = tiny.table.rows
    for r in rows:
        assert (r["n_particles"], r["n_iterations"], r["n_training_seeds"]) == (6, 2, 2)
        assert r["pso_rollouts"] == 6 * 2 * 2
    settings = tiny.provenance["tune_settings"]
    same = ("n_particles", "n_iterations", "pso_params", "bounds", "key", "finalists")
    for name in ("ndo_erlsmc", "na_smc", "ndo_pid"):
        assert {k: settings[name][k] for k in same} == {k: settings["ndo_nftsm"][k] for k in same}
    assert settings["ndo_pid"]["space"] == {
        g: {"lower": lo, "upper": hi, "log": True}
        for g, (lo, hi) in ee_lib.BOXES["ndo_pid"].items()
    }


@pytest.mark.slow
def test_deterministic_from_its_key(tiny):
    again = ee_lib.equal_effort(jf.plants.finger(), paper.settings(quick=True), es=TINY)
    assert again.table == tiny.table
    assert again.ranking == tiny.ranking and again.observation == tiny.observation


def test_settings_validation_and_quick_budget():
    q = ee_lib.effort_settings(paper.settings(quick=True))
    assert (q.n_particles, q.n_iterations, q.t_final) == (6, 2, 2.0)
    d = ee_lib.effort_settings(paper.settings())
    assert (d.n_particles, d.n_iterations, d.noise_seeds, d.holdout_seeds) == (20, 30, 8, 16)
    with pytest.raises(ValueError, match="holdout_seeds must be an integer >= 2"):
        TINY._replace(holdout_seeds=1).check()
    with pytest.raises(ValueError, match="t_final must be > 0"):
        TINY._replace(t_final=math.nan).check()


def test_tune_all_refuses_what_is_not_a_mapping_of_problems():
    plant, scen = jf.plants.finger(), jf.scenarios.gaussian_noise(seed=0)
    key = jax.random.PRNGKey(0)
    with pytest.raises(TypeError, match="mapping"):
        tuning.tune_all([jf.Problem(plant, "ndo_nftsm", scen)], key=key)
    with pytest.raises(TypeError, match="mapping"):
        tuning.tune_all({}, key=key)
    with pytest.raises(TypeError, match=r"problems\['ndo_pid'\] must be a jf.Problem"):
        tuning.tune_all({"ndo_pid": "ndo_pid"}, key=key)
    with pytest.raises(ValueError, match="unknown controller"):
        jf.Problem(plant, "no_such_controller", scen)


def test_cli_options_reach_reproduce(tmp_path, monkeypatch):
    seen = []

    def fake(out, s, **kwargs):
        seen.append(kwargs["equal_effort"])
        return paper.Reproduction(None, [], [], {})

    monkeypatch.setattr(paper, "reproduce", fake)
    for i, (flag, want) in enumerate(
        (([], None), (["--no-equal-effort"], False), (["--equal-effort"], True))
    ):
        argv = ["reproduce", "--quick", *flag, "--out", str(tmp_path / str(i))]
        with contextlib.redirect_stdout(io.StringIO()):
            assert cli.main(argv) == 0
        assert seen[-1] is want
    both = ["reproduce", "--equal-effort", "--no-equal-effort", "--out", str(tmp_path / "x")]
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert cli.main(both) == 2
    assert "not allowed with argument" in err.getvalue() and not (tmp_path / "x").exists()
    ee, status = ee_lib.run_equal_effort(jf.plants.finger(), paper.settings(quick=True), False)
    assert ee is None and status.startswith("not run (skipped")
    assert ee_lib.markdown(None, status).startswith(
        f"## {ee_lib.TITLE}\n\nEqual-effort comparison: not run"
    )


@pytest.mark.slow
def test_reproduce_writes_the_table_beside_table3(tmp_path, monkeypatch, tiny):
    """`reproduce` with a stand-in comparison (the tiny one): CSV, tables.md, provenance."""
    calls = []

    def stand_in(plant, s, enabled, log=None):
        calls.append(enabled)
        return tiny, "run (stand-in)"

    monkeypatch.setattr(report, "run_equal_effort", stand_in)
    s = paper.settings(quick=True, t_final=0.6, n_seeds=1)
    with contextlib.redirect_stderr(io.StringIO()):
        rep = paper.reproduce(tmp_path, s, equal_effort=True)
    assert calls == [True] and rep.equal_effort is tiny
    with open(tmp_path / "table_equal_effort.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["controller"] for r in rows] == LABELS
    assert float(rows[0]["heldout_mse_mean"]) == tiny.table.rows[0]["heldout_mse_mean"]
    text = (tmp_path / "tables.md").read_text()
    i3, ie, iv = (text.index(h) for h in ("## Table 3", f"## {ee_lib.TITLE}", "## Variants"))
    assert i3 < ie < iv and "run (stand-in)" in text and tiny.observation in text
    par = rep.provenance["parameters"]["equal_effort"]
    assert par["status"] == "run (stand-in)" and par["ranking_heldout_mse"] == list(tiny.ranking)
    assert "table_equal_effort.csv" in rep.provenance["files"]
