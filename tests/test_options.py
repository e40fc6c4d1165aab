"""The option objects of `pso.minimize`, `refine.refine`, `jf.sweep` and `jf.identify`: the new
forms raise no DeprecationWarning (warnings are errors here), the old keywords still work with
one naming the new form and give the same bits, and a wrong keyword is a TypeError naming it."""

from __future__ import annotations

import re
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger.optim import pso, refine, tuning

pytestmark = pytest.mark.filterwarnings("error::DeprecationWarning")

LOWER, UPPER = -np.ones(3), np.ones(3)


def sphere(x):
    return jnp.sum((x - 0.3) ** 2)


def _pso_new(tmp_path):
    return pso.minimize(
        sphere, LOWER, UPPER, key=jax.random.PRNGKey(0),
        swarm=pso.Swarm(6, 5, params=pso.PAPER_PARAMS, bounds="clip"),
        stop=pso.Stopping(ftol=1e-12, stall_window=2),
        run=jf.LoopControl(checkpoint=tmp_path / "new.npz", every=2),
    )  # fmt: skip


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_minimize_old_keywords_warn_and_give_the_same_bits(tmp_path):
    new = _pso_new(tmp_path)
    with pytest.warns(DeprecationWarning) as caught:
        old = pso.minimize(
            sphere, LOWER, UPPER, key=jax.random.PRNGKey(0), n_particles=6, n_iterations=5,
            params=pso.PAPER_PARAMS, bounds="clip", ftol=1e-12, stall_window=2,
            checkpoint_path=tmp_path / "old.npz", checkpoint_every=2,
        )  # fmt: skip
    assert any(re.search(r"swarm=pso\.Swarm\(n_particles=", str(w.message)) for w in caught)
    assert {str(w.message).split("(")[0] for w in caught} == {"pso.minimize"}
    assert len(caught) == 3  # one per option object: swarm, stop, run
    assert caught[0].filename == __file__  # the warning points at the caller
    assert np.asarray(old.best_position).tobytes() == np.asarray(new.best_position).tobytes()
    assert (
        np.asarray(old.history.best_fitness).tobytes()
        == np.asarray(new.history.best_fitness).tobytes()
    )
    assert (tmp_path / "old.npz").read_bytes() == (tmp_path / "new.npz").read_bytes()


def test_minimize_refuses_unknown_and_doubled_keywords():
    with pytest.raises(TypeError, match="unexpected keyword argument 'n_partcles'"):
        pso.minimize(sphere, LOWER, UPPER, key=jax.random.PRNGKey(0), n_partcles=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        with pytest.raises(TypeError, match=r"n_particles inside swarm=pso\.Swarm"):
            pso.minimize(
                sphere, LOWER, UPPER, key=jax.random.PRNGKey(0), swarm=pso.Swarm(), n_particles=4
            )


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: pso.Swarm(n_particles=0), "Swarm: n_particles must be an integer >= 1"),
        (lambda: pso.Swarm(bounds="wrap"), "Swarm: bounds must be one of"),
        (lambda: pso.Stopping(ftol=-1.0), "Stopping: ftol"),
        (lambda: jf.LoopControl(resume=True), "LoopControl: resume=True requires checkpoint"),
        (lambda: jf.LoopControl(every=0, checkpoint="a.npz"), "LoopControl: every"),
        (lambda: refine.Stepping(parametrization="tanh"), "Stepping: parametrization"),
        (lambda: refine.Stepping(optimizer="sgd"), "Stepping: optimizer must be one of"),
        (lambda: jf.Smoothed(scale=0.0), "Smoothed: scale must be a number > 0"),
        (lambda: jf.Sample("sobol"), "Sample: n must be an integer >= 1"),
        (lambda: jf.Sample("grid", n=4), "Sample: n is only for"),
        (lambda: jf.Sample("halton", n=4), "Sample: method must be one of"),
        (lambda: jf.SweepRun(resume=True), "SweepRun: resume=True needs out"),
        (lambda: jf.SweepRun(chunk_size=0), "SweepRun: chunk_size"),
        (lambda: jf.identify.Solver(jacobian="central"), "Solver: jacobian must be"),
    ],
)
def test_option_objects_are_checked_when_built_naming_the_option(build, match):
    with pytest.raises(ValueError, match=match):
        build()


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_refine_old_keywords_warn_and_give_the_same_bits(tmp_path):
    ctrl = jf.controllers.get("ndo_pid")
    cost = jf.make_cost(jf.plants.finger(), ctrl, jf.scenarios.nominal(), t_final=0.1)
    space, g0 = tuning.search_space(ctrl), ctrl.default_gains
    key = jax.random.PRNGKey(5)
    new = refine.refine(
        cost, g0, space, n_steps=2, stepping=refine.Stepping(learning_rate=0.02),
        gradient=jf.Smoothed(scale=0.05, n_pairs=2, key=key),
        run=jf.LoopControl(checkpoint=tmp_path / "new.npz"),
    )  # fmt: skip
    with pytest.warns(DeprecationWarning) as caught:
        old = refine.refine(
            cost, g0, space, n_steps=2, learning_rate=0.02, gradient="smoothed",
            smoothing_scale=0.05, n_pairs=2, key=key, checkpoint_path=tmp_path / "old.npz",
        )  # fmt: skip
    assert any(re.search(r"gradient=jf\.Smoothed\(scale=", str(w.message)) for w in caught)
    assert len(caught) == 3
    assert old.x.tobytes() == new.x.tobytes() and old.y.tobytes() == new.y.tobytes()
    assert (tmp_path / "old.npz").read_bytes() == (tmp_path / "new.npz").read_bytes()
    with pytest.raises(TypeError, match="unexpected keyword argument 'steps'"):
        refine.refine(cost, g0, space, steps=2)


def test_sweep_old_keywords_warn_and_give_the_same_rows(tmp_path):
    common = dict(controllers="ndo_pid", config=jf.SimConfig(t_final=0.04), metrics=("mse",))
    axes = ["gains.K=log:5:500:3"]
    new = jf.sweep(
        axes, sample=jf.Sample("random", n=3, seed=1),
        run=jf.SweepRun(out=tmp_path / "new", chunk_size=2, progress=False), **common,
    )  # fmt: skip
    with pytest.warns(DeprecationWarning) as caught:
        old = jf.sweep(
            axes, sample="random", n=3, seed=1, out=tmp_path / "old", chunk_size=2,
            show_progress=False, **common,
        )  # fmt: skip
    assert any(re.search(r"run=jf\.SweepRun\(out=", str(w.message)) for w in caught)
    assert len(caught) == 2
    for name in new.columns:
        a, b = np.asarray(old[name]), np.asarray(new[name])
        same = a.tolist() == b.tolist() if a.dtype == object else a.tobytes() == b.tobytes()
        assert same and a.dtype == b.dtype, name
    spec = "spec.json"
    assert (tmp_path / "old" / spec).read_bytes() == (tmp_path / "new" / spec).read_bytes()
    with pytest.raises(TypeError, match="unexpected keyword argument 'samples'"):
        jf.sweep(axes, samples="grid", **common)


def test_identify_old_keywords_warn_and_give_the_same_fit():
    from jaxfinger.identify import response

    plant = jf.plants.finger()
    true = plant._replace(tendon_stiffness=plant.tendon_stiffness * 1.2)
    t, tau = jf.identify.excitation(true, t_final=0.1)
    sub = jf.stability.recommended_substeps(true, 1e-3, "rk4", False)
    st0 = response.initial_state(true, jnp.asarray([0.6]), jnp.zeros(1))
    q, _ = response.angles(true, st0, jnp.asarray(tau), 1e-3, sub)
    rec = jf.Recording(t, tau, np.asarray(q))
    free = ("tendon_stiffness",)
    lm = jf.identify.Options(max_iterations=3)
    new = jf.identify(plant, [rec], free=free, solver=jf.identify.Solver(lm=lm))
    with pytest.warns(DeprecationWarning) as caught:
        old = jf.identify(plant, [rec], free=free, options=lm, jacobian="autodiff")
    assert re.search(r"solver=jf\.identify\.Solver\(lm=", str(caught[0].message))
    for name in new.values:
        assert np.asarray(old.values[name]).tobytes() == np.asarray(new.values[name]).tobytes()
    with pytest.raises(TypeError, match="unexpected keyword argument 'solve'"):
        jf.identify(plant, [rec], free=free, solve=None)
