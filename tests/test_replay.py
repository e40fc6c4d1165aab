"""Replay a saved `jaxfinger simulate` file with an independent NumPy implementation.

The integration below is written from the paper's equations, not from the package: eqs. (1)-(2)
for the flexible 1-DOF finger with the return spring, gravity `m g c cos q`, link and motor
damping (or the rigid variant `theta = q`), classical RK4 with the saved torque held over each
control period and the saved disturbance held over each plant substep, from the saved initial
state. Everything the replay needs is read from the file's provenance: if the file did not hold
enough to replay the run, this test would fail.
"""

import json

import numpy as np
import pytest

from jaxfinger import cli
from jaxfinger.io.provenance import as_array


def _load(path):
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    return arrays, json.loads(str(arrays.pop("provenance")))


def _simulate(tmp_path, *extra):
    out = tmp_path / "run.npz"
    argv = ["simulate", "--x64", "--t-final", "1.0", "--out", str(out), *extra]
    assert cli.main(argv) == 0
    return _load(out)


def _true_plant(prov):
    """Plant parameters as floats, with the scenario's inertia scale applied (masses too)."""
    p = {k: as_array(v) for k, v in prov["parameters"]["plant"].items()}
    scale = float(as_array(prov["parameters"]["scenario"]["inertia_scale"]))
    for k in ("mass", "link_inertia", "motor_inertia"):
        p[k] = p[k] * scale
    return {k: (float(v.reshape(-1)[0]) if v.size else float(v)) for k, v in p.items()}


def _accelerations(p, rigid, q, th, qd, thd, tau, tau_d):
    """(q'', theta'') of eqs. (1)-(2) for one joint (rigid: the summed eq. (3) with theta = q)."""
    link_inertia = p["link_inertia"] + p["mass"] * p["com"] ** 2
    passive = (
        p["gravity"] * p["mass"] * p["com"] * np.cos(q)
        + p["link_damping"] * qd
        + p["spring_stiffness"] * (q - p["spring_rest"])
    )
    if rigid:
        qdd = (tau - passive - p["motor_damping"] * qd - tau_d) / (
            link_inertia + p["motor_inertia"]
        )
        return qdd, qdd
    tendon = p["tendon_stiffness"] * (th - q) + p["tendon_damping"] * (thd - qd)
    qdd = (tendon - passive - tau_d) / link_inertia
    thdd = (tau - p["motor_damping"] * thd - tendon) / p["motor_inertia"]
    return qdd, thdd


def _replay(arrays, prov):
    par = prov["parameters"]
    p = _true_plant(prov)
    rigid = par["model"] == "rigid"
    dt, substeps = float(par["dt"]), int(par["substeps"])
    h = dt / substeps
    tau, tau_d = arrays["tau"][:, 0], arrays["tau_d"][:, :, 0]
    y = np.array(
        [arrays["q"][0, 0], arrays["theta"][0, 0], arrays["qd"][0, 0], arrays["thetad"][0, 0]]
    )

    def f(y, u, w):
        q, th, qd, thd = y
        if rigid:
            th, thd = q, qd
        qdd, thdd = _accelerations(p, rigid, q, th, qd, thd, u, w)
        if rigid:
            return np.array([qd, qd, qdd, qdd])
        return np.array([qd, thd, qdd, thdd])

    n = arrays["t"].shape[0]
    states = np.empty((n, 4))
    for k in range(n):
        states[k] = y
        for j in range(substeps):
            u, w = tau[k], tau_d[k, j]
            k1 = f(y, u, w)
            k2 = f(y + 0.5 * h * k1, u, w)
            k3 = f(y + 0.5 * h * k2, u, w)
            k4 = f(y + h * k3, u, w)
            y = y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return states


def _nftsm_torque(arrays, prov):
    """NDO-NFTSM (corrected eqs. 10, 16, 18, 20) recomputed from the saved states and gains."""
    par = prov["parameters"]
    g = {k: float(as_array(v)) for k, v in par["gains"].items()}
    plant = {k: as_array(v) for k, v in par["plant"].items()}
    jbar, limit = float(plant["jbar"][0]), float(plant["torque_limit"][0])
    dt = float(par["dt"])
    q, qd = arrays["q"][:, 0], arrays["qd"][:, 0]
    e, ed = arrays["q_ref"][:, 0] - q, arrays["qd_ref"][:, 0] - qd
    qdd_ref = arrays["qdd_ref"][:, 0]

    def sig(x, a):
        return np.abs(x) ** a * np.sign(x)

    alpha = 1.0 - np.exp(-g["K"] * dt)
    d_hat = np.empty_like(q)
    tau = np.empty_like(q)
    est, qd_prev, tau_prev = 0.0, qd[0], 0.0
    for k in range(q.size):
        measured = tau_prev - jbar * (qd[k] - qd_prev) / dt  # d = tau - Jbar q'' over the period
        est = est + alpha * (measured - est)
        s = e[k] + g["beta"] * sig(ed[k], g["gamma"])
        u_eq = jbar * (qdd_ref[k] + sig(ed[k], 2.0 - g["gamma"]) / (g["beta"] * g["gamma"])) + est
        u_ct = jbar * (g["k1"] * s + g["k2"] * sig(s, g["p"]))
        tau[k] = np.clip(u_eq + u_ct, -limit, limit)
        d_hat[k] = est
        qd_prev, tau_prev = qd[k], tau[k]
    return tau, d_hat


@pytest.mark.parametrize(
    "plant, scenario, seed",
    [("finger", "gaussian_noise", 3), ("finger", "initial_error", 1), ("liu", "gaussian_noise", 0)],
)
@pytest.mark.slow
def test_numpy_replay_matches_saved_trajectory(tmp_path, plant, scenario, seed):
    arrays, prov = _simulate(
        tmp_path, "--plant", plant, "--scenario", scenario, "--seed", str(seed)
    )
    assert prov["parameters"]["dtype"] == "float64"
    assert arrays["q"].dtype == np.float64
    assert prov["parameters"]["model"] == ("rigid" if plant == "liu" else "flexible")
    assert arrays["tau_d"].shape == (1000, prov["parameters"]["substeps"], 1)
    assert not bool(arrays["diverged"])
    # The run is not trivial: the disturbance is really there and the torque really varies.
    assert np.std(arrays["tau_d"]) > 0.01 * float(
        as_array(prov["parameters"]["scenario"]["disturbance"]["noise_std"])
    )
    states = _replay(arrays, prov)
    saved = np.stack(
        [arrays["q"][:, 0], arrays["theta"][:, 0], arrays["qd"][:, 0], arrays["thetad"][:, 0]], 1
    )
    scale = np.max(np.abs(saved), axis=0)
    np.testing.assert_allclose(states, saved, rtol=0, atol=1e-9 * scale.max())
    # Errors stay at round-off level over the whole run, far below the signal.
    assert np.max(np.abs(states[:, 0] - saved[:, 0])) < 1e-10


@pytest.mark.parametrize("plant", ["finger", "liu"])
@pytest.mark.slow
def test_numpy_nftsm_torque_and_observer_match(tmp_path, plant):
    arrays, prov = _simulate(
        tmp_path, "--plant", plant, "--controller", "ndo_nftsm", "--scenario", "initial_error"
    )
    tau, d_hat = _nftsm_torque(arrays, prov)
    np.testing.assert_allclose(d_hat, arrays["d_hat"][:, 0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(tau, arrays["tau"][:, 0], rtol=1e-9, atol=1e-12)
    # Non-trivial: the observer estimate moves and the reaching term switches.
    assert np.ptp(d_hat) > 1e-3 * np.max(np.abs(tau))
    assert np.sum(np.abs(np.diff(np.sign(arrays["s"][:, 0])))) > 10


@pytest.mark.slow
def test_replay_detects_a_wrong_parameter(tmp_path):
    """The replay is sensitive: a 1 % error in the tendon stiffness is visible."""
    arrays, prov = _simulate(tmp_path, "--scenario", "gaussian_noise")
    ks = as_array(prov["parameters"]["plant"]["tendon_stiffness"])
    prov["parameters"]["plant"]["tendon_stiffness"] = (ks * 1.01).tolist()
    states = _replay(arrays, prov)
    assert np.max(np.abs(states[:, 1] - arrays["theta"][:, 0])) > 1e-7
