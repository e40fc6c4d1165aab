"""`jf.plants.to_mjcf` of the joint plants against MuJoCo, and `jaxfinger export`.

Tolerance: MuJoCo integrates the exported model with its RK4 at the same step `h` as ours, the
motor torque held over the same periods, so the two open-loop trajectories differ by rounding
(and the 1e-15 kg m^2 rotor bodies): 1e-9 rad is far above that and far below any modelling
difference (a 1 % change of the tendon stiffness moves `q` by ~1e-4 rad here).
"""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger.dynamics import mjcf
from jaxfinger.sim import linearize as lin

DT, SUB, N = 1e-3, 100, 200  # control period, substeps (h = 1e-5 s), periods (0.2 s)


def _torques(plant, q0):
    n = jf.plants.n_joints(plant)
    t = np.arange(N) * DT
    hold = np.asarray(lin.holding_torque(plant, jnp.asarray(q0)))
    amp = 0.3 * np.asarray(plant.torque_limit)
    return hold + amp * np.sin(2 * np.pi * 5 * t[:, None] + np.arange(n))


def _ours(plant, q0, u):
    """Our open loop: `(q (N+1, n), theta(0) (n,))` from the plant at rest at `q0`."""
    cfg = jf.SimConfig(t_final=1.0, dt=DT, substeps=SUB).resolve(plant)
    st = jf.plants.rest_state(plant, jnp.asarray(q0), jnp.zeros(len(q0)), cfg.rigid)
    theta0 = np.asarray(st.theta)
    step = jax.jit(lambda s, tau: lin.plant_step(plant, s, tau, cfg))
    qs = [np.asarray(st.q)]
    for k in range(N):
        st = step(st, jnp.asarray(u[k]))
        qs.append(np.asarray(st.q))
    return np.asarray(qs), theta0


def _mujoco(plant, q0, u, theta0):
    mujoco = pytest.importorskip("mujoco")
    model = mujoco.MjModel.from_xml_string(jf.plants.to_mjcf(plant, timestep=DT / SUB))
    data = mujoco.MjData(model)
    rigid = jf.plants.is_rigid(plant)
    qa, ta, qd, td = mjcf.joint_addresses(model, len(q0), rigid)
    data.qpos[qa] = q0
    if not rigid:
        data.qpos[ta] = theta0
    qs = [data.qpos[qa].copy()]
    for k in range(N):
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[td] = u[k]
        for _ in range(SUB):
            mujoco.mj_step(model, data)
        qs.append(data.qpos[qa].copy())
    return np.asarray(qs)


@pytest.mark.slow
@pytest.mark.parametrize("name, q0", [("finger", [0.3]), ("finger3", [0.3, 0.4, 0.2])])
def test_exported_joint_plant_matches_mujoco(name, q0):
    pytest.importorskip("mujoco")
    plant = jf.plants.get(name)
    u = _torques(plant, q0)
    q, theta0 = _ours(plant, q0, u)
    q_mj = _mujoco(plant, np.asarray(q0), u, theta0)
    assert np.ptp(q) > 0.01  # it moved
    np.testing.assert_allclose(q, q_mj, atol=1e-9, rtol=0)


@pytest.mark.slow  # the fast subset's budget: seconds of compilation
def test_to_mjcf_writes_the_file_and_serves_the_tendon_preset(tmp_path):
    path = tmp_path / "finger3.xml"
    text = jf.plants.to_mjcf("finger3", path)
    assert path.read_text(encoding="utf-8") == text and text.count('type="hinge"') == 6
    assert "<fixed" in jf.plants.to_mjcf(jf.plants.get("finger_tendon"))
    with pytest.raises(ValueError, match="unknown plant"):
        jf.plants.to_mjcf("no_such_plant")


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "jaxfinger", *args], capture_output=True, text=True, timeout=120
    )


@pytest.mark.slow
def test_export_cli_writes_mjcf_and_rejects_bad_input_in_one_line(tmp_path):
    out = tmp_path / "f.xml"
    ok = _cli("export", "--plant", "finger", "--mjcf", str(out))
    assert ok.returncode == 0, ok.stderr
    assert out.read_text(encoding="utf-8") == jf.plants.to_mjcf("finger")
    bad = tmp_path / "bad.xml"
    res = _cli("export", "--plant", "nope", "--mjcf", str(bad))
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    assert "unknown plant" in res.stderr and not bad.exists()
    res = _cli("export", "--plant", "finger", "--mjcf", str(tmp_path / "no_dir" / "x.xml"))
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1


def test_export_cli_contact_object_of_a_tendon_plant(tmp_path, capsys):
    from jaxfinger.cli import main
    from jaxfinger.dynamics import contact

    out = tmp_path / "grasp.xml"
    args = ["export", "--plant", "finger_tendon", "--contact-at", "0.6", "--mjcf", str(out)]
    assert main(args) == 0
    with jax.enable_x64(True):
        tp = jf.plants.get("finger_tendon")
        want = jf.plants.to_mjcf(tp._replace(contact=contact.above(tp.link.length, 0.6)))
    text = out.read_text(encoding="utf-8")
    assert text == want and text.count("<pair ") == 1 and 'contact="disable"' not in text
    assert 'condim="3"' in text and 'cone="elliptic"' in text  # the default object has friction
    bad = tmp_path / "bad.xml"
    capsys.readouterr()
    assert main(["export", "--plant", "finger", "--contact-at", "0.6", "--mjcf", str(bad)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "joint plant" in err and not bad.exists()
