"""Specifications of the tuning parts: Problem, Seeds, stages, RunControl, TuneResult (float64)."""

import contextlib
import io
import json
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import cli

T = 0.3  # s: short rollouts; the same T as tests/test_tuning.py, so compilations are shared
KEY = jax.random.PRNGKey(0)


@pytest.fixture(scope="module")
def problem():
    return jf.Problem(
        "finger", "ndo_nftsm", jf.scenarios.gaussian_noise(seed=0), config=jf.SimConfig(t_final=T)
    )


# --- option objects: validated once, when built ------------------------------------------------


@pytest.mark.parametrize(
    ("build", "error", "match"),
    [
        (
            lambda: jf.Seeds(train=0),
            ValueError,
            r"train must be None or an integer in \[1, 100000\]",
        ),
        (lambda: jf.Seeds(holdout=-1), ValueError, r"Seeds: holdout must be an integer in \[0, 1"),
        (
            lambda: jf.Seeds(holdout=10**10),
            ValueError,
            r"holdout must be an integer in \[0, 100000\]",
        ),
        (lambda: jf.Seeds(validation=1.5), ValueError, r"validation must be None or an integer"),
        (lambda: jf.PSO(n_particles=0), ValueError, r"PSO: n_particles must be an integer >= 1"),
        (lambda: jf.PSO(finalists=-1), ValueError, r"PSO: finalists must be an integer >= 0"),
        (lambda: jf.PSO(bounds="wrap"), ValueError, r"bounds"),
        (lambda: jf.Refine(n_steps=0), ValueError, r"Refine: n_steps must be an integer >= 1"),
        (lambda: jf.Refine(box="sphere"), ValueError, r"Refine: box must be one of"),
        (lambda: jf.Refine(gradient="exact"), ValueError, r"Refine: gradient must be"),
        (lambda: jf.Refine(learning_rate=-1.0), ValueError, r"learning_rate must be a number > 0"),
        (lambda: jf.Refine(jf.LBFGS(), gradient=jf.Smoothed()), ValueError, r"smoothed"),
        (lambda: jf.Smoothed(scale=0.0), ValueError, r"Smoothed: scale must be a number > 0"),
        (lambda: jf.CVaR(1.5), ValueError, r"alpha must be a number in \(0, 1\]"),
        (lambda: jf.RunControl(resume=True), ValueError, r"resume=True requires checkpoint_dir"),
        (lambda: jf.RunControl(every=0), ValueError, r"every must be None or an integer >= 1"),
        (lambda: jf.RunControl(progress="yes"), TypeError, r"progress must be None, True or"),
        (lambda: jf.Problem("finger", "no_such", "gaussian_noise"), ValueError, "unknown contr"),
        (lambda: jf.Problem("finger", 3, "gaussian_noise"), TypeError, "controller must be"),
        (lambda: jf.Problem("finger", "ndo_pid", "no_such"), ValueError, "unknown scenario"),
        (
            lambda: jf.Problem(
                "finger3",
                "ndo_pid",
                "gaussian_noise",
                per_joint=True,
                space=jf.tuning.search_space("ndo_pid"),
            ),
            ValueError,
            "either space or per_joint",
        ),
    ],
)
def test_bad_options_fail_when_built_with_one_line(build, error, match):
    with pytest.raises(error, match=match) as info:
        build()
    assert "\n" not in str(info.value)


def test_tune_refuses_a_bad_key_and_stray_options_before_any_work(problem):
    for bad in (0, np.zeros(3, np.uint32), "seed"):
        with pytest.raises(TypeError, match="key must be one PRNG key"):
            jf.tune(problem, (jf.PSO(2, 1),), key=bad)
    with pytest.raises(TypeError, match="options belong to jf.Problem"):
        jf.tune(problem, key=KEY, n_particles=4)
    with pytest.raises(TypeError, match="non-empty tuple of stages"):
        jf.tune(problem, (), key=KEY)
    with pytest.raises(ValueError, match="stage names must be distinct"):
        jf.tune(problem, (jf.PSO(2, 1), jf.PSO(2, 1)), key=KEY)
    with pytest.raises(TypeError, match="seeds must be a jf.Seeds"):
        jf.tune(problem, (jf.PSO(2, 1),), 8, key=KEY)


def test_problem_accepts_names_and_normalises_them(problem):
    assert problem.controller.name == "ndo_nftsm" and problem.plant_name == "finger"
    assert isinstance(problem.aggregate, jf.Mean) and problem.space.names == ("beta", "k1", "K")
    p3 = jf.Problem("finger3", "ndo_pid", "gaussian_noise", per_joint=True)
    assert p3.space.dim == 9 and p3.space.names[0].endswith("[0]")
    assert (
        jf.Problem("finger", "ndo_pid", "gaussian_noise", aggregate="cvar").aggregate == jf.CVaR()
    )


# --- the one driver: the same result as the keyword form, a user's own stage -------------------


@pytest.mark.slow
def test_the_parts_give_the_same_result_as_the_deprecated_keyword_form(problem):
    stages = (jf.PSO(6, 3), jf.Refine(n_steps=2, when="always"))  # the keyword form's refine
    seeds = jf.Seeds(train=2, holdout=2)
    new = jf.tune(problem, stages, seeds, key=KEY, run=jf.RunControl(progress=False))
    with pytest.warns(DeprecationWarning, match=r"use tune\(jf.Problem"):
        old = jf.tune(
            "finger",
            "ndo_nftsm",
            jf.scenarios.gaussian_noise(seed=0),
            key=KEY,
            t_final=T,
            n_particles=6,
            n_iterations=3,
            refine_steps=2,
            noise_seeds=2,
            holdout_seeds=2,
        )
    assert jax.tree.map(float, new.gains) == jax.tree.map(float, old.gains)
    assert new.cost.train == old.cost.train and new.cost.holdout == old.cost.holdout
    assert new.fingerprint == old.fingerprint
    assert list(new.stages) == ["pso", "refine"]
    refine = new.stages["refine"]
    assert (
        refine.message == new.refine_result.message
        and refine.accepted == new.refine_result.improved
    )
    assert new.selected in ("refined", "pso", "start") or new.selected.startswith("particle")
    # Never worse than the start on the training batch, alone in float64.
    assert new.cost.train_x64 <= problem.evaluator(new.training.batch).cost_of_x64(
        problem.base_gains
    )


def _context(problem, finalists):
    """A stage context whose PSO report holds `finalists` ({"label", "x", "cost_x64"})."""
    _, val, _ = jf.Seeds(train=2, validation=4).batches(
        problem.plant, problem.scenario, refining=True
    )
    train, _, _ = jf.Seeds(train=2).batches(problem.plant, problem.scenario, refining=False)
    pso = jf.stages.StageReport(
        "pso", problem.base_gains, True, "", details={"finalists": finalists}
    )
    training = problem.evaluator(train)
    validation = problem.evaluator(val, config=training.config)
    return jf.stages.StageContext(
        problem, training, validation, KEY, jf.RunControl(), None, None, {"pso": pso}
    )


@pytest.mark.slow
def test_refinement_is_skipped_exactly_when_the_finalists_agree_within_the_noise_floor(problem):
    x_table1 = [float(v) for v in jf.tuning.from_gains(problem.space, problem.base_gains)]
    far = [problem.space.upper[0], problem.space.lower[1], problem.space.upper[2]]
    start = {"label": "start", "x": None, "cost_x64": 1.0}
    same = [
        {"label": "pso", "x": x_table1, "cost_x64": 0.1},
        {"label": "particle 3", "x": x_table1, "cost_x64": 0.1},
        start,
    ]
    skip, facts = jf.stages.converged(_context(problem, same), problem.base_gains)
    assert skip and facts["spread"] == 0.0 and facts["message"].startswith("skipped: PSO's 2")
    apart = [
        {"label": "pso", "x": x_table1, "cost_x64": 0.1},
        {"label": "particle 1", "x": far, "cost_x64": 5.0},
        start,
    ]
    skip, facts = jf.stages.converged(_context(problem, apart), problem.base_gains)
    assert not skip and facts["spread"] > facts["floor"] > 0 and facts["message"] == ""
    # Ranked one way by training cost, the other way on validation: they disagree all the same.
    reversed_ = [dict(apart[0], x=far), dict(apart[1], x=x_table1), start]
    skip, facts = jf.stages.converged(_context(problem, reversed_), problem.base_gains)
    assert not skip and facts["spread"] < -facts["floor"] < 0
    # One finite finalist (or no PSO stage): nothing to compare, refinement runs.
    skip, _ = jf.stages.converged(_context(problem, same[:1] + [start]), problem.base_gains)
    assert not skip


@pytest.mark.slow
def test_a_skipped_refinement_hands_on_its_start_and_the_result_still_saves(problem, tmp_path):
    # PSO(4, 2) and Seeds(train=2, holdout=2): the swarm program of the progress and save tests
    res = jf.tune(
        problem, (jf.PSO(4, 2), jf.Refine(n_steps=2)), jf.Seeds(train=2, holdout=2), key=KEY
    )
    report = res.stages["refine"]
    if report.details.get("skipped"):
        assert report.result is None and not report.accepted and res.refine_result is None
        assert (
            report.message.startswith("skipped:")
            and abs(report.details["spread"]) <= report.details["floor"]
        )
        assert jax.tree.map(float, res.gains) == jax.tree.map(float, res.stages["pso"].gains)
    else:
        assert res.refine_result is not None
    assert "refine: " in res.summary()
    assert "best_gains.json" in res.save(tmp_path)


class RandomSearch:
    """A user's stage: uniform random search in the box, 8 points a step (the whole protocol)."""

    name = "random"
    max_steps = 3

    def init(self, ctx, x_start):
        return {
            "key": jax.random.PRNGKey(7),
            "x": x_start,
            "f": float(ctx.evaluate(x_start[None])[0]),
        }

    def step(self, ctx, state, k):
        key, sub = jax.random.split(state["key"])
        lo, hi = np.asarray(ctx.space.lower), np.asarray(ctx.space.upper)
        xs = np.asarray(jax.random.uniform(sub, (8, ctx.space.dim), minval=lo, maxval=hi))
        fs = np.asarray(ctx.evaluate(jnp.asarray(xs)))
        i = int(np.argmin(np.where(np.isfinite(fs), fs, np.inf)))
        if fs[i] < state["f"]:
            return {"key": key, "x": xs[i], "f": float(fs[i])}
        return {**state, "key": key}

    def done(self, ctx, state, k):
        return k >= self.max_steps

    def best(self, ctx, state):
        return state["x"]

    def best_cost(self, ctx, state):
        return state["f"]


@pytest.mark.slow
def test_a_users_own_stage_runs_between_pso_and_the_report(problem):
    seen = []
    res = jf.tune(
        problem,
        (jf.PSO(4, 2), RandomSearch()),
        jf.Seeds(train=2, holdout=2),
        key=KEY,
        run=jf.RunControl(progress=False, callback=lambda stage, k: seen.append((stage, k))),
    )
    assert seen == [("pso", 1), ("pso", 2), ("random", 1), ("random", 2), ("random", 3)]
    report = res.stages["random"]
    assert report.details["steps"] == 3 and report.message.startswith("random: 3 steps")
    # Accepted only where it beat its start alone in float64; the result is then its point.
    before, after = report.details["before_x64"], report.details["after_x64"]
    assert report.accepted == (after < before)
    pso_gains = res.stages["pso"].gains
    expected = report.result["x"] if report.accepted else jf.tuning.from_gains(res.space, pso_gains)
    np.testing.assert_allclose(jf.tuning.from_gains(res.space, res.gains), expected, rtol=1e-12)
    assert res.selected == ("random" if report.accepted else res.stages["pso"].details["selected"])
    assert "random" in res.holdout and "final" in res.holdout


def test_a_stage_without_the_protocol_is_refused(problem):
    class Half:
        name = "half"

        def init(self, ctx, x):
            return x

    with pytest.raises(TypeError, match="init/step/done/best"):
        jf.tune(problem, (Half(),), jf.Seeds(train=1, holdout=0), key=KEY)


# --- progress: phases on a terminal or when asked, silent in pipes ----------------------------


@pytest.mark.slow
def test_progress_is_shown_when_asked_and_silent_in_a_pipe(problem):
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        jf.tune(
            problem,
            (jf.PSO(4, 2),),
            jf.Seeds(train=2, holdout=2),
            key=KEY,
            run=jf.RunControl(progress=True),
        )
    text = err.getvalue()
    for phase in ("tune: ndo_nftsm on finger", "PSO 2/2", "PSO finalists", "held-out", "done in"):
        assert phase in text, (phase, text)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):  # a StringIO is no terminal: the default is quiet
        jf.tune(problem, (jf.PSO(4, 2),), jf.Seeds(train=2, holdout=2), key=KEY)
    assert err.getvalue() == ""


# --- results that save themselves: the files of `jaxfinger tune` --------------------------------


@pytest.mark.slow
def test_save_writes_what_the_command_line_writes(tmp_path):
    argv = [
        "tune",
        "--controller",
        "ndo_pid",
        "--particles",
        "4",
        "--iterations",
        "2",
        "--t-final",
        str(T),
        "--noise-seeds",
        "2",
        "--holdout-seeds",
        "2",
        "--quiet",
        "--out",
        str(tmp_path / "cli"),
    ]
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(argv) == 0
    problem = jf.Problem(
        "finger", "ndo_pid", jf.scenarios.gaussian_noise(seed=0), config=jf.SimConfig(t_final=T)
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning on this path
        res = jf.tune(problem, (jf.PSO(4, 2),), jf.Seeds(train=2, holdout=2), key=KEY)
    written = res.save(tmp_path / "py")
    assert set(written) >= {
        "best_gains.json",
        "history.csv",
        "history.npz",
        "summary.md",
        "fig05_pso_fitness.png",
        "tune_provenance.json",
    }
    for name in ("best_gains.json", "history.csv"):
        assert (tmp_path / "py" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes()
    record = json.loads((tmp_path / "py" / "tune_provenance.json").read_text())
    assert record["results"]["costs"]["train"] == res.cost.train
    assert record["results"]["stages"]["pso"]["message"] == res.stages["pso"].message
    assert "| training cost |" in res._repr_markdown_()
