"""The four control laws against hand computations of their documented equations (float64).

Each `step` is compared, at random states, gains and references, with a NumPy transcription of
the equations in the controller's module docstring and docs/paper_corrections.md sec. 1
(`e = q_r - q`, `sig(x)^a = |x|^a sign(x)`, lumped model `Jbar q'' + d = tau`), observer update,
saturation and RBF network included.
"""

import math
import re
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import observer
from jaxfinger.controllers import (
    Bound,
    Controller,
    ControlOutput,
    Nominal,
    Observation,
    na_smc,
    ndo_nftsm,
    ndo_pid,
)

N_CASES = 64  # random draws, each a 3-joint state
N_JOINTS = 3
DT = 1e-3


# --- hand computations (NumPy, from the documented equations) --------------------------------


def sig(x, a):
    return np.abs(x) ** a * np.sign(x)


def sgn_phi(s, phi):
    """`sign(s)` for `phi = 0`, `tanh(s / phi)` otherwise (boundary layer)."""
    phi = np.broadcast_to(phi, np.shape(s))
    return np.where(phi > 0, np.tanh(s / np.where(phi > 0, phi, 1.0)), np.sign(s))


def ndo_update(k_gain, jbar, d_hat, qd_prev, tau_prev, qd, dt):
    """Corrected eq. (10), exact exponential over one period of held torque."""
    d_meas = tau_prev - jbar * (qd - qd_prev) / dt
    return d_hat + (1.0 - np.exp(-k_gain * dt)) * (d_meas - d_hat)


def hand_nftsm(g, c, surface="sig"):
    """Eqs. (16), (18) corrected, (20): returns unsaturated tau, d_hat, s."""
    d_hat = ndo_update(g["K"], c["jbar"], c["d_hat"], c["qd_prev"], c["tau_prev"], c["qd"], DT)
    e, ed = c["q_ref"] - c["q"], c["qd_ref"] - c["qd"]
    if surface == "sig":
        s = e + g["beta"] * sig(ed, g["gamma"])
    else:  # the paper's literal eq. (16)
        s = e + g["beta"] * np.abs(ed) ** g["gamma"] * np.tanh(ed)
    u_eq = c["jbar"] * (c["qdd_ref"] + sig(ed, 2.0 - g["gamma"]) / (g["beta"] * g["gamma"]))
    u_eq = u_eq + d_hat
    u_ct = c["jbar"] * (g["k1"] * s + g["k2"] * np.abs(s) ** g["p"] * sgn_phi(s, g["phi"]))
    return u_eq + u_ct, d_hat, s


def hand_erlsmc(g, c):
    """`s = c e + e'`, `tau = Jbar (q_r'' + c e' + k s + eps sat(s / delta)) + d_hat`."""
    d_hat = ndo_update(g["K"], c["jbar"], c["d_hat"], c["qd_prev"], c["tau_prev"], c["qd"], DT)
    e, ed = c["q_ref"] - c["q"], c["qd_ref"] - c["qd"]
    s = g["c"] * e + ed
    reach = g["k"] * s + g["eps"] * np.clip(s / g["delta"], -1.0, 1.0)
    return c["jbar"] * (c["qdd_ref"] + g["c"] * ed + reach) + d_hat, d_hat, s


def hand_na_smc_features(g, e, ed):
    """5 Gaussian nodes per joint on `x = (e, e')`, centres `spread * (-1, -.5, 0, .5, 1)`."""
    h = np.zeros(e.shape + (5,))
    for j, pattern in enumerate((-1.0, -0.5, 0.0, 0.5, 1.0)):
        centre = g["spread"] * pattern
        h[..., j] = np.exp(-((e - centre) ** 2 + (ed - centre) ** 2) / (2.0 * g["width"] ** 2))
    return h


def hand_na_smc(g, c):
    e, ed = c["q_ref"] - c["q"], c["qd_ref"] - c["qd"]
    s = g["c"] * e + ed
    h = hand_na_smc_features(g, e, ed)
    f_hat = np.sum(c["weights"] * h, axis=-1)
    tau = c["jbar"] * (c["qdd_ref"] + g["c"] * ed - f_hat + g["eta"] * sgn_phi(s, g["phi"]))
    return tau, -c["jbar"] * f_hat, s, h


def hand_pid(g, c):
    d_hat = ndo_update(g["K"], c["jbar"], c["d_hat"], c["qd_prev"], c["tau_prev"], c["qd"], DT)
    e, ed = c["q_ref"] - c["q"], c["qd_ref"] - c["qd"]
    tau = c["jbar"] * (g["kp"] * e + g["ki"] * c["integral"] + g["kd"] * ed) + d_hat
    return tau, d_hat, e


# --- random cases ---------------------------------------------------------------------------


def log_uniform(key, shape, lo, hi):
    return jnp.exp(jax.random.uniform(key, shape, minval=math.log(lo), maxval=math.log(hi)))


def random_case(key):
    """States, references, nominal inertia and controller memory: arrays (N_CASES, N_JOINTS)."""
    ks = jax.random.split(key, 12)
    shape = (N_CASES, N_JOINTS)
    c = {
        "q": jax.random.uniform(ks[0], shape, minval=-0.3, maxval=1.6),
        "qd": jax.random.normal(ks[1], shape) * 2.0,
        "q_ref": jax.random.uniform(ks[2], shape, minval=-0.3, maxval=1.6),
        "qd_ref": jax.random.normal(ks[3], shape) * 2.0,
        "qdd_ref": jax.random.normal(ks[4], shape) * 5.0,
        "jbar": log_uniform(ks[5], shape, 1e-4, 1e-2),
        "d_hat": jax.random.normal(ks[6], shape) * 0.1,
        "qd_prev": jax.random.normal(ks[7], shape) * 2.0,
        "tau_prev": jax.random.normal(ks[8], shape) * 0.3,
        "weights": jax.random.normal(ks[9], shape + (5,)) * 10.0,
        "integral": jax.random.normal(ks[10], shape) * 0.1,
        "limit_factor": jax.random.uniform(ks[11], shape, minval=0.5, maxval=1.5),
    }
    return {k: np.asarray(v) for k, v in c.items()}


def random_gains(key, controller):
    """Gains drawn inside each controller's allowed range, (N_CASES,) per gain."""
    ks = iter(jax.random.split(key, 8))
    u = lambda lo, hi: jax.random.uniform(next(ks), (N_CASES,), minval=lo, maxval=hi)  # noqa: E731
    lu = lambda lo, hi: log_uniform(next(ks), (N_CASES,), lo, hi)  # noqa: E731
    # Boundary layer 0 (exact sign) in half the cases, positive in the other half.
    phi = jnp.where(jnp.arange(N_CASES) % 2 == 0, 0.0, lu(1e-3, 1.0))
    draw = {
        "ndo_nftsm": lambda: dict(
            beta=lu(1e-3, 1.0),
            gamma=u(1.05, 1.95),
            p=u(0.05, 0.95),
            k1=u(0.0, 50.0),
            k2=u(0.0, 500.0),
            K=lu(5.0, 500.0),
            phi=phi,
        ),
        "ndo_erlsmc": lambda: dict(
            c=lu(1.0, 100.0), k=u(0.0, 50.0), eps=u(0.0, 20.0), delta=lu(1e-3, 1.0), K=lu(5, 500)
        ),
        "na_smc": lambda: dict(
            c=lu(1.0, 100.0),
            gamma1=lu(1e-3, 10.0),
            eta=u(0.0, 10.0),
            phi=phi,
            width=lu(0.1, 10.0),
            spread=u(0.0, 1.0),
        ),
        "ndo_pid": lambda: dict(kp=lu(1.0, 1e4), ki=u(0.0, 10.0), kd=lu(0.1, 300.0), K=lu(5, 500)),
    }[controller]()
    return {k: np.asarray(v) for k, v in draw.items()}


def as_gains(controller, g):
    return controller.gains_type(**{k: jnp.asarray(v) for k, v in g.items()})


def observation(c):
    t = jnp.zeros(N_CASES)
    return Observation(t, *(jnp.asarray(c[k]) for k in ("q", "qd", "q_ref", "qd_ref", "qdd_ref")))


def nominal(c, tau_unsat):
    """Torque limits at 0.5-1.5x the unsaturated torque: about half the joints saturate."""
    limit = np.abs(tau_unsat) * c["limit_factor"]
    return Nominal(jnp.asarray(c["jbar"]), jnp.asarray(limit), jnp.full(N_CASES, DT)), limit


def observer_state(c):
    return observer.ObserverState(*(jnp.asarray(c[k]) for k in ("d_hat", "qd_prev", "tau_prev")))


def run_step(controller, gains, nom, state, obs):
    return jax.jit(jax.vmap(controller.step))(gains, nom, state, obs)


def assert_saturation_mix(tau_unsat, limit):
    saturated = np.abs(tau_unsat) > limit
    assert 0.2 < saturated.mean() < 0.8  # both branches of the clip are exercised


# --- the laws --------------------------------------------------------------------------------


@pytest.mark.parametrize("surface", ["sig", "tanh"])
@pytest.mark.slow
def test_ndo_nftsm_step_matches_hand_computation(key, surface):
    ctrl = jf.controllers.get("ndo_nftsm", surface=surface)
    kc, kg = jax.random.split(key)
    c, g = random_case(kc), random_gains(kg, "ndo_nftsm")
    g = {k: v[:, None] for k, v in g.items()}  # broadcast per joint in the hand formulas
    tau_unsat, d_hat, s = hand_nftsm(g, c, surface)
    nom, limit = nominal(c, tau_unsat)
    gains = as_gains(ctrl, {k: v[:, 0] for k, v in g.items()})
    out, new = run_step(ctrl, gains, nom, observer_state(c), observation(c))
    tau = np.clip(tau_unsat, -limit, limit)
    assert_saturation_mix(tau_unsat, limit)
    np.testing.assert_allclose(np.asarray(out.tau), tau, rtol=1e-11)
    np.testing.assert_allclose(np.asarray(out.d_hat), d_hat, rtol=1e-11)
    np.testing.assert_allclose(np.asarray(out.s), s, rtol=1e-11)
    np.testing.assert_allclose(np.asarray(new.d_hat), d_hat, rtol=1e-11)
    np.testing.assert_array_equal(np.asarray(new.qd_prev), c["qd"])
    np.testing.assert_allclose(np.asarray(new.tau_prev), tau, rtol=1e-11)  # what was applied


@pytest.mark.slow
def test_tanh_surface_differs_from_sig_and_matches_its_formula(key):
    kc, kg = jax.random.split(key)
    c, g = random_case(kc), random_gains(kg, "ndo_nftsm")
    gains = as_gains(jf.controllers.get("ndo_nftsm"), g)
    obs = observation(c)
    e, ed = obs.q_ref - obs.q, obs.qd_ref - obs.qd
    beta, gamma = gains.beta[:, None], gains.gamma[:, None]
    s_sig = jax.vmap(ndo_nftsm.sliding_surface, in_axes=(0, 0, 0, None))(gains, e, ed, "sig")
    s_tanh = jax.vmap(ndo_nftsm.sliding_surface, in_axes=(0, 0, 0, None))(gains, e, ed, "tanh")
    np.testing.assert_allclose(s_sig, e + beta * jnp.abs(ed) ** gamma * jnp.sign(ed), rtol=1e-12)
    np.testing.assert_allclose(s_tanh, e + beta * jnp.abs(ed) ** gamma * jnp.tanh(ed), rtol=1e-12)
    # |tanh(e')| < 1 = |sign(e')|: the two surfaces differ wherever e' != 0.
    assert np.all(np.abs(np.asarray(s_sig - s_tanh)) > 0)
    assert jf.controllers.get("ndo_nftsm", surface="tanh").name == "ndo_nftsm_tanh"


@pytest.mark.slow
def test_ndo_erlsmc_step_matches_hand_computation(key):
    ctrl = jf.controllers.get("ndo_erlsmc")
    kc, kg = jax.random.split(key)
    c, g = random_case(kc), random_gains(kg, "ndo_erlsmc")
    tau_unsat, d_hat, s = hand_erlsmc({k: v[:, None] for k, v in g.items()}, c)
    inside = np.abs(s) < g["delta"][:, None]
    assert inside.any() and not inside.all()  # both branches of sat(s / delta)
    nom, limit = nominal(c, tau_unsat)
    out, new = run_step(ctrl, as_gains(ctrl, g), nom, observer_state(c), observation(c))
    tau = np.clip(tau_unsat, -limit, limit)
    assert_saturation_mix(tau_unsat, limit)
    np.testing.assert_allclose(np.asarray(out.tau), tau, rtol=1e-11)
    np.testing.assert_allclose(np.asarray(out.d_hat), d_hat, rtol=1e-11)
    np.testing.assert_allclose(np.asarray(out.s), s, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(new.tau_prev), tau, rtol=1e-11)


def test_ndo_erlsmc_boundary_layer_is_linear_inside(key):
    """Inside `|s| < delta` the reaching law is `-(k + eps/delta) s`: check both regions."""
    ctrl = jf.controllers.get("ndo_erlsmc")
    gains = ctrl.gains(c=10.0, k=2.0, eps=3.0, delta=0.1)
    jbar = jnp.full(2, 1e-3)
    # e' = 0, e = s / c: one joint inside the layer, one outside.
    s = jnp.array([0.05, 0.5])
    obs = Observation(0.0, -s / 10.0, jnp.zeros(2), jnp.zeros(2), jnp.zeros(2), jnp.zeros(2))
    tau, s_out = jf.controllers.ndo_erlsmc.control_law(gains, jbar, obs, jnp.zeros(2))
    np.testing.assert_allclose(s_out, s, rtol=1e-14)
    expected = np.asarray(jbar) * np.array([(2.0 + 3.0 / 0.1) * 0.05, 2.0 * 0.5 + 3.0])
    np.testing.assert_allclose(tau, expected, rtol=1e-13)


@pytest.mark.parametrize("adaptation", ["divide", "multiply"])
def test_na_smc_step_matches_hand_computation(key, adaptation):
    ctrl = jf.controllers.get("na_smc", adaptation=adaptation)
    kc, kg = jax.random.split(key)
    c, g = random_case(kc), random_gains(kg, "na_smc")
    gj = {k: v[:, None] for k, v in g.items()}
    tau_unsat, d_hat, s, h = hand_na_smc(gj, c)
    assert h.min() < 0.5 < h.max()  # the nodes are not all saturated at 0 or 1
    nom, limit = nominal(c, tau_unsat)
    state = na_smc.NASMCState(jnp.asarray(c["weights"]))
    out, new = run_step(ctrl, as_gains(ctrl, g), nom, state, observation(c))
    tau = np.clip(tau_unsat, -limit, limit)
    assert_saturation_mix(tau_unsat, limit)
    np.testing.assert_allclose(np.asarray(out.tau), tau, rtol=1e-11)
    np.testing.assert_allclose(np.asarray(out.d_hat), d_hat, rtol=1e-11)
    np.testing.assert_allclose(np.asarray(out.s), s, rtol=1e-12)
    # W' = -(1/gamma1) s h ("divide", Lyapunov design) or -gamma1 s h, forward Euler over dt.
    rate = 1.0 / gj["gamma1"] if adaptation == "divide" else gj["gamma1"]
    weights = c["weights"] - DT * (rate * s)[..., None] * h
    np.testing.assert_allclose(np.asarray(new.weights), weights, rtol=1e-11, atol=1e-14)


def test_na_smc_features_match_hand_rbf(key):
    g = {"width": 0.7, "spread": 0.3}
    e, ed = jax.random.normal(key, (2, 4)) * 0.5
    gains = na_smc.NASMCGains(width=0.7, spread=0.3)
    np.testing.assert_allclose(
        na_smc.features(gains, e, ed), hand_na_smc_features(g, np.asarray(e), np.asarray(ed))
    )


def test_ndo_pid_step_matches_hand_computation(key):
    ctrl = jf.controllers.get("ndo_pid")
    kc, kg = jax.random.split(key)
    c, g = random_case(kc), random_gains(kg, "ndo_pid")
    tau_unsat, d_hat, e = hand_pid({k: v[:, None] for k, v in g.items()}, c)
    nom, limit = nominal(c, tau_unsat)
    state = ndo_pid.PIDState(observer_state(c), jnp.asarray(c["integral"]))
    out, new = run_step(ctrl, as_gains(ctrl, g), nom, state, observation(c))
    tau = np.clip(tau_unsat, -limit, limit)
    assert_saturation_mix(tau_unsat, limit)
    np.testing.assert_allclose(np.asarray(out.tau), tau, rtol=1e-11)
    np.testing.assert_allclose(np.asarray(out.d_hat), d_hat, rtol=1e-11)
    np.testing.assert_allclose(np.asarray(out.s), e, rtol=1e-12)
    # Forward-Euler integral of e at the control period.
    np.testing.assert_allclose(np.asarray(new.integral), c["integral"] + DT * e, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(new.observer.tau_prev), tau, rtol=1e-11)


@pytest.mark.parametrize("name", jf.controllers.PAPER_CONTROLLERS)
def test_init_state_is_at_rest(name):
    ctrl = jf.controllers.get(name)
    nom = Nominal(jnp.full(3, 1e-3), jnp.ones(3), jnp.asarray(DT))
    qd0 = jnp.array([0.1, -0.2, 0.3])
    obs = Observation(0.0, jnp.zeros(3), qd0, jnp.zeros(3), jnp.zeros(3), jnp.zeros(3))
    state = ctrl.init(ctrl.default_gains, nom, obs)
    leaves = {
        "ndo_nftsm": lambda s: (s.d_hat, s.tau_prev),
        "ndo_erlsmc": lambda s: (s.d_hat, s.tau_prev),
        "na_smc": lambda s: (s.weights,),
        "ndo_pid": lambda s: (s.observer.d_hat, s.observer.tau_prev, s.integral),
    }[name](state)
    for leaf in leaves:
        np.testing.assert_array_equal(np.asarray(leaf), 0.0)
    if name == "na_smc":
        assert state.weights.shape == (3, na_smc.N_NODES)
    else:
        obs_state = state.observer if name == "ndo_pid" else state
        np.testing.assert_array_equal(np.asarray(obs_state.qd_prev), np.asarray(qd0))


# --- closed-loop identity of the NFTSM ------------------------------------------------------


@pytest.mark.slow
def test_nftsm_closed_loop_sliding_dynamics(key):
    """`s' = beta gamma |e'|^(gamma-1) (-k1 s - k2 sig(s)^p + d_tilde / Jbar)` (notes sec. 1).

    Along the exact lumped dynamics `Jbar q'' + d = tau` with the unsaturated torque held and
    `q_r = A sin(w t + phi)`, `s'` is a central finite difference of `s(t)`.
    """
    kc, kg, kr, kd = jax.random.split(key, 4)
    c, g = random_case(kc), random_gains(kg, "ndo_nftsm")
    g["phi"] = np.zeros(N_CASES)  # the identity holds for the exact sig(s)^p reaching term
    gains = as_gains(jf.controllers.get("ndo_nftsm"), g)
    amp, omega, phase = (np.asarray(x) for x in jax.random.uniform(kr, (3, N_CASES, N_JOINTS)))
    amp, omega, phase = 0.5 + amp, 0.5 + 3.0 * omega, 2 * np.pi * phase
    d_true = np.asarray(jax.random.normal(kd, (N_CASES, N_JOINTS))) * 0.05
    jbar, d_hat = c["jbar"], c["d_hat"]
    q0, t0 = c["q"], 0.3
    # e'(t0) well away from 0, where |e'|^(gamma-1) is smooth.
    qd0 = amp * omega * np.cos(omega * t0 + phase) - np.where(c["qd"] >= 0, 1.0, -1.0) * (
        0.2 + np.abs(c["qd"])
    )

    def ref(t):
        arg = omega * t + phase
        return amp * np.sin(arg), amp * omega * np.cos(arg), -amp * omega**2 * np.sin(arg)

    q_r, qd_r, qdd_r = ref(t0)
    obs = Observation(jnp.full(N_CASES, t0), *(jnp.asarray(x) for x in (q0, qd0, q_r, qd_r, qdd_r)))
    law = jax.vmap(lambda g_, j, o, dh: ndo_nftsm.control_law(g_, j, o, dh, "sig"))
    tau, s0 = (np.asarray(x) for x in law(gains, jnp.asarray(jbar), obs, jnp.asarray(d_hat)))
    qdd = (tau - d_true) / jbar  # the lumped plant, exactly

    def surface(dt):
        q, qd = q0 + qd0 * dt + 0.5 * qdd * dt**2, qd0 + qdd * dt
        r, rd, _ = ref(t0 + dt)
        return (r - q) + g["beta"][:, None] * sig(rd - qd, g["gamma"][:, None])

    h = 1e-6
    s_dot_fd = (surface(h) - surface(-h)) / (2 * h)
    np.testing.assert_allclose(surface(0.0), s0, rtol=1e-12)
    bg = (g["beta"] * g["gamma"])[:, None]
    ed0 = qd_r - qd0
    s_dot = (
        bg
        * np.abs(ed0) ** (g["gamma"][:, None] - 1.0)
        * (-g["k1"][:, None] * s0 - g["k2"][:, None] * sig(s0, g["p"][:, None]))
    )
    s_dot += bg * np.abs(ed0) ** (g["gamma"][:, None] - 1.0) * (d_true - d_hat) / jbar
    np.testing.assert_allclose(s_dot_fd, s_dot, rtol=1e-5, atol=1e-7 * np.abs(s_dot).max())


# --- registry and bad input -----------------------------------------------------------------


def test_registry_returns_the_same_object_for_the_same_options():
    assert jf.controllers.get("ndo_nftsm") is jf.controllers.get("ndo_nftsm")
    assert jf.controllers.get("na_smc", adaptation="multiply").name == "na_smc_multiply"
    assert set(jf.controllers.PAPER_CONTROLLERS) == set(jf.controllers.NAMES)


def test_default_gains_are_table_1():
    nftsm = jf.controllers.get("ndo_nftsm").default_gains
    assert (nftsm.beta, nftsm.gamma, nftsm.p, nftsm.k1, nftsm.k2, nftsm.K) == (
        0.01,
        1.5,
        0.1,
        15.0,
        400.0,
        40.205,
    )
    assert jf.controllers.get("ndo_erlsmc").default_gains.c == 15.0
    na = jf.controllers.get("na_smc").default_gains
    assert (na.c, na.gamma1, na.eta) == (15.0, 0.05, 0.1)
    pid = jf.controllers.get("ndo_pid").default_gains
    assert (pid.kp, pid.ki, pid.kd) == (50.0, 0.5, 2.0)


@pytest.mark.parametrize("value", [1.0, 2.0, 2.5, 0.5])
def test_gamma_outside_open_interval_1_2_is_rejected(value):
    with pytest.raises(ValueError, match=r"gamma=.*outside its allowed range \(1, 2\)"):
        jf.controllers.get("ndo_nftsm").gains(gamma=value)


@pytest.mark.parametrize("value", [0.0, 1.0, -0.1, 1.5])
def test_p_outside_open_interval_0_1_is_rejected(value):
    with pytest.raises(ValueError, match=r"gain p=.*outside its allowed range \(0, 1\)"):
        jf.controllers.get("ndo_nftsm").gains(p=value)


@pytest.mark.parametrize(
    ("name", "field"),
    [(n, f) for n in jf.controllers.PAPER_CONTROLLERS for f in jf.controllers.get(n).bounds],
)
def test_negative_gain_is_rejected_with_name_and_range(name, field):
    ctrl = jf.controllers.get(name)
    bound = ctrl.bounds[field]
    assert bound.lower >= 0  # every gain of the four laws is sign-constrained
    message = (
        rf"{name} gain {field}=-1\.0 is outside its allowed range {re.escape(bound.describe())}"
    )
    with pytest.raises(ValueError, match=message):
        ctrl.gains(**{field: -1.0})


def test_nan_and_unknown_gains_are_rejected():
    ctrl = jf.controllers.get("ndo_erlsmc")
    with pytest.raises(ValueError, match="gain k is NaN"):
        ctrl.gains(k=float("nan"))
    with pytest.raises(ValueError, match=r"unknown gain\(s\) \['beta'\].*valid gains"):
        ctrl.gains(beta=0.1)


def test_wrong_gains_type_is_a_type_error():
    ctrl = jf.controllers.get("ndo_nftsm")
    with pytest.raises(TypeError, match=r"ndo_nftsm expects gains of type NFTSMGains.*ERLSMCGains"):
        ctrl.validate(jf.controllers.get("ndo_erlsmc").default_gains)
    with pytest.raises(TypeError, match="NFTSMGains"):
        ctrl.validate({"beta": 0.01})


def test_unknown_controller_and_options_are_rejected():
    with pytest.raises(ValueError, match=r"unknown controller 'smc'; valid names: \['ndo_nftsm'"):
        jf.controllers.get("smc")
    with pytest.raises(ValueError, match=r"surface must be 'sig' or 'tanh'"):
        jf.controllers.get("ndo_nftsm", surface="cos")
    with pytest.raises(ValueError, match=r"adaptation must be 'divide' or 'multiply'"):
        jf.controllers.get("na_smc", adaptation="add")
    with pytest.raises(ValueError, match=r"invalid options .* for controller 'ndo_pid'"):
        jf.controllers.get("ndo_pid", surface="tanh")


# --- a user-defined controller ------------------------------------------------------------------


class PDGains(NamedTuple):
    kp: float = 2500.0  # 1/s^2, Jbar-normalised stiffness
    kd: float = 100.0  # 1/s (critical damping: 2 sqrt(kp))


def pd_init(gains, nominal, obs):
    return ()  # stateless


def pd_step(gains, nominal, state, obs):
    e, ed = obs.q_ref - obs.q, obs.qd_ref - obs.qd
    tau = nominal.jbar * (obs.qdd_ref + gains.kp * e + gains.kd * ed)
    return ControlOutput(tau=tau, d_hat=jnp.zeros_like(tau), s=e), state


PD = Controller(name="pd", init=pd_init, step=pd_step, default_gains=PDGains())


@pytest.mark.slow
def test_a_user_defined_controller_runs_through_simulate_make_cost_and_tune():
    """The ~25-line controller of docs/controllers.md: no bounds or search space needed until
    tuning."""
    plant, scen = jf.plants.finger(), jf.scenarios.gaussian_noise(seed=0)
    traj = jf.simulate(plant, PD, PD.default_gains, scen, t_final=0.5)
    e = np.asarray(traj.e[:, 0])
    # The law is exactly Jbar (q_r'' + kp e + kd e'), saturated at the actuator limit.
    expected = plant.jbar * (traj.qdd_ref + 2500.0 * traj.e + 100.0 * (traj.qd_ref - traj.qd))
    np.testing.assert_allclose(
        np.asarray(traj.tau), np.clip(expected, -plant.torque_limit, plant.torque_limit), rtol=1e-12
    )
    assert not bool(traj.diverged) and np.max(np.abs(e[250:])) < 0.3  # it follows sin(t)
    cost = jf.make_cost(plant, PD, scen, t_final=0.5)
    grad = jax.grad(cost)(jax.tree.map(jnp.asarray, PD.default_gains))
    assert np.all(np.isfinite(np.asarray(grad))) and float(grad.kp) != 0.0
    with pytest.raises(ValueError, match="declares none"):
        jf.tuning.search_space(PD)
    with pytest.raises(ValueError, match="no declared search range"):
        jf.tuning.search_space(PD, ["kp"])
    space = jf.tuning.search_space(
        PD, ["kp", "kd"], bounds={"kp": (10.0, 1e4), "kd": (1.0, 200.0)}, log={"kp": True}
    )
    res = jf.tune(
        plant,
        PD,
        scen,
        key=jax.random.PRNGKey(0),
        space=space,
        n_particles=4,
        n_iterations=2,
        t_final=0.5,
    )
    assert res.cost.train <= res.cost_pso and np.isfinite(res.cost.train)
    # Tuned on 8 noise seeds by default: its cost is their mean; seed 0 is `scen` itself.
    assert res.n_training == 8
    assert float(res.per_scenario_cost[0]) == pytest.approx(float(cost(res.gains)), rel=1e-9)
    assert res.cost.train == pytest.approx(float(np.mean(res.per_scenario_cost)), rel=1e-9)


def test_controller_bounds_and_search_space_must_name_its_gains():
    with pytest.raises(ValueError, match="unknown gain"):
        Controller("pd", pd_init, pd_step, PDGains(), bounds={"ki": Bound(0.0)})
    with pytest.raises(TypeError, match="NamedTuple"):
        Controller("pd", pd_init, pd_step, {"kp": 1.0})
    bounded = Controller("pd", pd_init, pd_step, PDGains(), bounds={"kp": Bound(0.0)})
    with pytest.raises(ValueError, match="kp"):
        bounded.gains(kp=-1.0)
    assert float(bounded.gains(kd=-1.0).kd) == -1.0  # no bound declared: only NaN is refused
    with pytest.raises(ValueError, match="NaN"):
        bounded.gains(kd=float("nan"))
