"""The tendon-space finger against MuJoCo (fixed tendons, dead-band springs as one-sided tendons
and as joint stops). Skipped without `mujoco` (`pip install -e .[dev]` installs it).

Tolerance. MuJoCo integrates the MJCF of `jaxfinger.sim.tendon_mjcf.to_mjcf` with its RK4 at the
same step `h` as ours, with the motor torques held over the same periods, so the two trajectories
differ only by floating-point rounding (measured: 5e-14 rad taut, 5e-13 rad through slack and
stop contact, over 0.2 s) and by the 1e-15 kg m^2 rotor bodies MuJoCo needs (relative 1e-11 of
the rotor inertia). 1e-9 rad is four decades above that and three below what any modelling
difference gives (a 1 % change in one tendon's stiffness moves `q` by ~1e-4 rad here). A second
check integrates ours with a 10x larger step: then the difference is RK4's own error (< 1e-6 rad).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfinger.dynamics import tendons
from jaxfinger.sim import tendon_mjcf, tendon_rollout

mujoco = pytest.importorskip("mujoco")

DT, H, N = 1e-3, 1e-5, 200  # control period, integration step (s), periods (0.2 s)


def _mujoco_run(tp, st0, u, h=H):
    model = mujoco.MjModel.from_xml_string(tendon_mjcf.to_mjcf(tp, h))
    data = mujoco.MjData(model)
    n, m = tp.routing.shape
    qa, ta, qd, td = tendon_mjcf.joint_addresses(model, n, m)
    data.qpos[qa], data.qpos[ta] = np.asarray(st0.q), np.asarray(st0.theta)
    data.qvel[qd], data.qvel[td] = np.asarray(st0.qd), np.asarray(st0.thetad)
    per = int(round(DT / h))
    q, th, rotor_spring = [data.qpos[qa].copy()], [data.qpos[ta].copy()], []
    for k in range(u.shape[0]):
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[td] = u[k]
        for _ in range(per):
            mujoco.mj_step(model, data)
        q.append(data.qpos[qa].copy())
        th.append(data.qpos[ta].copy())
        rotor_spring.append(data.qfrc_spring[td].copy())  # = -rho * tendon spring force
    return np.asarray(q), np.asarray(th), np.asarray(rotor_spring)


def _ours(tp, st0, u, h=H):
    states, tens = tendon_rollout.open_loop(tp, st0, jnp.asarray(u), DT, int(round(DT / h)))
    return np.asarray(states.q), np.asarray(states.theta), np.asarray(tens)


@pytest.fixture(scope="module")
def tp():
    return tendons.finger_tendon()


def _start(tp, q0):
    st0 = tendons.rest_state(tp, jnp.asarray(q0), jnp.zeros(len(q0)))
    return st0, np.asarray(tendons.tension(tp, st0)), np.asarray(tp.pulley_radius)


def test_taut_pair_with_damping_matches_mujoco(tp):
    tp = tp._replace(stop_damping=0 * tp.stop_damping)  # no MuJoCo counterpart
    st0, f0, rho = _start(tp, [0.3])
    t = np.arange(N) * DT
    u = np.stack([rho[0] * (f0[0] + 6 * np.sin(2 * np.pi * 5 * t)), rho[1] * f0[1] + 0 * t], 1)
    q_mj, th_mj, _ = _mujoco_run(tp, st0, u)
    q, th, tens = _ours(tp, st0, u)
    assert float(tens.min()) > 0  # taut all along: MuJoCo's two-sided damping is ours
    assert np.ptp(q) > 0.05  # it moved
    np.testing.assert_allclose(q, q_mj, atol=1e-9, rtol=0)
    np.testing.assert_allclose(th, th_mj, atol=1e-9, rtol=0)


def test_slack_and_stop_match_mujoco_and_slack_transmits_nothing(tp):
    tp = tp._replace(tendon_damping=0 * tp.tendon_damping, stop_damping=0 * tp.stop_damping)
    st0, _, rho = _start(tp, [0.3])
    t = np.arange(N) * DT
    u = np.stack([rho[0] * (40 + 30 * np.sin(2 * np.pi * 4 * t)), rho[1] * 1.0 + 0 * t], 1)
    q_mj, th_mj, rotor_spring = _mujoco_run(tp, st0, u)
    q, th, tens = _ours(tp, st0, u)
    assert float(tens.min()) == 0.0 and float(tens.min()) >= 0.0  # slack, never negative
    assert float(q.max()) > float(tp.q_max[0]) + 0.01  # pressed into the upper stop
    np.testing.assert_allclose(q, q_mj, atol=1e-9, rtol=0)
    np.testing.assert_allclose(th, th_mj, atol=1e-9, rtol=0)
    # MuJoCo's dead-band tendon: the rotor of a slack tendon feels no spring force, and the
    # force it feels is always a pull (tension >= 0 -> qfrc_spring = -rho f <= 0)
    slack = tens[1:] == 0.0
    assert slack.any()
    assert np.all(rotor_spring[slack] == 0.0)
    assert np.all(rotor_spring <= 0.0)
    np.testing.assert_allclose(-rotor_spring / rho, tens[1:], rtol=1e-6, atol=1e-6)
    # independent integration: ours at a 10x larger step stays within RK4's error
    q_coarse, _, _ = _ours(tp, st0, u, h=1e-4)
    assert np.max(np.abs(q_coarse - q_mj)) < 1e-6


@pytest.mark.slow
def test_finger3_n_plus_1_matches_mujoco():
    tp3 = tendons.finger3_tendon()
    tp3 = tp3._replace(stop_damping=0 * tp3.stop_damping)
    st0, f0, rho = _start(tp3, [0.3, 0.4, 0.2])
    n = 100
    t = np.arange(n) * DT
    u = rho * f0 + np.outer(np.sin(2 * np.pi * 6 * t), rho * np.asarray([4.0, -2.0, 3.0, 0.0]))
    q_mj, th_mj, _ = _mujoco_run(tp3, st0, u)
    q, th, tens = _ours(tp3, st0, u)
    assert float(tens.min()) > 0
    assert np.ptp(q, axis=0).min() > 1e-3
    np.testing.assert_allclose(q, q_mj, atol=1e-9, rtol=0)
    np.testing.assert_allclose(th, th_mj, atol=1e-9, rtol=0)


def _mujoco_press(tp, st0, u):
    """`jf.plants.to_mjcf(tp)` in MuJoCo: `q` (N+1, n) and the normal contact force (N,) N at
    the end of each period (0 without contact)."""
    import jaxfinger as jf

    model = mujoco.MjModel.from_xml_string(jf.plants.to_mjcf(tp, timestep=H))
    data = mujoco.MjData(model)
    qa, ta, _, td = tendon_mjcf.joint_addresses(model, *tp.routing.shape)
    data.qpos[qa], data.qpos[ta] = np.asarray(st0.q), np.asarray(st0.theta)
    data.qvel[td] = np.asarray(st0.thetad)
    q, f_n, f6 = [data.qpos[qa].copy()], [], np.zeros(6)
    for k in range(u.shape[0]):
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[td] = u[k]
        for _ in range(int(round(DT / H))):
            mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)  # contacts of the state reached
        f6[:] = 0.0
        if data.ncon:
            mujoco.mj_contactForce(model, data, 0, f6)
        q.append(data.qpos[qa].copy())
        f_n.append(f6[0])
    return model, np.asarray(q), np.asarray(f_n)


@pytest.mark.slow
def test_fingertip_contact_matches_mujoco_frictionless(tp):
    """The flexor presses the tip 2.6 mm into a frictionless object above it (0.2 s).

    Tolerance. The exported pair's normal force is `k_c r + c_c r'` up to a relative ~1e-4 (the
    impedance `d = 1e-4` terms of MuJoCo's soft constraint, `tendon_mjcf`): measured 2e-4 of the
    5.2 N peak force and 3.4e-6 rad in `q`. 2e-5 rad is six times that and 17 times below what a
    1 % change of the contact stiffness gives (3.4e-4 rad here); 1e-3 of the peak for `f_n`.
    """
    from jaxfinger.dynamics import contact
    from jaxfinger.dynamics.tendon_mjcf import invweight0

    obj = contact.above(tp.link.length, 0.6, friction=0.0)
    tp = tp._replace(stop_damping=0 * tp.stop_damping, contact=obj)
    st0, f0, rho = _start(tp, [0.5])
    t = np.arange(N) * DT
    u = np.stack([rho[0] * (f0[0] + 40 * np.minimum(t / 0.1, 1)), rho[1] * f0[1] + 0 * t], 1)
    model, q_mj, f_mj = _mujoco_press(tp, st0, u)
    assert model.npair == 1 and model.ngeom == 2 and model.opt.disableflags == 0  # contact on
    np.testing.assert_allclose(model.body_invweight0[1, 0], invweight0(tp.link), 1e-12)
    states, tens = tendon_rollout.open_loop(tp, st0, jnp.asarray(u), DT, int(round(DT / H)))
    q = np.asarray(states.q)
    force = jax.vmap(lambda a, b: contact.contact_force(obj, tp.link.length, a, b)[1])
    f_n = np.asarray(force(states.q, states.qd))
    assert f_n.max() > 4.0 and float(tens.min()) > 0  # pressed, tendons taut
    np.testing.assert_allclose(q, q_mj, atol=2e-5, rtol=0)
    np.testing.assert_allclose(f_n[1:], f_mj, atol=1e-3 * f_n.max(), rtol=0)
