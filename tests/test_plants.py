"""Physics of jaxfinger.plants: energy, Lagrangian structure, gravity, equilibria (float64).

The flexible-joint model is paper eqs. (1)-(2) with link friction and a return spring; every
test checks a property that follows from mechanics alone (conservation, symmetry, analytic
solutions), against code written here independently of the package's implementation.
"""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfinger import integrators, plants
from jaxfinger.dynamics import joint_plant
from jaxfinger.dynamics.plants import PlantState


@functools.partial(jax.jit, static_argnames=("n_steps", "integrator"))
def integrate(plant, state, tau, tau_d, h, n_steps, integrator="rk4"):
    """Open-loop flexible plant under a constant torque: the `n_steps` states after `state`."""
    step = integrators.get(integrator)

    def accel(x, v):
        return plants.acceleration(plant, PlantState(x[0], v[0], x[1], v[1]), tau, tau_d)

    def body(carry, _):
        x, v = step(accel, *carry, h)
        return (x, v), PlantState(x[0], v[0], x[1], v[1])

    carry = ((state.q, state.theta), (state.qd, state.thetad))
    _, states = jax.lax.scan(body, carry, None, length=n_steps)
    return states


def conservative(plant, gravity=False, return_spring=False):
    """The plant with every dissipative term (and optionally gravity / return spring) removed."""
    zero = jnp.zeros_like(plant.link_damping)
    return plant._replace(
        link_damping=zero,
        motor_damping=zero,
        tendon_damping=zero,
        spring_stiffness=plant.spring_stiffness if return_spring else zero,
        gravity=plant.gravity if gravity else jnp.zeros_like(plant.gravity),
    )


@jax.jit
def energies(plant, states):
    return jax.vmap(lambda s: plants.energy(plant, s))(states)


def relative_energy_error(plant, state0, states):
    e0 = plants.energy(plant, state0)
    return np.abs(np.asarray(energies(plant, states)) / float(e0) - 1.0)


# --- energy ----------------------------------------------------------------------------------

STATE1 = dict(q=[0.3], qd=[1.0], theta=[0.35], thetad=[-0.5])
STATE3 = dict(
    q=[0.3, 0.5, 0.2], qd=[1.0, -2.0, 3.0], theta=[0.35, 0.45, 0.25], thetad=[-0.5, 0.5, 1]
)


def make_state(values):
    return PlantState(*(jnp.asarray(values[k], dtype=float) for k in PlantState._fields))


@pytest.fixture(scope="module")
def finger_runs():
    """RK4 and semi-implicit Euler runs of the undamped, unforced one-joint finger, 1 s."""
    plant = conservative(plants.finger())
    s0 = make_state(STATE1)
    zero = jnp.zeros(1)
    # omega h = 0.023 for the tendon mode (234 rad/s once the damping is removed).
    runs = {name: integrate(plant, s0, zero, zero, 1e-4, 10_000, name) for name in ("rk4", "euler")}
    return plant, s0, runs


def test_flexible_joint_conserves_energy_rk4(finger_runs):
    plant, s0, runs = finger_runs
    err = relative_energy_error(plant, s0, runs["rk4"])
    # The exchange between link, tendon and motor is real (the test would be empty otherwise).
    tendon = np.asarray(runs["rk4"].theta - runs["rk4"].q)
    assert np.ptp(tendon) > 0.05
    assert err.max() < 1e-7


def test_semi_implicit_euler_energy_error_is_bounded_not_drifting(finger_runs):
    plant, s0, runs = finger_runs
    err = relative_energy_error(plant, s0, runs["euler"])
    first, second = err[:5000].max(), err[5000:].max()
    # First order: an O(omega h) oscillation (omega h = 0.023), but symplectic: no secular growth
    # from the first half second to the second (an explicit Euler would grow exponentially).
    assert 1e-4 < first < 0.03
    assert second < 1.01 * first


@pytest.mark.slow
def test_coupled_finger3_with_gravity_conserves_energy():
    plant = conservative(plants.finger3(), gravity=True, return_spring=True)
    s0 = make_state(STATE3)
    zero = jnp.zeros(3)
    states = integrate(plant, s0, zero, zero, 1e-5, 10_000)  # 0.1 s
    # Gravity does work on the links along the way: potential energy really changes.
    v_g = jax.jit(jax.vmap(plants.potential_gravity, in_axes=(None, 0)))(plant, states.q)
    assert np.ptp(np.asarray(v_g)) > 1e-4 * float(plants.energy(plant, s0))
    assert relative_energy_error(plant, s0, states).max() < 1e-8


# --- Lagrangian structure of the three-link chain ---------------------------------------------


def com_positions(plant, q):
    """Centres of mass of a planar serial chain, (n, 2), written out joint by joint."""
    phi = jnp.cumsum(q)
    out, joint = [], jnp.zeros(2)
    for i in range(q.shape[0]):
        u = jnp.stack([jnp.cos(phi[i]), jnp.sin(phi[i])])
        out.append(joint + plant.com[i] * u)
        joint = joint + plant.length[i] * u
    return jnp.stack(out)


def kinetic_energy(plant, q, qd):
    """`sum_i m_i |v_i|^2 / 2 + I_i phi_i'^2 / 2`, from the COM velocities (not from J(q))."""
    _, v = jax.jvp(lambda q_: com_positions(plant, q_), (q,), (qd,))
    omega = jnp.cumsum(qd)
    return 0.5 * jnp.sum(plant.mass * jnp.sum(v**2, axis=-1)) + 0.5 * jnp.sum(
        plant.link_inertia * omega**2
    )


@jax.jit
def chain_terms(plant, q, qd):
    """Package terms and their independent counterparts at one configuration."""
    _, jdot = jax.jvp(lambda q_: plants.inertia_matrix(plant, q_), (q,), (qd,))

    def momentum(q_):
        return jax.grad(kinetic_energy, argnums=2)(plant, q_, qd)

    # Lagrange: C q' = d/dt (dT/dq') - dT/dq at q'' = 0.
    _, dp_dt = jax.jvp(momentum, (q,), (qd,))
    return dict(
        j=plants.inertia_matrix(plant, q),
        hessian=jax.hessian(lambda v: kinetic_energy(plant, q, v))(qd),
        jdot=jdot,
        c=plants.coriolis_matrix(plant, q, qd),
        cqd=plants.coriolis_vector(plant, q, qd),
        lagrange_cqd=dp_dt - jax.grad(kinetic_energy, argnums=1)(plant, q, qd),
        g=plants.gravity_torque(plant, q),
        grad_v=jax.grad(plants.potential_gravity, argnums=1)(plant, q),
    )


@pytest.fixture(scope="module")
def chain():
    """`chain_terms` of `finger3()` at 8 random configurations (leading axis)."""
    kq, kv = jax.random.split(jax.random.PRNGKey(3))
    q = jax.random.uniform(kq, (8, 3), minval=-math.pi, maxval=math.pi)
    qd = jax.random.normal(kv, (8, 3)) * 3.0
    plant = plants.finger3()
    terms = jax.vmap(chain_terms, in_axes=(None, 0, 0))(plant, q, qd)
    return plant, np.asarray(q), np.asarray(qd), {k: np.asarray(v) for k, v in terms.items()}


@pytest.mark.slow
def test_inertia_matrix_is_spd_and_is_the_kinetic_energy_hessian(chain):
    _, _, _, t = chain
    j = t["j"]
    np.testing.assert_allclose(j, np.swapaxes(j, 1, 2), rtol=0, atol=1e-18)
    assert np.linalg.eigvalsh(j).min() > 0
    np.testing.assert_allclose(j, t["hessian"], rtol=1e-12, atol=1e-18)


@pytest.mark.slow
def test_jdot_minus_two_c_is_skew_symmetric(chain):
    _, _, _, t = chain
    n = t["jdot"] - 2.0 * t["c"]
    assert np.abs(t["jdot"]).max() > 1e-6  # the configurations really move J
    np.testing.assert_allclose(n, -np.swapaxes(n, 1, 2), rtol=0, atol=1e-17)


@pytest.mark.slow
def test_coriolis_matches_lagrange_equations(chain):
    """`C q'` equals `d/dt (dT/dq') - dT/dq`, with `T` from the COM velocities, not `J(q)`."""
    _, _, qd, t = chain
    got = np.einsum("bij,bj->bi", t["c"], qd)
    assert np.abs(got).max() > 1e-4
    np.testing.assert_allclose(got, t["lagrange_cqd"], rtol=1e-10, atol=1e-16)


@pytest.mark.slow
def test_coriolis_vector_is_the_christoffel_matrix_times_velocity(chain):
    """The dynamics' closed-form `C q'` (`coriolis_vector`) equals the Christoffel matrix times
    `q'` and Lagrange's equations from the COM velocities."""
    _, _, qd, t = chain
    np.testing.assert_allclose(
        t["cqd"], np.einsum("bij,bj->bi", t["c"], qd), rtol=1e-12, atol=1e-16
    )
    np.testing.assert_allclose(t["cqd"], t["lagrange_cqd"], rtol=1e-10, atol=1e-16)


@pytest.mark.slow
def test_inertia_matrix_matches_the_com_jacobian_form():
    """The entry-by-entry `J(q)` equals `sum_i m_i Jv_i^T Jv_i + I_i Jw_i^T Jw_i` with `Jv_i`
    the autodiff Jacobian of the COM positions."""
    plant = plants.finger3()
    q = jnp.array([0.4, -1.1, 2.3])
    jv = jax.jacfwd(lambda q_: joint_plant._com_positions(plant, q_))(q)
    jw = jnp.tril(jnp.ones((3, 3)))
    expected = jnp.einsum("i,iak,ial->kl", plant.mass, jv, jv) + jnp.einsum(
        "i,ik,il->kl", plant.link_inertia, jw, jw
    )
    np.testing.assert_allclose(plants.inertia_matrix(plant, q), expected, rtol=1e-13)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_solve_spd_matches_numpy(n):
    from jaxfinger._math import solve_spd

    rng = np.random.default_rng(n)
    m = rng.normal(size=(n, n))
    a = m @ m.T + n * np.eye(n)
    b = rng.normal(size=n)
    got = np.asarray(solve_spd(jnp.asarray(a), jnp.asarray(b)))
    np.testing.assert_allclose(got, np.linalg.solve(a, b), rtol=1e-10)


def test_one_joint_coriolis_vanishes_and_inertia_is_parallel_axis():
    plant = plants.finger()
    q, qd = jnp.array([0.7]), jnp.array([2.0])
    assert float(plants.coriolis_matrix(plant, q, qd)[0, 0]) == 0.0
    expected = plant.link_inertia + plant.mass * plant.com**2
    np.testing.assert_allclose(plants.inertia_matrix(plant, q)[0, 0], expected[0], rtol=1e-14)


@pytest.mark.slow
def test_finger_is_the_extended_finger3_about_the_mcp():
    one, three = plants.finger(), plants.finger3()
    j3 = plants.inertia_matrix(three, jnp.zeros(3))
    np.testing.assert_allclose(plants.inertia_matrix(one, jnp.zeros(1))[0, 0], j3[0, 0], rtol=1e-12)
    for angle in (-0.2, 0.4, 1.3):
        g1 = plants.gravity_torque(one, jnp.array([angle]))[0]
        g3 = plants.gravity_torque(three, jnp.array([angle, 0.0, 0.0]))[0]
        np.testing.assert_allclose(g1, g3, rtol=1e-12)
    np.testing.assert_allclose(one.jbar, plants.inertia_matrix(one, one.spring_rest)[0] + 2e-4)


# --- gravity ---------------------------------------------------------------------------------


def gravity_by_hand(plant, q):
    """`G_i = g sum_{j>=i} m_j dy_j/dq_i` of the planar chain, written joint by joint.

    `dy_j/dq_i = sum_{i<=k<j} l_k cos(phi_k) + c_j cos(phi_j)` with `phi` the absolute angles;
    independent of the autodiff in `plants.gravity_torque`.
    """
    m, l, c, g = (np.asarray(x) for x in (plant.mass, plant.length, plant.com, plant.gravity))
    phi = np.cumsum(np.asarray(q))
    n = len(m)
    out = np.zeros(n)
    for i in range(n):
        for j in range(i, n):
            out[i] += g * m[j] * (np.sum(l[i:j] * np.cos(phi[i:j])) + c[j] * np.cos(phi[j]))
    return out


@pytest.mark.slow
def test_gravity_torque_three_links_matches_hand_derivation(chain):
    plant, q, _, t = chain
    for qi, gi in zip(q, t["g"], strict=True):
        np.testing.assert_allclose(gi, gravity_by_hand(plant, qi), rtol=1e-12)
    np.testing.assert_allclose(t["g"], t["grad_v"], rtol=1e-12)


@pytest.mark.parametrize("angle", [-0.26, 0.0, 0.8, 1.57])
def test_gravity_torque_one_link_is_analytic_and_the_potential_gradient(angle):
    plant = plants.finger()
    q = jnp.array([angle])
    analytic = float(plant.gravity * plant.mass[0] * plant.com[0] * math.cos(angle))
    np.testing.assert_allclose(float(plants.gravity_torque(plant, q)[0]), analytic, rtol=1e-14)
    grad = jax.grad(lambda q_: plants.potential_gravity(plant, q_))(q)
    np.testing.assert_allclose(float(grad[0]), analytic, rtol=1e-12)


# --- equilibria ------------------------------------------------------------------------------


@pytest.mark.slow
def test_rest_with_gravity_off_and_no_input_stays_put():
    """At the return-spring rest (away from q = 0), tendon slack, no gravity or input."""
    plant = plants.finger3()
    plant = plant._replace(
        gravity=jnp.zeros_like(plant.gravity), spring_rest=jnp.array([0.3, 0.2, 0.1])
    )
    rest = plants.rest_state(plant, plant.spring_rest, jnp.zeros(3))
    np.testing.assert_array_equal(np.asarray(rest.theta), np.asarray(plant.spring_rest))
    states = integrate(plant, rest, jnp.zeros(3), jnp.zeros(3), 1e-5, 10_000)
    for got, want in zip(states, rest, strict=True):
        np.testing.assert_allclose(np.asarray(got), np.broadcast_to(want, got.shape), atol=1e-15)
    # Displaced from the rest angle, the same plant does move: the check above is not vacuous.
    moved = integrate(
        plant, rest._replace(q=rest.q + 0.1), jnp.zeros(3), jnp.zeros(3), 1e-5, 10_000
    )
    assert np.abs(np.asarray(moved.q[-1] - moved.q[0])).max() > 1e-3


@pytest.mark.slow
def test_tendon_holding_gravity_with_constant_motor_torque_stays_put():
    """`rest_state` puts the motor where the tendon carries `G(q) + k_r (q - q_rest)`."""
    plant = plants.finger3()  # full damping, gravity and return spring
    q = jnp.array([0.4, 0.3, 0.2])
    rest = plants.rest_state(plant, q, jnp.zeros(3))
    hold = plants.tendon_torque(plant, rest)
    passive = plants.gravity_torque(plant, q) + plant.spring_stiffness * (q - plant.spring_rest)
    np.testing.assert_allclose(np.asarray(hold), np.asarray(passive), rtol=1e-12)
    assert float(jnp.min(jnp.abs(hold))) > 1e-3  # gravity really loads every joint
    qdd, thetadd = plants.acceleration(plant, rest, hold, jnp.zeros(3))
    np.testing.assert_allclose(np.asarray(qdd), 0.0, atol=1e-10)
    np.testing.assert_allclose(np.asarray(thetadd), 0.0, atol=1e-10)
    states = integrate(plant, rest, hold, jnp.zeros(3), 1e-5, 10_000)  # 0.1 s
    np.testing.assert_allclose(np.asarray(states.q), np.broadcast_to(q, states.q.shape), atol=1e-11)
    np.testing.assert_allclose(np.asarray(states.qd), 0.0, atol=1e-9)


def test_rigid_acceleration_folds_motor_inertia_and_friction():
    plant = plants.finger()
    state = plants.rest_state(plant, jnp.array([0.5]), jnp.array([2.0]), rigid=True)
    tau, tau_d = jnp.array([0.1]), jnp.array([0.02])
    qdd, thetadd = plants.acceleration(plant, state, tau, tau_d, rigid=True)
    total = plant.link_inertia + plant.mass * plant.com**2 + plant.motor_inertia
    load = (
        plant.gravity * plant.mass * plant.com * jnp.cos(0.5)
        + (plant.link_damping + plant.motor_damping) * 2.0
        + plant.spring_stiffness * (0.5 - plant.spring_rest)
    )
    np.testing.assert_allclose(
        np.asarray(qdd), np.asarray((tau - tau_d - load) / total), rtol=1e-13
    )
    np.testing.assert_array_equal(np.asarray(qdd), np.asarray(thetadd))


# --- presets and validation -----------------------------------------------------------------


def test_scale_inertia_scales_masses_and_inertias_but_not_jbar():
    plant = plants.finger3()
    big = plants.scale_inertia(plant, 1.2)
    q = jnp.array([0.3, 0.2, 0.1])
    np.testing.assert_allclose(
        plants.inertia_matrix(big, q), 1.2 * plants.inertia_matrix(plant, q), rtol=1e-13
    )
    np.testing.assert_allclose(big.motor_inertia, 1.2 * plant.motor_inertia, rtol=1e-15)
    np.testing.assert_allclose(
        plants.gravity_torque(big, q), 1.2 * plants.gravity_torque(plant, q), rtol=1e-13
    )
    np.testing.assert_array_equal(big.jbar, plant.jbar)


def test_presets_are_valid_and_liu_is_rigid():
    for name in plants.PRESETS:
        plant = plants.get(name)
        assert plants.check(plant) is plant
        assert np.all(np.asarray(plant.jbar) > 0)
    assert plants.is_rigid(plants.liu())
    assert not plants.is_rigid(plants.finger())
    np.testing.assert_allclose(plants.liu().jbar, [1.0 / 133.0], rtol=1e-14)


def test_unknown_plant_name_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown plant 'thumb'.*finger3"):
        plants.get("thumb")


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("mass", [-0.06], r"plant\.mass must be >= 0"),
        ("tendon_stiffness", [0.0], r"plant\.tendon_stiffness must be > 0"),
        ("torque_limit", [0.0], r"plant\.torque_limit must be > 0"),
        ("link_damping", [0.1, 0.2], r"plant\.link_damping must have shape \(1,\)"),
        ("q_max", [-1.0], r"plant\.q_min must be < plant\.q_max"),
    ],
)
def test_check_rejects_bad_parameters_by_name(field, value, message):
    plant = plants.finger()._replace(**{field: jnp.asarray(value)})
    with pytest.raises(ValueError, match=message):
        plants.check(plant)


# --- issue 25: one checked entry for every plant that reaches a rollout ------------------------


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("link_inertia", math.inf, "plant.link_inertia must be finite and >= 0"),
        ("length", math.inf, "plant.length must be finite and >= 0"),
        ("torque_limit", math.inf, "plant.torque_limit must be finite and > 0"),
        ("mass", math.inf, "plant.mass must be finite and > 0"),
        ("com", math.inf, "plant.com must be finite"),
        ("q_min", math.nan, "plant.q_min must be finite, or -inf / inf"),
        ("q_max", math.nan, "plant.q_max must be finite, or -inf / inf"),
        ("spring_rest", math.nan, "plant.spring_rest must be a finite angle"),
        ("gravity", math.nan, r"plant.gravity must be a finite number \(m/s\^2\)"),
        ("gravity", math.inf, r"plant.gravity must be a finite number"),
        ("tendon_stiffness", math.nan, "plant.tendon_stiffness must be"),
    ],
)
def test_inf_and_nan_fields_are_refused_by_name_before_the_eigenvalues(field, value, words):
    import jaxfinger as jf

    base = plants.finger3()
    leaf = base.gravity if field == "gravity" else getattr(base, field)
    bad = base._replace(**{field: jnp.full_like(leaf, value)})
    for call in (
        lambda: plants.check(bad),
        lambda: jf.simulate(bad, "ndo_pid", t_final=0.01),  # the eigenvalue path comes later
        lambda: jf.make_cost(bad, "ndo_pid", t_final=0.01),
        lambda: jf.sweep(["gains.K=1,2"], "ndo_pid", plant=bad, config=jf.SimConfig(t_final=0.01)),
    ):
        with pytest.raises(ValueError, match=words) as info:
            call()
        assert "\n" not in str(info.value) and "infs or NaNs" not in str(info.value)


def test_partly_infinite_stiffness_is_refused_and_the_rigid_preset_still_simulates():
    base = plants.finger3()
    mixed = base._replace(tendon_stiffness=base.tendon_stiffness.at[1].set(jnp.inf))
    with pytest.raises(ValueError, match="or inf for every joint"):
        plants.check(mixed)
    liu = plants.get("liu")
    assert plants.check(liu) is liu and plants.is_rigid(liu)
    unlimited = base._replace(q_max=jnp.full(3, jnp.inf))  # no upper limit: allowed
    assert plants.check(unlimited) is unlimited


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_tendon_plant_fields_must_be_finite():
    import jaxfinger as jf

    tp = jf.plants.get("finger_tendon")
    for field in ("pulley_radius", "f_max", "tendon_stiffness"):
        bad = tp._replace(**{field: jnp.full_like(getattr(tp, field), jnp.inf)})
        with pytest.raises(ValueError, match=f"tendon plant {field} must be finite values"):
            jf.tendons.check(bad)
    bad = tp._replace(link=tp.link._replace(gravity=jnp.asarray(jnp.nan)))
    with pytest.raises(ValueError, match="plant.gravity must be a finite number"):
        jf.simulate(bad, "ndo_pid", t_final=0.01)
    bad = tp._replace(link=tp.link._replace(q_max=jnp.full_like(tp.link.q_max, jnp.inf)))
    with pytest.raises(ValueError, match="link.q_max must be finite"):
        jf.tendons.check(bad)
