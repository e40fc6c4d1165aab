"""The closed-loop rollout: JAX contract, analytic checks, stability, divergence (float64).

Short horizons throughout (<= 2 s, except the 6 s tracking check on the one-joint finger), and
one shared configuration for the one-joint finger (`run_finger`), so that each controller's
rollout compiles once; compilation dominates the module's run time.
"""

import functools
import math
import re
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import rollout
from jaxfinger.controllers import Bound, Controller, ControlOutput

S = jf.scenarios
PAPER = jf.controllers.PAPER_CONTROLLERS


def tree_allclose(a, b, rtol, atol=0.0):
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=atol)


def assert_trajectory_finite(traj):
    """Every recorded value is finite (`t_diverged` is `inf` by design when nothing blew up)."""
    chex.assert_tree_all_finite(traj._replace(t_diverged=jnp.zeros(())))


def as_arrays(gains):
    """Gains with array leaves (what a tuner passes), so every gains pytree has one structure."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), gains)


def stack(trees):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *trees)


# Gains with a positive boundary layer make the cost smooth enough for finite differences.
SMOOTH = {"ndo_nftsm": dict(phi=0.05), "ndo_erlsmc": {}, "na_smc": dict(phi=0.05), "ndo_pid": {}}


# --- jit / vmap / retracing -----------------------------------------------------------------

# The standard short run on the one-joint finger: every test below that simulates it uses this
# configuration (and, thanks to `simulate` casting gains and scenarios to arrays, one jit cache
# entry per controller), so the module compiles each controller's rollout once.
T_FINAL = 1.0


def run_finger(ctrl, gains=None, scen=None, **kwargs):
    return jf.simulate(jf.plants.finger(), ctrl, gains, scen, t_final=T_FINAL, **kwargs)


@pytest.mark.parametrize("name", PAPER)
@pytest.mark.slow
def test_simulate_with_and_without_jit_agree(name):
    ctrl = jf.controllers.get(name)
    scen = S.scenario(S.sine(), S.gaussian(hold=0.01), initial_error=0.05, seed=3)
    compiled = run_finger(ctrl, None, scen)
    eager = run_finger(ctrl, None, scen, jit=False)
    assert float(jnp.max(jnp.abs(compiled.tau))) > 1e-3  # the loop does something
    tree_allclose(compiled, eager, rtol=1e-9, atol=1e-12)


@pytest.fixture(scope="module")
def nftsm_cost():
    """NDO-NFTSM paper cost under Gaussian noise, 1 s, and four gain sets from its search space."""
    ctrl = jf.controllers.get("ndo_nftsm")
    keys = jax.random.split(jax.random.PRNGKey(7), len(ctrl.search_space))
    draws = {}
    for k, (field, rng) in zip(keys, ctrl.search_space.items(), strict=True):
        u = jax.random.uniform(k, (4,))
        draws[field] = 10 ** (math.log10(rng.lower) + u * math.log10(rng.upper / rng.lower))
    base = as_arrays(ctrl.default_gains)
    swarm = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (4,)), base)._replace(**draws)
    scen = S.gaussian_noise(seed=1)
    cost = jf.make_cost(jf.plants.finger(), ctrl, scen, t_final=T_FINAL)
    return ctrl, scen, cost, swarm


@pytest.mark.slow
def test_vmapped_cost_equals_python_loop_without_retracing(nftsm_cost):
    ctrl, scen, cost, swarm = nftsm_cost
    batched = jax.jit(jax.vmap(cost))(swarm)
    # Four calls with new gain values: AssertionError if the jitted cost is traced twice.
    single = jax.jit(chex.assert_max_traces(lambda g: cost(g), n=1))  # chex needs a function
    members = [jax.tree_util.tree_map(lambda x, i=i: x[i], swarm) for i in range(4)]
    loop = np.asarray([single(g) for g in members])
    assert np.ptp(loop) > 1e-3 * np.max(loop)  # different gains, different costs
    np.testing.assert_allclose(np.asarray(batched), loop, rtol=1e-12)
    # The cost-only scan accumulates exactly the metric of the stored trajectory.
    from_traj = [float(jf.metrics.paper_cost(run_finger(ctrl, g, scen))) for g in members]
    np.testing.assert_allclose(loop, from_traj, rtol=1e-12)


def test_simulate_compiles_once_for_new_gain_values():
    """Default gains (Python floats) and tuned gains (arrays) share one compilation."""
    ctrl = jf.controllers.get("ndo_pid")
    scen = S.nominal()
    first = run_finger(ctrl, ctrl.default_gains, scen)
    size = rollout._run_jit._cache_size()
    second = run_finger(ctrl, ctrl.gains(kp=80.0), scen)
    third = run_finger(ctrl, as_arrays(ctrl.default_gains)._replace(kd=3.0), scen)
    assert rollout._run_jit._cache_size() == size
    assert not np.allclose(first.tau, second.tau)
    assert not np.allclose(first.tau, third.tau)


@pytest.mark.slow
def test_vmap_over_plants_equals_loop():
    ctrl = jf.controllers.get("ndo_nftsm")
    base = jf.plants.finger()
    stiffness = jnp.array([2.0, 3.5, 5.0])  # N m/rad; 1 RK4 substep is stable for all three
    scen = S.scenario(S.sine(), initial_error=0.05)

    def run(ks, **kwargs):
        plant = base._replace(tendon_stiffness=ks[None])
        return jf.simulate(plant, ctrl, None, scen, t_final=T_FINAL, substeps=1, **kwargs)

    batched = jax.vmap(lambda ks: run(ks, model="flexible"))(stiffness)
    for i, ks in enumerate(stiffness):
        one = run(ks)
        tree_allclose(jax.tree_util.tree_map(lambda x, i=i: x[i], batched), one, rtol=1e-10)
    spread = np.ptp(np.asarray(batched.theta - batched.q), axis=0)
    assert spread.max() > 1e-4  # the tendon stiffness really matters


@pytest.mark.slow
def test_vmap_over_noise_keys_equals_loop():
    ctrl = jf.controllers.get("ndo_erlsmc")
    keys = jax.random.split(jax.random.PRNGKey(11), 4)
    scens = [S.gaussian_noise(hold=0.01)._replace(key=k) for k in keys]
    batched = jax.vmap(lambda sc: run_finger(ctrl, None, sc))(stack(scens))
    for i, sc in enumerate(scens):
        tree_allclose(
            jax.tree_util.tree_map(lambda x, i=i: x[i], batched),
            run_finger(ctrl, None, sc),
            rtol=1e-10,
        )
    tau_d = np.asarray(batched.tau_d[:, :, 0, 0])
    assert not np.allclose(tau_d[0], tau_d[1]) and not np.allclose(tau_d[1], tau_d[2])


# --- gradients -------------------------------------------------------------------------------


@pytest.fixture(scope="module", params=PAPER)
def gradient_case(request):
    """ISE over 0.4 s on the finger, starting exactly on the reference without disturbance."""
    ctrl = jf.controllers.get(request.param)
    cost = jf.make_cost(jf.plants.finger(), ctrl, S.nominal(), t_final=0.4, objective="ise")
    return ctrl, jax.jit(cost), jax.jit(jax.grad(cost))


@pytest.mark.slow
def test_gradient_is_finite_at_zero_error_and_zero_surface(gradient_case):
    """At t = 0, `e = e' = s = 0`: `|s|^p`, `sig(e')^(2-gamma)` must not give NaN gradients."""
    ctrl, _, grad = gradient_case
    traj = run_finger(ctrl, None, S.nominal())
    np.testing.assert_array_equal(np.asarray(traj.e[0]), 0.0)
    np.testing.assert_array_equal(np.asarray(traj.s[0]), 0.0)
    for gains in (ctrl.default_gains, ctrl.gains(**SMOOTH[ctrl.name])):
        g = grad(as_arrays(gains))
        chex.assert_tree_all_finite(g)
        assert any(float(jnp.abs(x)) > 0 for x in jax.tree_util.tree_leaves(g))


@pytest.mark.slow
def test_gradient_matches_central_finite_differences(gradient_case):
    ctrl, cost, grad = gradient_case
    gains = as_arrays(ctrl.gains(**SMOOTH[ctrl.name]))
    ad = grad(gains)
    for field in gains._fields:
        value = float(getattr(gains, field))
        h = 1e-4 * abs(value)

        def f(x, field=field):
            return float(cost(gains._replace(**{field: jnp.asarray(x)})))

        # Fourth-order central difference (Richardson): truncation O(h^4), well below 1e-5.
        fd = (8 * (f(value + h) - f(value - h)) - (f(value + 2 * h) - f(value - 2 * h))) / (12 * h)
        np.testing.assert_allclose(float(getattr(ad, field)), fd, rtol=1e-5, err_msg=field)


# --- analytic rollouts -----------------------------------------------------------------------


class Push(NamedTuple):
    tau: jax.Array | float = 0.01  # N m


def _push_step(gains, nominal, state, obs):
    tau = jnp.broadcast_to(gains.tau, obs.q.shape)
    return ControlOutput(tau, jnp.zeros_like(tau), jnp.zeros_like(tau)), state


CONSTANT_TORQUE = Controller(
    name="constant_torque",
    init=lambda gains, nominal, obs: (),
    step=_push_step,
    default_gains=Push(),
    bounds={"tau": Bound(-math.inf)},
    search_space={},
)


@pytest.mark.slow
def test_rigid_joint_under_constant_torque_is_a_parabola():
    """`(J + M) q'' = tau` (motor inertia folded in, no friction, gravity or spring)."""
    plant = jf.plants.finger()
    zero = jnp.zeros_like(plant.link_damping)
    plant = plant._replace(
        gravity=jnp.zeros_like(plant.gravity),
        link_damping=zero,
        motor_damping=zero,
        spring_stiffness=zero,
    )
    scen = S.scenario(S.Reference(), initial_velocity_error=-0.5)  # q(0) = 0, q'(0) = 0.5
    traj = jf.simulate(plant, CONSTANT_TORQUE, Push(0.01), scen, t_final=1.0, model="rigid")
    inertia = float(plant.link_inertia[0] + plant.mass[0] * plant.com[0] ** 2)
    inertia += float(plant.motor_inertia[0])
    t = np.asarray(traj.t)
    np.testing.assert_allclose(traj.q[:, 0], 0.5 * t + 0.01 * t**2 / (2 * inertia), rtol=1e-10)
    np.testing.assert_allclose(traj.qd[:, 0], 0.5 + 0.01 * t / inertia, rtol=1e-10)
    np.testing.assert_array_equal(np.asarray(traj.theta), np.asarray(traj.q))
    assert float(traj.q[-1, 0]) > 10.0  # a long way: the check is not near-trivial


# --- substeps and stability ------------------------------------------------------------------


@functools.cache
def default_substeps(name, integrator="rk4"):
    """`SimConfig.resolve`'s default substep count for a preset (cached: eager linearisation)."""
    plant = jf.plants.get(name)
    cfg = jf.SimConfig(t_final=1.0, dt=1e-3, integrator=integrator).resolve(plant)
    model = "rigid" if jf.plants.is_rigid(plant) else "flexible"
    assert cfg == jf.SimConfig(1.0, 1e-3, cfg.substeps, integrator, model)
    assert cfg.n_steps == 1000 and cfg.resolved
    return cfg.substeps


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
@pytest.mark.parametrize("name", ["finger", "finger3", "liu"])
@pytest.mark.slow
def test_recommended_substeps_are_stable(name, integrator):
    plant = jf.plants.get(name)
    n = default_substeps(name, integrator)
    rigid = jf.plants.is_rigid(plant)
    assert jf.stability.step_spectral_radius(plant, 1e-3 / n, integrator, rigid) <= 1.0 + 1e-9
    if name == "finger3" and integrator == "rk4":
        assert n == 8  # the distal tendon-damping mode, 1.5e4 1/s (docstring)


def stiff_tendon_plant():
    plant = jf.plants.finger()
    return plant._replace(tendon_stiffness=1e4 * jnp.ones_like(plant.tendon_stiffness))


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_unstable_substeps_are_rejected_with_a_working_value(integrator):
    plant = stiff_tendon_plant()  # tendon mode about 1e4 rad/s
    kwargs = dict(t_final=0.1, dt=1e-3, integrator=integrator, model="flexible")
    with pytest.raises(ValueError, match=r"substeps=1 .*unstable.*use substeps >= (\d+)") as err:
        jf.SimConfig(substeps=1, **kwargs).resolve(plant)
    needed = int(re.search(r"use substeps >= (\d+)", str(err.value)).group(1))
    assert needed > 1
    assert jf.SimConfig(substeps=needed, **kwargs).resolve(plant).substeps == needed
    with pytest.raises(ValueError, match="unstable"):  # the suggestion is the smallest one
        jf.SimConfig(substeps=needed - 1, **kwargs).resolve(plant)
    recommended = jf.SimConfig(substeps=None, **kwargs).resolve(plant).substeps
    assert recommended >= needed


@pytest.mark.slow
def test_stiff_plant_with_recommended_substeps_tracks():
    ctrl = jf.controllers.get("ndo_erlsmc")
    traj = jf.simulate(stiff_tendon_plant(), ctrl, None, S.nominal(), t_final=0.1)
    assert not bool(traj.diverged)
    assert_trajectory_finite(traj)
    assert traj.tau_d.shape[1] == jf.stability.recommended_substeps(stiff_tendon_plant(), 1e-3)


# --- divergence ------------------------------------------------------------------------------


@pytest.mark.slow
def test_paper_step_on_the_finger_diverges_and_is_flagged():
    """-5 N m is 5.5x the finger's 0.9 N m torque limit: nothing can hold it."""
    plant, ctrl = jf.plants.finger(), jf.controllers.get("ndo_nftsm")
    scen = S.step_disturbance(-5.0)
    traj = jf.simulate(plant, ctrl, None, scen, t_final=2.0)
    assert bool(traj.diverged)
    t_div = float(traj.t_diverged)
    assert 0.0 < t_div <= 2.0
    assert_trajectory_finite(traj)
    chex.assert_tree_all_finite(traj.t_diverged)
    # The state is frozen at its last finite value after the blow-up.
    after = np.asarray(traj.t) >= t_div
    assert after.sum() > 10
    q_after = np.asarray(traj.q)[after]
    np.testing.assert_array_equal(q_after, np.broadcast_to(q_after[0], q_after.shape))
    assert float(np.max(np.abs(traj.q))) > 10.0  # it really ran away before the freeze
    assert math.isinf(float(jf.make_cost(plant, ctrl, scen, t_final=2.0)(ctrl.default_gains)))


def test_a_tracking_rollout_is_not_flagged():
    traj = run_finger(jf.controllers.get("ndo_nftsm"))
    assert not bool(traj.diverged)
    assert math.isinf(float(traj.t_diverged))


# --- closed-loop sanity ----------------------------------------------------------------------


DISTURBANCES = ("none", "gaussian", "step", "sine")


def disturbance_batch(plant, reference):
    """The four disturbance kinds, stacked for one `vmap` (one compilation per plant).

    The step is 25 % of the smallest actuator limit, capped at 1 N m: Liu's plant has a
    placeholder 1e3 N m limit, and without an observer NA-SMC cannot hold its paper-size
    -5 N m step with the Table 1 gains: the RBF nodes (width 5) lose the error once it grows,
    and it drifts at about 16 rad/s until the rollout is flagged as diverged (100 rad).
    """
    step = -0.25 * min(float(jnp.min(plant.torque_limit)), 4.0)
    parts = [S.no_disturbance(), S.gaussian(), S.constant(step), S.sinusoid(0.05)]
    to_float = lambda d: jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), d)  # noqa: E731
    return stack([S.scenario(reference, to_float(d), seed=1) for d in parts])


# Bound on max |e| over the run, rad: below the 1.57 rad flexion range of every finger joint, so
# a closed loop that lost the finger (left its range around the reference) fails. With the Table
# 1 gains, designed for a 20x heavier plant, the observer-free NA-SMC has transients near 1 rad
# on the light finger under the step; NDO-NFTSM, the paper's law, gets the tighter bound.
MAX_ERROR = 1.5
MAX_ERROR_NFTSM = 0.3


@pytest.mark.parametrize("name", PAPER)
@pytest.mark.parametrize("plant_name", ["finger", "finger3", "liu"])
@pytest.mark.slow
def test_closed_loop_sanity(plant_name, name):
    plant = jf.plants.get(plant_name)
    ctrl = jf.controllers.get(name)
    # finger3: an in-range reference (PIP/DIP cannot extend past 0 rad).
    reference = S.sine(amplitude=0.5, offset=0.6) if plant_name == "finger3" else S.sine()
    batch = disturbance_batch(plant, reference)
    substeps = default_substeps(plant_name)

    def run(scen):
        return jf.simulate(plant, ctrl, None, scen, t_final=1.0, substeps=substeps)

    trajs = jax.vmap(run)(batch)
    n, k = jf.plants.n_joints(plant), len(DISTURBANCES)
    chex.assert_shape(trajs.q, (k, 1000, n))
    chex.assert_shape(trajs.tau_d, (k, 1000, substeps, n))
    assert not np.any(np.asarray(trajs.diverged)), plant_name
    assert_trajectory_finite(trajs)
    max_error = np.max(np.abs(np.asarray(trajs.e)), axis=(1, 2))
    bound = MAX_ERROR_NFTSM if name == "ndo_nftsm" else MAX_ERROR
    assert np.all(max_error < bound), dict(zip(DISTURBANCES, max_error, strict=True))
    limit = np.asarray(plant.torque_limit)
    assert np.all(np.abs(np.asarray(trajs.tau)) <= limit + 1e-12)


@pytest.mark.slow
def test_nftsm_tracks_the_nominal_sine_on_the_finger():
    traj = jf.simulate(jf.plants.finger(), jf.controllers.get("ndo_nftsm"), None, S.nominal())
    assert traj.t.shape == (6000,)
    mae = float(jf.metrics.mae(traj))
    assert mae < 5e-3
    assert float(jf.metrics.mae(traj, t_start=1.0)) < 5e-3


# --- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        (dict(t_final=0.0), ValueError, r"t_final must be a finite number > 0"),
        (dict(t_final=-1.0), ValueError, r"t_final must be a finite number > 0"),
        (dict(t_final=math.inf), ValueError, r"t_final must be a finite number > 0"),
        (dict(dt=0.0), ValueError, r"dt must be a number in \(0, t_final=1\.0\]"),
        (dict(dt=-1e-3), ValueError, r"dt must be a number in \(0, t_final=1\.0\]"),
        (dict(substeps=0), ValueError, r"substeps must be an integer >= 1"),
        (dict(substeps=1.5), ValueError, r"substeps must be an integer >= 1"),
        (dict(integrator="rk45"), ValueError, r"unknown integrator 'rk45'.*\['euler', 'rk4'\]"),
        (dict(model="soft"), ValueError, r"model must be 'auto', 'flexible' or 'rigid'"),
    ],
)
def test_bad_simulation_settings_are_rejected(kwargs, error, message):
    ctrl = jf.controllers.get("ndo_nftsm")
    settings = dict(t_final=1.0) | kwargs
    with pytest.raises(error, match=message):
        jf.simulate(jf.plants.finger(), ctrl, None, S.nominal(), **settings)
    with pytest.raises(error, match=message):
        jf.make_cost(jf.plants.finger(), ctrl, S.nominal(), **settings)


def test_bad_gains_and_objective_are_rejected():
    ctrl = jf.controllers.get("ndo_nftsm")
    with pytest.raises(TypeError, match=r"expects gains of type NFTSMGains"):
        jf.simulate(jf.plants.finger(), ctrl, jf.controllers.get("ndo_pid").default_gains)
    with pytest.raises(ValueError, match=r"gamma=2\.5 is outside its allowed range \(1, 2\)"):
        jf.simulate(jf.plants.finger(), ctrl, ctrl.default_gains._replace(gamma=2.5))
    with pytest.raises(ValueError, match=r"unknown objective 'rmse'; valid: \['paper', 'mse'"):
        jf.make_cost(jf.plants.finger(), ctrl, objective="rmse")
    with pytest.raises(ValueError, match=r"infinite tendon_stiffness: use model='rigid'"):
        jf.simulate(jf.plants.liu(), ctrl, model="flexible", t_final=0.1)


@pytest.mark.parametrize("kind", jf.sim.objective.KINDS)
@pytest.mark.slow
def test_every_objective_equals_its_trajectory_metric(kind):
    """The cost path's accumulated integrals give the stored trajectory's metric, any window."""
    plant, ctrl = jf.plants.finger(), jf.controllers.get("ndo_erlsmc")
    scen = S.gaussian_noise(seed=2)
    window = (0.2, 0.8)
    objective = jf.Objective(kind, weights=(0.7, 0.3), window=window)
    cost = jf.make_cost(plant, ctrl, scen, t_final=1.0, objective=objective)
    traj = jf.simulate(plant, ctrl, None, scen, t_final=1.0)
    metric = {
        "paper": lambda: jf.metrics.paper_cost(traj, 0.7, 0.3, *window),
        "mse": lambda: jf.metrics.mse(traj, *window),
        "mae": lambda: jf.metrics.mae(traj, *window),
        "iae": lambda: jf.metrics.iae(traj, *window),
        "ise": lambda: jf.metrics.ise(traj, *window),
        "itae": lambda: jf.metrics.itae(traj, *window),
    }[kind]()
    np.testing.assert_allclose(float(cost(ctrl.default_gains)), float(metric), rtol=1e-12)


@pytest.mark.parametrize(
    "settings, match",
    [
        (dict(t_final=True), "t_final"),
        (dict(t_final=1e9, dt=1e-3), "int32"),
        (dict(dt=0.0), "dt"),
        (dict(substeps=0), "substeps"),
        (dict(integrator="rk5"), "integrator"),
        (dict(model="soft"), "model"),
    ],
)
def test_sim_config_rejects_bad_settings_with_the_name(settings, match):
    with pytest.raises(ValueError, match=match):
        jf.SimConfig(**settings)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(kind="l1"), "objective"),
        (dict(window=(0.5, 0.2)), "empty window"),
        (dict(window=(0.5,)), "window"),
        (dict(weights=(1.0, float("nan"))), "finite"),
    ],
)
def test_objective_rejects_bad_settings_with_the_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jf.Objective(**kwargs)


@pytest.mark.slow
def test_pure_cost_is_one_program_for_every_plant_and_scenario():
    """`make_cost(controller, config)` is cached; plant and scenario are data (no retrace)."""
    ctrl = jf.controllers.get("ndo_pid")
    plant = jf.plants.finger()
    config = jf.SimConfig(t_final=0.2).resolve(plant)
    cost = jf.make_cost(ctrl, config, jf.Objective("mse"))
    assert jf.make_cost(ctrl, config, "mse") is cost
    gains = as_arrays(ctrl.default_gains)
    traced = jax.jit(chex.assert_max_traces(cost, n=1))
    stiff = plant._replace(tendon_stiffness=plant.tendon_stiffness * 2.0)
    values = [
        float(traced(gains, p, S.gaussian_noise(seed=s))) for p in (plant, stiff) for s in (0, 1)
    ]
    assert len(set(values)) == 4  # four different data, four different costs, one trace
    bound = jf.make_cost(plant, ctrl, S.gaussian_noise(seed=1), config, objective="mse")
    assert float(bound(gains)) == pytest.approx(values[1], rel=1e-12)
    with pytest.raises(ValueError, match="resolved"):
        jf.make_cost(ctrl, jf.SimConfig(t_final=0.2))


def test_a_plant_unstable_at_rest_gets_substeps_instead_of_a_hang():
    # the spring rest at 1.5 rad with no spring: gravity tips the resting link over (a real
    # eigenvalue of +0.53 1/s); every step then grows by about exp(0.53 h), and the substep
    # search must accept that growth instead of searching forever for a radius <= 1
    plant = jf.plants.finger()
    plant = plant._replace(
        spring_rest=jnp.full_like(plant.spring_rest, 1.5),
        spring_stiffness=jnp.zeros_like(plant.spring_stiffness),
    )
    growth = float(np.max(jf.stability.plant_eigenvalues(plant).real))
    assert growth > 0.1
    n = jf.stability.recommended_substeps(plant, 1e-3)
    assert n == 1
    radius = jf.stability.step_spectral_radius(plant, 1e-3, "rk4")
    assert 1.0 < radius <= np.exp(growth * 1e-3) * (1 + 1e-6)
    assert jf.SimConfig(t_final=0.1).resolve(plant).substeps == 1
    assert jf.stability.step_is_stable(plant, 1e-3, "rk4")
    # a step that grows faster than its plant is still refused
    assert not jf.stability.step_is_stable(stiff_tendon_plant(), 1e-3, "rk4")
