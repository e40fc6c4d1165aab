"""The public API: what `import jaxfinger` loads, and that `dir(jf)` is `jf.__all__`."""

import subprocess
import sys

import pytest

import jaxfinger as jf


def test_import_loads_neither_matplotlib_nor_optax():
    code = (
        "import sys, jaxfinger as jf; jf.simulate; jf.make_cost; jf.SimConfig; "
        "print(sorted(m for m in ('matplotlib', 'optax') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_dir_is_all_and_every_public_name_resolves():
    assert sorted(dir(jf)) == sorted(jf.__all__)
    for name in jf.__all__:
        assert getattr(jf, name) is not None, name
    assert jf.tune is jf.tuning.tune
    assert jf.paper.reproduce is jf.paper.report.reproduce


def test_submodules_export_only_public_names():
    for module in (jf.sim, jf.dynamics, jf.sim.rollout, jf.sim.cost, jf.optim.tuning, jf.pso):
        assert all(not n.startswith("_") for n in module.__all__), module.__name__
        assert all(hasattr(module, n) for n in module.__all__), module.__name__


# --- issue 25: names accepted everywhere, wrong types named ------------------------------------


@pytest.mark.slow
def test_simulate_and_make_cost_accept_registry_names_as_tune_and_sweep_do():
    import numpy as np

    plant, ctrl = jf.plants.finger(), jf.controllers.get("ndo_nftsm")
    by_object = jf.simulate(plant, ctrl, t_final=0.05)
    by_name = jf.simulate("finger", "ndo_nftsm", t_final=0.05)
    np.testing.assert_array_equal(by_name.q, by_object.q)
    partial = jf.simulate(plant, ctrl, {"k1": 20.0}, t_final=0.05)  # a dict of some gains
    np.testing.assert_array_equal(
        partial.q, jf.simulate(plant, ctrl, ctrl.gains(k1=20.0), t_final=0.05).q
    )
    bound = jf.make_cost("finger", "ndo_nftsm", t_final=0.05)
    assert float(bound(ctrl.default_gains)) == float(
        jf.make_cost(plant, ctrl, t_final=0.05)(ctrl.default_gains)
    )
    cfg = jf.SimConfig(t_final=0.05).resolve(plant)
    assert jf.make_cost("ndo_nftsm", cfg) is jf.make_cost(ctrl, cfg)


def test_swapped_arguments_and_bad_gains_are_type_errors_naming_what_was_expected():
    import pytest

    plant, ctrl = jf.plants.finger(), jf.controllers.get("ndo_nftsm")
    with pytest.raises(TypeError, match="plant must be a Plant, a TendonPlant or a preset name"):
        jf.simulate(ctrl, plant, t_final=0.05)
    with pytest.raises(TypeError, match="controller must be a Controller or a registry name"):
        jf.simulate(plant, plant, t_final=0.05)
    with pytest.raises(ValueError, match="unknown controller 'nftsm'"):
        jf.simulate(plant, "nftsm", t_final=0.05)
    for value in ("a", None, object()):
        with pytest.raises(TypeError, match="ndo_nftsm gain k1 must be a number"):
            jf.simulate(plant, ctrl, ctrl.default_gains._replace(k1=value), t_final=0.05)


@pytest.mark.slow
def test_out_of_range_gains_under_tracing_cost_inf_with_finite_gradients():
    """A check cannot raise under vmap: the cost is inf (as for NaN gains), so PSO and sweeps
    see the point as invalid; the gradient stays finite (double where). (That valid gains give
    bitwise the float64 costs, gradients and sweep metrics of before the mask was checked
    against the previous commit when it was added.)"""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxfinger.sim.cost import cost_terms

    plant, ctrl = jf.plants.finger(), jf.controllers.get("ndo_nftsm")
    cfg = jf.SimConfig(t_final=0.1).resolve(plant)
    cost = jf.make_cost(ctrl, cfg)
    scen = jf.scenarios.gaussian_noise()
    g = ctrl.gains()
    swarm = jax.tree.map(lambda x: jnp.stack([x] * 5), g)
    swarm = swarm._replace(
        gamma=jnp.asarray([1.5, 3.0, jnp.nan, 1.5, 1.5]), p=jnp.asarray([0.1, 0.1, 0.1, 1.5, 0.1])
    )
    swarm = swarm._replace(K=swarm.K.at[4].set(-1.0))
    values = jax.vmap(cost, (0, None, None))(swarm, plant, scen)
    assert np.isfinite(values[0]) and np.all(np.isinf(values[1:])), values
    grads = jax.vmap(jax.grad(cost), (0, None, None))(swarm, plant, scen)
    assert all(np.all(np.isfinite(leaf)) for leaf in jax.tree.leaves(grads))
    # The bound and the pure cost agree with the terms' objective.
    terms = jax.jit(cost_terms, static_argnums=(1, 4))(plant, ctrl, g, scen, cfg)
    assert float(cost(g, plant, scen)) == float(jf.Objective().value(terms, 1))
    assert bool(ctrl.valid(g)) and not bool(ctrl.valid(g._replace(gamma=2.0)))


def test_the_pure_cost_and_simulate_batch_check_concrete_plants_and_scenarios():
    import jax.numpy as jnp
    import pytest

    plant, ctrl = jf.plants.finger(), jf.controllers.get("ndo_pid")
    cfg = jf.SimConfig(t_final=0.05).resolve(plant)
    cost = jf.make_cost(ctrl, cfg)
    bad = plant._replace(torque_limit=jnp.asarray([jnp.inf]))
    with pytest.raises(ValueError, match="plant.torque_limit must be finite and > 0"):
        cost(ctrl.default_gains, bad, jf.scenarios.nominal())
    noisy = jf.scenarios.gaussian_noise()
    negative = noisy._replace(disturbance=noisy.disturbance._replace(noise_std=-1.0))
    with pytest.raises(ValueError, match="noise_std must be >= 0"):
        cost(ctrl.default_gains, plant, negative)
    with pytest.raises(ValueError, match="plant.torque_limit must be finite"):
        jf.rollout.simulate_batch(bad, ctrl, ctrl.default_gains, [noisy], cfg)
