"""Tendon-space finger: one-sided tendons, tension distribution, joint stops, closed loop."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger.dynamics import contact, distribution, limits, plants, tendons
from jaxfinger.dynamics.tendons import TendonState
from jaxfinger.sim import tendon_rollout


@pytest.fixture(scope="module")
def tp():
    return tendons.finger_tendon()


def _undamped(tp):
    """Every damping and the return spring's friction zeroed (the return spring stays)."""
    zero_m, zero_n = jnp.zeros_like(tp.motor_damping), jnp.zeros_like(tp.stop_damping)
    return tp._replace(
        link=tp.link._replace(link_damping=jnp.zeros_like(tp.link.link_damping)),
        motor_damping=zero_m,
        tendon_damping=zero_m,
        stop_damping=zero_n,
    )


# --- distribution ----------------------------------------------------------------------------

PAIR2 = np.array([[0.010, -0.008, 0.0, 0.0], [0.0, 0.0, 0.007, -0.007]])  # two joints, pairs
N1 = np.array([[0.010, 0.010, 0.010, -0.010], [0.008, 0.008, 0.0, -0.006], [0.007, 0, 0, -0.004]])


# Slow (a vmapped distribution compile per routing); the infeasible cases stay fast.
@pytest.mark.slow
@pytest.mark.parametrize(
    "routing",
    [PAIR2, N1],
    ids=["antagonistic", "n+1"],
)
def test_distribution_exact_when_feasible_and_within_bounds(routing):
    rng = np.random.default_rng(0)
    n = routing.shape[0]
    f_min, f_max, f_int = 2.0, 90.0, 10.0
    r = jnp.asarray(routing)
    taus = jnp.asarray(rng.uniform(-0.03, 0.03, (50, n)))  # inside every joint's reach
    res = jax.vmap(distribution.distribute, in_axes=(None, 0, None, None, None))(
        r, taus, f_min, f_max, f_int
    )
    assert bool(res.feasible.all())
    np.testing.assert_allclose(res.tension @ r.T, taus, atol=1e-12)
    np.testing.assert_allclose(res.torque, taus, atol=1e-12)
    assert float(res.tension.min()) >= f_min - 1e-12
    assert float(res.tension.max()) <= f_max + 1e-12
    # zero torque: the internal tension, every tendon at f_internal or more, one exactly
    res = distribution.distribute(r, jnp.zeros(n), f_min, f_max, f_int)
    np.testing.assert_allclose(r @ res.tension, 0.0, atol=1e-12)
    assert float(res.tension.min()) == pytest.approx(f_int)


@pytest.mark.parametrize("routing", [PAIR2, N1], ids=["antagonistic", "n+1"])
def test_distribution_infeasible_scales_the_command_maximally(routing):
    rng = np.random.default_rng(1)
    n = routing.shape[0]
    r = jnp.asarray(routing)
    f_min, f_max = 2.0, 90.0
    n_inf = 0
    dist = jax.jit(distribution.distribute)
    for _ in range(30):
        tau = jnp.asarray(rng.uniform(-3.0, 3.0, n))  # far beyond reach (~0.2-0.9 N m)
        res = dist(r, tau, f_min, f_max, 10.0)
        assert float(res.tension.min()) >= f_min - 1e-12
        assert float(res.tension.max()) <= f_max + 1e-12
        scale = np.asarray(res.scale)
        if scale.size == 1:  # n + 1: the whole vector scaled
            np.testing.assert_allclose(res.torque, scale[0] * tau, atol=1e-10)
        else:  # pairs: per joint
            np.testing.assert_allclose(res.torque, scale * tau, atol=1e-10)
        assert not bool(res.feasible.all())
        n_inf += 1
        # maximal: 0.1 % more of the command is out of reach (brute force over alpha)
        bigger = np.asarray(res.torque) * 1.001
        groups = (
            [(slice(2 * i, 2 * i + 2), [i]) for i in range(n)]
            if scale.size > 1
            else [(slice(None), list(range(n)))]
        )
        for cols, rows in groups:
            rg = routing[np.ix_(rows, range(routing.shape[1]))][:, cols]
            fp = np.linalg.pinv(rg) @ bigger[rows]
            n0 = np.asarray(distribution.null_vector(r))[0 if scale.size == 1 else rows[0]]
            lo = np.max((f_min - fp) / n0)
            hi = np.min((f_max - fp) / n0)
            sc = scale[0] if scale.size == 1 else scale[rows[0]]
            if sc < 1:
                assert lo > hi
    assert n_inf == 30


def test_antagonistic_pair_closed_form():
    """Equal arms r: the loaded tendon carries tau/r on top of f_min when tau/2r > f_int - f_min."""
    r = jnp.asarray([[0.01, -0.01]])
    res = distribution.distribute(r, jnp.asarray([0.5]), 2.0, 90.0, 10.0)
    np.testing.assert_allclose(res.tension, [52.0, 2.0], atol=1e-12)
    res = distribution.distribute(r, jnp.asarray([0.02]), 2.0, 90.0, 10.0)
    np.testing.assert_allclose(res.tension, [11.0, 9.0], atol=1e-12)  # internal tension kept
    res = distribution.distribute(r, jnp.asarray([-2.0]), 2.0, 90.0, 10.0)
    np.testing.assert_allclose(res.tension, [2.0, 90.0], atol=1e-12)
    assert float(res.torque[0]) == pytest.approx(-0.88) and not bool(res.feasible[0])


def test_routing_checks():
    with pytest.raises(ValueError, match="routing"):  # both tendons flex: no positive null vector
        distribution.check_routing(np.array([[0.01, 0.01]]), 2.0, 90.0)
    with pytest.raises(ValueError, match="routing has shape"):
        distribution.kind(np.ones((2, 5)))
    with pytest.raises(ValueError, match="off-block"):
        distribution.check_routing(np.array([[0.01, -0.01, 0.001, 0], [0, 0, 0.01, -0.01]]), 2, 90)
    with pytest.raises(ValueError, match="f_min < f_max"):
        distribution.check_routing(np.array([[0.01, -0.01]]), 5.0, 5.0)


# --- tendons: one-sidedness, smooth option, energy -------------------------------------------


def test_tension_one_sided_and_slack_transmits_nothing(tp):
    rng = np.random.default_rng(2)
    for _ in range(20):
        st = TendonState(
            jnp.asarray(rng.uniform(-1, 2, 1)),
            jnp.asarray(rng.uniform(-5, 5, 1)),
            jnp.asarray(rng.uniform(-2, 2, 2)),
            jnp.asarray(rng.uniform(-5, 5, 2)),
        )
        assert float(jnp.min(tendons.tension(tp, st))) >= 0.0
    # extensor slack: its motor far unwound; winding it out further changes nothing
    st = tendons.rest_state(tp, jnp.asarray([0.3]), jnp.zeros(1))
    slack = st._replace(theta=st.theta.at[1].add(-0.5))
    slacker = st._replace(theta=st.theta.at[1].add(-1.0))
    f = tendons.tension(tp, slack)
    assert float(f[1]) == 0.0 and float(f[0]) > 0.0
    u = jnp.asarray([0.1, 0.1])
    a1 = tendons.acceleration(tp, slack, u, jnp.zeros(1))
    a2 = tendons.acceleration(tp, slacker, u, jnp.zeros(1))
    np.testing.assert_array_equal(a1[0], a2[0])  # link: the slack tendon transmits nothing
    # its motor only sees its own torque and damping
    np.testing.assert_allclose(
        a1[1][1], (u[1] - tp.motor_damping[1] * slack.thetad[1]) / tp.motor_inertia[1]
    )


@pytest.mark.slow
def test_smooth_tension_finite_gradients_and_limit(tp):
    def f_of(x, width):
        return tendons.one_sided(x, width)

    for width in (0.0, 0.5):
        g = jax.grad(f_of)
        for x in (-3.0, 0.0, 1e-12, 3.0):
            assert np.isfinite(float(g(jnp.asarray(x), width)))
    x = jnp.linspace(-5, 5, 101)
    smooth = f_of(x, 0.5)
    assert float(smooth.min()) > 0.0  # never negative, never exactly zero
    assert float(jnp.max(jnp.abs(smooth - jnp.maximum(x, 0)))) <= 0.5 * np.log(2) + 1e-12
    np.testing.assert_allclose(f_of(x, 1e-3), jnp.maximum(x, 0), atol=1e-3)
    # gradient w.r.t. the width too (smooth option only)
    gw = jax.grad(lambda w: jnp.sum(f_of(x, w)))(jnp.asarray(0.5))
    assert np.isfinite(float(gw))


def _energy_drift(tp, state0, t_final, substeps):
    """Drift of `E - u . theta` (constant motor torques `u` are a potential force), relative to
    the peak kinetic energy of the run."""
    n_steps = int(round(t_final / 1e-3))
    u0 = tp.pulley_radius * tendons.tension(tp, tendons.rest_state(tp, state0.q, 0 * state0.qd))
    u = jnp.tile(u0[None], (n_steps, 1))
    states, tens = tendon_rollout.open_loop(tp, state0, u, 1e-3, substeps)
    e = jax.vmap(lambda *s: tendons.energy(tp, TendonState(*s)))(*states) - states.theta @ u0

    def kinetic(q, qd, theta, thetad):
        jq = plants.inertia_matrix(tp.link, q)
        return 0.5 * qd @ jq @ qd + 0.5 * jnp.sum(tp.motor_inertia * thetad**2)

    kin = jax.vmap(kinetic)(*states)
    return float(jnp.max(jnp.abs(e - e[0])) / jnp.max(kin)), tens, states


@pytest.mark.slow
def test_energy_conserved_undamped_all_taut(tp):
    tp0 = _undamped(tp)
    st = tendons.rest_state(tp0, jnp.asarray([0.3]), jnp.zeros(1))
    st = st._replace(q=st.q + 0.05, theta=st.theta + jnp.asarray([0.04, -0.02]))
    drift, tens, _ = _energy_drift(tp0, st, 0.3, 20)
    assert float(tens.min()) > 0.0  # every tendon stayed taut
    assert drift < 1e-8, drift


@pytest.mark.slow
def test_energy_conserved_through_slack(tp):
    """Low pretension: the tendons go slack and re-tension; energy still conserved (C1 energy)."""
    tp0 = _undamped(tp)._replace(f_min=jnp.asarray([0.1, 0.1]), f_internal=jnp.asarray(0.5))
    st = tendons.rest_state(tp0, jnp.asarray([0.3]), jnp.zeros(1))
    st = st._replace(qd=st.qd + 3.0)
    drift, tens, _ = _energy_drift(tp0, st, 0.3, 20)
    assert float(tens.min()) == 0.0  # some tendon went slack
    assert float(tens.min()) >= 0.0
    assert drift < 1e-5, drift


# --- limits ----------------------------------------------------------------------------------


def test_stop_torque_pushes_back_and_never_pulls():
    qmin, qmax, k, c = jnp.asarray(-0.2), jnp.asarray(1.5), jnp.asarray(20.0), jnp.asarray(0.1)
    assert float(limits.stop_torque(jnp.asarray(0.5), jnp.asarray(3.0), qmin, qmax, k, c)) == 0
    assert float(limits.stop_torque(jnp.asarray(1.6), jnp.asarray(0.0), qmin, qmax, k, c)) < 0
    assert float(limits.stop_torque(jnp.asarray(-0.3), jnp.asarray(0.0), qmin, qmax, k, c)) > 0
    # leaving the stop fast: the damper would pull; the stop gives 0 instead
    assert float(limits.stop_torque(jnp.asarray(1.51), jnp.asarray(-50.0), qmin, qmax, k, c)) == 0
    assert float(limits.stop_torque(jnp.asarray(-0.21), jnp.asarray(50.0), qmin, qmax, k, c)) == 0
    assert bool(limits.outside_range(jnp.asarray([2.6]), qmin, qmax, 1.0))
    assert not bool(limits.outside_range(jnp.asarray([2.4]), qmin, qmax, 1.0))


@pytest.mark.slow
def test_closed_loop_hits_the_stop_counts_it_and_diverges_without_it(tp):
    ctrl = jf.controllers.get("ndo_nftsm")
    scen = jf.scenarios.nominal()._replace(reference=jf.scenarios.step_reference(2.0, 0.05))
    traj = jf.simulate(tp, ctrl, scenario=scen, t_final=0.4)
    assert isinstance(traj, tendon_rollout.TendonTrajectory)
    stats = tendon_rollout.limit_stats(traj)
    assert int(stats["limit_entries"][0]) >= 1 and float(stats["limit_time"][0]) > 0.05
    assert float(jnp.max(traj.q)) < float(tp.q_max[0]) + 0.06  # stiff stop: < 3.5 deg past
    assert float(jnp.min(traj.stop_torque)) < 0.0 and not bool(traj.diverged)
    assert float(traj.tension.min()) >= 0.0
    # no stop, a large disturbance: the finger leaves its range by > 1 rad, flagged as diverged
    loose = tp._replace(stop_stiffness=jnp.zeros(1), stop_damping=jnp.zeros(1))
    push = jf.scenarios.nominal()._replace(
        disturbance=jf.scenarios.Disturbance(constant=-2.0, constant_time=0.0)
    )
    bad = jf.simulate(loose, ctrl, scenario=push, t_final=0.4)
    assert bool(bad.diverged) and 0.0 < float(bad.t_diverged) < 0.4


# --- closed loop: equivalence with the flexible-joint finger, jit / vmap / grad ---------------


@pytest.mark.slow
def test_taut_antagonistic_pair_is_the_flexible_finger(tp):
    """All taut and feasible: finger_tendon reproduces plants.finger() to rounding."""
    ctrl = jf.controllers.get("ndo_pid")
    scen = jf.scenarios.nominal()
    tt = jf.simulate(tp, ctrl, scenario=scen, t_final=0.3)
    assert bool(tt.feasible.all()) and not bool(tt.slack.any())
    fp = plants.finger()._replace(torque_limit=tp.torque_limit)
    ft = jf.simulate(fp, ctrl, scenario=scen, t_final=0.3, substeps=tt.tau_d.shape[1])
    np.testing.assert_allclose(tt.q, ft.q, atol=1e-12)
    np.testing.assert_allclose(tt.tau, ft.tau, atol=1e-10)


def test_presets_and_get(tp):
    assert plants.get("finger_tendon").routing.shape == (1, 2)
    assert plants.n_joints(tp) == 1
    assert tp.torque_limit[0] == pytest.approx(0.88)
    # the taut pair linearises to finger(): its tendon mode is finger()'s 37.3 Hz pair
    lam = tendons.plant_eigenvalues(tp)[0]
    ref = jf.stability.plant_eigenvalues(plants.finger())
    osc = ref[np.abs(ref.imag) > 0]
    for z in osc:
        assert np.min(np.abs(lam - z)) < 1e-6 * abs(z)
    with pytest.raises(ValueError, match="unknown tendon plant"):
        tendons.get("thumb_tendon")


def _open_loop_loss(tp):
    st0 = tendons.rest_state(tp, jnp.asarray([0.2]), jnp.zeros(1))
    u = jnp.tile(jnp.asarray([[0.12, 0.02]]), (40, 1))

    def loss(k, width):
        p = tp._replace(tendon_stiffness=k * jnp.ones(2), tension_width=width)
        states, _ = tendon_rollout.open_loop(p, st0, u, 1e-3, 2)
        return jnp.sum(states.q[-1] ** 2) + 1e-3 * jnp.sum(states.theta[-1] ** 2)

    return loss


@pytest.mark.slow
def test_jit_vmap_grad_open_loop_and_finite_differences(tp):
    loss = _open_loop_loss(tp)
    k0, w = jnp.asarray(25e3), jnp.asarray(0.5)
    g, gw = jax.jit(jax.grad(loss, argnums=(0, 1)))(k0, w)
    eps = 5.0
    fd = (loss(k0 + eps, w) - loss(k0 - eps, w)) / (2 * eps)
    assert np.isfinite(float(g)) and float(g) != 0.0
    assert float(g) == pytest.approx(float(fd), rel=1e-5)
    assert np.isfinite(float(gw))
    batch = jax.vmap(loss, in_axes=(0, None))(jnp.asarray([15e3, 25e3, 40e3]), w)
    assert batch.shape == (3,) and bool(jnp.all(jnp.isfinite(batch)))
    assert float(batch[1]) == pytest.approx(float(loss(k0, w)), rel=1e-12)


@pytest.mark.slow
def test_closed_loop_grad_vmap_and_no_retrace(tp):
    ctrl = jf.controllers.get("ndo_nftsm")
    scen = jf.scenarios.nominal()._replace(reference=jf.scenarios.sine(0.5))
    cfg = tendons.resolve_config(jf.SimConfig(t_final=0.1), tp)
    smooth = tp._replace(tension_width=jnp.asarray(0.5))

    def cost(k1):
        gains = ctrl.default_gains._replace(k1=k1, phi=0.01)
        traj = jf.rollout.run(smooth, ctrl, gains, scen, cfg)
        return jf.metrics.ise(traj)

    g = jax.jit(jax.grad(cost))(jnp.asarray(15.0))
    assert np.isfinite(float(g))
    many = jax.jit(jax.vmap(cost))(jnp.asarray([5.0, 15.0, 30.0]))
    assert bool(jnp.all(jnp.isfinite(many)))
    # a second simulate with new gains values hits the compiled program
    jf.simulate(tp, ctrl, ctrl.gains(k1=10.0), scen, cfg)
    n_cache = tendon_rollout._run_jit._cache_size()
    jf.simulate(tp, ctrl, ctrl.gains(k1=20.0), scen, cfg)
    assert tendon_rollout._run_jit._cache_size() == n_cache


def test_resolve_config_and_errors(tp):
    cfg = tendons.resolve_config(jf.SimConfig(t_final=0.1), tp)
    assert cfg.resolved and cfg.substeps == 2
    with pytest.raises(ValueError, match="unstable"):
        tendons.resolve_config(jf.SimConfig(t_final=0.1, dt=0.02, substeps=1), tp)
    with pytest.raises(ValueError, match="rigid"):
        tendons.resolve_config(jf.SimConfig(t_final=0.1, model="rigid"), tp)
    with pytest.raises(ValueError, match="tendon_stiffness"):
        tendons.check(tp._replace(tendon_stiffness=jnp.asarray([1.0, -1.0])))


@pytest.mark.slow
def test_finger3_tendon_preset():
    tp3 = tendons.finger3_tendon()
    n0 = np.asarray(distribution.null_vector(tp3.routing))[0]
    assert np.all(n0 > 0)
    np.testing.assert_allclose(tp3.routing @ n0, 0.0, atol=1e-15)
    cfg = tendons.resolve_config(jf.SimConfig(t_final=0.1), tp3)
    assert cfg.substeps == 11
    # the rest state holds the extended finger against gravity with every tendon taut
    st = tendons.rest_state(tp3, jnp.zeros(3), jnp.zeros(3))
    f = tendons.tension(tp3, st)
    assert float(f.min()) >= float(tp3.f_min[0]) - 1e-9
    u = tp3.pulley_radius * f
    qdd, thdd = tendons.acceleration(tp3, st, u, jnp.zeros(3))
    np.testing.assert_allclose(qdd, 0.0, atol=1e-9)
    np.testing.assert_allclose(thdd, 0.0, atol=1e-9)


# --- contact ---------------------------------------------------------------------------------


def test_contact_force_geometry_and_direction():
    length = jnp.asarray([0.045, 0.025, 0.026])
    q = jnp.asarray([0.4, 0.3, 0.2])
    jp = contact.fingertip_jacobian(length, q)
    np.testing.assert_allclose(
        jp, jax.jacfwd(lambda q_: contact.fingertip(length, q_))(q), atol=1e-15
    )
    obj = contact.above(length, 0.3)  # surface at the tip height of q = 0.3 (all joints)
    zero = jnp.zeros(3)
    tau, f_n, f_t, d, _ = contact.contact_force(obj, length, jnp.full(3, 0.25), zero)
    assert float(f_n) == 0.0 and float(d) < 0 and np.all(np.asarray(tau) == 0.0)  # not touching
    tau, f_n, f_t, d, _ = contact.contact_force(obj, length, q, zero)
    assert float(d) > 0 and float(f_n) == pytest.approx(float(obj.stiffness * d))
    assert float(f_t) == 0.0  # no sliding, no friction
    np.testing.assert_allclose(tau, jp.T @ (f_n * obj.normal), atol=1e-15)
    assert np.all(np.asarray(tau) < 0)  # pushes the flexed finger back (extension)
    qd = jnp.asarray([1.0, 0.0, 0.0])  # flexing: the tip slides towards -x, friction along +x
    _, f_n, f_t, _, v_t = contact.contact_force(obj, length, q, qd)
    assert float(v_t) != 0.0 and np.sign(float(f_t)) == -np.sign(float(v_t))
    assert abs(float(f_t)) <= float(obj.friction * f_n) + 1e-12


@pytest.mark.slow
def test_contact_energy_conserved_undamped_frictionless(tp):
    obj = contact.above(tp.link.length, 0.305, damping=0.0, friction=0.0)
    tp0 = _undamped(tp)._replace(contact=obj)
    st = tendons.rest_state(tp0._replace(contact=None), jnp.asarray([0.3]), jnp.zeros(1))
    st = st._replace(qd=st.qd + 2.0)  # flexes into the surface and bounces
    drift, _, states = _energy_drift(tp0, st, 0.2, 40)
    assert float(states.q.max()) > 0.306  # it did touch (and bounced)
    assert drift < 1e-5, drift


@pytest.mark.slow
def test_grasp_scenario_contact_metrics(tp):
    tpc, scen = tendon_rollout.grasp_setup(tp, q_contact=0.6, squeeze=0.3)
    cfg = tendons.resolve_config(jf.SimConfig(t_final=0.8), tpc)
    assert cfg.substeps == 13  # friction stiffness mu f_ref / v_s sets it
    traj = jf.simulate(tpc, jf.controllers.get("ndo_nftsm"), scenario=scen, config=cfg)
    stats = tendon_rollout.contact_stats(traj, target_force=2.0, t_start=0.5)
    assert not bool(traj.diverged)
    assert float(stats["contact_fraction"]) == 1.0
    f_ref = float(tp.torque_limit[0] / jnp.sum(tp.link.length)) / np.cos(0.6)
    assert 0.5 * f_ref < float(stats["peak_force"]) < 1.05 * f_ref  # saturated squeeze
    assert float(stats["slip"]) < 2e-3
    assert float(traj.q.max()) < 0.7  # the object stops the finger well before 0.9 rad
    assert float(traj.tension.min()) >= 0.0


@pytest.mark.slow
def test_cli_simulate_accepts_a_tendon_preset(tmp_path, capsys):
    from jaxfinger.cli import main

    out = tmp_path / "run.npz"
    rc = main(["simulate", "--plant", "finger_tendon", "--t-final", "0.05", "--out", str(out)])
    assert rc == 0
    data = np.load(out)
    assert data["tension"].shape == (50, 2) and data["theta"].shape == (50, 2)
    assert '"model": "tendon"' in str(data["provenance"])
