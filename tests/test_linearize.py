"""`jf.linearize` and `jaxfinger.sim.margins` against references (float64).

- the autodiff Jacobians equal central finite differences of the nonlinear step map;
- the closed loop's `A` is the interconnection of the separately linearised plant and controller;
- the closed-loop spectral radius predicts the decay of a small perturbation of the nonlinear
  closed loop;
- python-control's finite-difference `linearize` and its `margin` agree (skipped without it).
"""

import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger.dynamics.plants import PlantState
from jaxfinger.sim import linearize as lin
from jaxfinger.sim import margins

Q = 0.3  # rad, the posture


@pytest.fixture(scope="module")
def plant():
    return jf.plants.finger()


@pytest.fixture(scope="module")
def erl_loop(plant):
    return margins.loop(plant, "ndo_erlsmc", at=Q)


def _central_jacobian(f, x, eps):
    cols = []
    for i in range(x.size):
        dx = np.zeros(x.size)
        dx[i] = eps[i]
        cols.append((np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * eps[i]))
    return np.stack(cols, axis=1)


def _open_step(plant, cfg):
    def f(x, u):
        ps = PlantState(*jnp.reshape(x, (4, -1)))
        return jnp.concatenate(lin.plant_step(plant, ps, u, cfg))

    return jax.jit(f)


@pytest.mark.slow
def test_open_loop_jacobians_equal_central_differences(plant):
    m = jf.linearize(plant, at=Q)
    cfg = lin.resolve_config(plant)
    f = _open_step(plant, cfg)
    x0, u0 = jnp.asarray(m.x0), jnp.asarray(m.u0)
    eps = 1e-6 * np.maximum(np.abs(m.x0), 1.0)
    a_fd = _central_jacobian(lambda x: f(x, u0), m.x0, eps)
    b_fd = _central_jacobian(lambda u: f(x0, u), m.u0, [1e-6])
    np.testing.assert_allclose(m.A, a_fd, rtol=0, atol=1e-7 * np.max(np.abs(m.A)))
    np.testing.assert_allclose(m.B, b_fd, rtol=0, atol=1e-7 * np.max(np.abs(m.B)))
    # held still: x0 is a fixed point under the holding torque
    np.testing.assert_allclose(np.asarray(f(x0, u0)), m.x0, atol=1e-12)
    assert m.states == ("plant.q[0]", "plant.qd[0]", "plant.theta[0]", "plant.thetad[0]")


@pytest.mark.slow
def test_closed_loop_is_the_interconnection_and_equals_central_differences(plant, erl_loop):
    p, k, _ = erl_loop
    cl = jf.linearize(plant, "ndo_erlsmc", at=Q)  # the closed loop's own step map
    a = np.block([[p.A + p.B @ k.D @ p.C, p.B @ k.C], [k.B @ p.C, k.A]])
    np.testing.assert_allclose(cl.A, a, atol=1e-12 * np.max(np.abs(a)))
    np.testing.assert_allclose(cl.B[: p.A.shape[0]], p.B, atol=1e-14)
    np.testing.assert_allclose(cl.B[p.A.shape[0] :], 0.0, atol=0)
    np.testing.assert_allclose(erl_loop.closed.A, cl.A, atol=1e-12 * np.max(np.abs(a)))
    assert erl_loop.closed.states == cl.states
    ctrl = jf.controllers.get("ndo_erlsmc")
    cfg = lin.resolve_config(plant)
    step = lin.closed_loop_step(plant, ctrl, ctrl.default_gains, jnp.full(1, Q), cfg)

    @jax.jit
    def f(x):
        cs = type(ctrl.init(ctrl.default_gains, None, _obs0()))(*jnp.reshape(x[4:], (3, -1)))
        ps1, cs1, _ = step(PlantState(*jnp.reshape(x[:4], (4, -1))), cs, jnp.zeros(1))
        return jnp.concatenate([*ps1, *cs1])

    eps = 1e-6 * np.maximum(np.abs(cl.x0), 1.0)
    np.testing.assert_allclose(np.asarray(f(jnp.asarray(cl.x0))), cl.x0, atol=1e-10)  # fixed point
    a_fd = _central_jacobian(f, cl.x0, eps)
    np.testing.assert_allclose(cl.A, a_fd, rtol=0, atol=1e-6 * np.max(np.abs(cl.A)))


def _obs0():
    z = jnp.zeros(1)
    return jf.controllers.Observation(0.0, z + Q, z, z + Q, z, z)


# Robust-tuned NDO-ERLSMC gains (docs/benchmarks/search_boxes.json, run wide/0): the linearised
# closed loop is unstable (|z| = 1.005, the reaching law's boundary-layer slope eps/delta and k
# against the 36 Hz tendon mode), the nonlinear loop settles on a small limit cycle instead.
TUNED_ERL = {"c": 100.10199737548828, "k": 116.93673706054688, "K": 105.30911254882812}


# Both slow (the closed loop's Jacobians compile for seconds; tuned_grows compiles a second one).
@pytest.mark.slow
@pytest.mark.parametrize(
    "tuned",
    [False, True],
    ids=["table1_decays", "tuned_grows"],
)
def test_poles_predict_the_decay_of_a_small_perturbation(plant, erl_loop, tuned):
    """A 10 urad perturbation of the nonlinear closed loop (0.4 s): it follows `A^k dx0` and its
    dominant modal coordinate `(V^-1 dx_k)_i` decays (Table 1) or grows (tuned) like `|z_i|^k`,
    `z_i` the pole of largest modulus (Table 1: a complex pair of period 0.6 s, so the norm
    itself does not show an envelope yet)."""
    ctrl = jf.controllers.get("ndo_erlsmc")
    gains = ctrl.default_gains._replace(**TUNED_ERL) if tuned else ctrl.default_gains
    cl = jf.linearize(plant, ctrl, gains, at=Q) if tuned else erl_loop.closed
    z, v = np.linalg.eig(cl.A)
    i = int(np.argmax(np.abs(z)))
    cfg = lin.resolve_config(plant)
    gains = jax.tree_util.tree_map(jnp.asarray, gains)
    step = lin.closed_loop_step(plant, ctrl, gains, jnp.full(1, Q), cfg)
    cs_type = type(ctrl.init(gains, None, _obs0()))
    x_eq = jnp.asarray(cl.x0)

    def body(x, _):
        cs = cs_type(*jnp.reshape(x[4:], (3, -1)))
        ps1, cs1, _ = step(PlantState(*jnp.reshape(x[:4], (4, -1))), cs, jnp.zeros(1))
        x1 = jnp.concatenate([*ps1, *cs1])
        return x1, x1 - x_eq

    dx0 = np.zeros(cl.x0.size)
    dx0[0] = 1e-5
    _, dx = jax.lax.scan(body, x_eq + dx0, None, length=400)
    dx = np.asarray(dx)
    linear = [dx0]
    for _ in range(400):
        linear.append(cl.A @ linear[-1])
    err = np.max(np.abs(dx - np.asarray(linear[1:]))) / np.max(np.abs(dx))
    assert err < 1e-5, err  # measured 1.6e-8
    modal = np.abs(np.linalg.solve(v, dx.T)[i])  # (400,)
    rate = (modal[-1] / modal[99]) ** (1 / 300)
    assert abs(rate - abs(z[i])) < 1e-5, (rate, abs(z[i]))
    if tuned:
        assert abs(z[i]) > 1 and modal[-1] > 3 * modal[99]  # it grows, and visibly
    else:
        assert abs(z[i]) < 1 and modal[-1] < 0.2 * modal[0]  # it decays, and visibly


@pytest.mark.slow
def test_refuses_switching_laws(plant):
    with pytest.raises(ValueError, match="unbounded slope"):
        jf.linearize(plant, "ndo_nftsm", at=Q)
    with pytest.raises(ValueError, match="boundary_layer_gains"):
        jf.linearize(plant, "na_smc", at=Q)


def test_to_control_without_python_control_says_what_to_install(plant, monkeypatch):
    m = lin.LinearModel(np.eye(1), np.eye(1), np.eye(1), np.zeros((1, 1)), 1e-3,
                        ("x",), ("u",), ("y",), np.zeros(1), np.zeros(1))  # fmt: skip
    monkeypatch.setitem(sys.modules, "control", None)
    with pytest.raises(ImportError, match=r'pip install "jaxfinger\[control\]"'):
        m.to_control()


@pytest.mark.slow
def test_margins_and_poles_are_consistent_and_plot(plant, tmp_path):
    res = margins.analyse(plant, "ndo_erlsmc", at=Q, n_freq=4000)
    from jaxfinger import plotting

    for draw, name in ((plotting.plot_bode, "bode.png"), (plotting.plot_poles, "poles.png")):
        assert (tmp_path / name).stat().st_size > 0 if draw(res, tmp_path / name) else False
    assert res.loop_gain.shape == (4000, 1) and res.freq[-1] < np.pi / res.dt
    assert res.spectral_radius < 1
    assert res.gain_margin[0] > 1 and 0 < res.phase_margin[0] < 180
    # Ms >= 1 / (distance of L to -1 at the phase crossover) = 1 / (1 - 1/GM)
    assert res.ms >= 1 / (1 - 1 / res.gain_margin[0]) - 1e-3
    osc = np.abs(res.poles.imag) > 1e-9
    assert np.all((res.damping[osc] > 0) & (res.damping[osc] < 1))


@pytest.mark.slow
def test_python_control_linearize_and_margin_agree(plant, erl_loop):
    control = pytest.importorskip("control")
    p, k, cl = erl_loop
    ctrl = jf.controllers.get("ndo_erlsmc")
    cfg = lin.resolve_config(plant)
    f = _open_step(plant, cfg)
    sys_nl = control.nlsys(
        lambda t, x, u, params: np.asarray(f(jnp.asarray(x), jnp.asarray(u))),
        lambda t, x, u, params: x[:1], states=4, inputs=1, outputs=1, dt=cfg.dt,
    )  # fmt: skip
    ours = jf.linearize(plant, at=Q)
    theirs = control.linearize(sys_nl, ours.x0, ours.u0, eps=1e-6)
    np.testing.assert_allclose(theirs.A, ours.A, rtol=0, atol=1e-5 * np.max(np.abs(ours.A)))
    np.testing.assert_allclose(theirs.B, ours.B, rtol=0, atol=1e-5 * np.max(np.abs(ours.B)))
    assert isinstance(cl.to_control(), control.StateSpace)
    loop_tf = -(k.to_control() * p.to_control())
    # "frd": the method python-control falls back to here anyway (with a warning)
    gm, pm, _, wg, wp, _ = control.stability_margins(loop_tf, method="frd")
    res = margins.analyse(plant, ctrl, at=Q)
    np.testing.assert_allclose([res.gain_margin[0], res.phase_margin[0]], [gm, pm], rtol=1e-4)
    np.testing.assert_allclose(
        [res.gain_margin_freq[0], res.phase_margin_freq[0]], [wg, wp], rtol=1e-4
    )


def test_the_control_page_table_is_the_benchmark_json():
    import importlib.util
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("bench_margins", root / "benchmarks/margins.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    data = json.loads((root / "docs/benchmarks/margins.json").read_text())
    page = (root / "docs/control.md").read_text(encoding="utf-8")
    for key, body in bench.tables(data).items():
        begin, end = bench.MARKERS[key]
        assert f"{begin}\n{body}\n{end}" in page, key


@pytest.mark.slow
def test_analyse_cli_reports_margins_and_refuses_switching_laws_in_one_line(tmp_path, capsys):
    from jaxfinger.cli import main

    out = tmp_path / "m.json"
    assert main(["analyse", "--controller", "ndo_erlsmc", "--at", "0.3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "GM 12.07 dB" in text and "(stable)" in text  # Table 1 at 0.3 rad, as above
    import json

    assert json.loads(out.read_text())["result"]["stable"] is True
    assert main(["analyse", "--controller", "ndo_nftsm"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "unbounded slope" in err


@pytest.mark.slow  # about 1 min on one core: the 3-joint chain's Jacobians compile slowly
def test_finger3_closed_loop_is_the_interconnection_and_has_three_loops():
    """Three joints: the MIMO closed loop is the interconnection of plant and controller, and
    each loop broken in turn (the others closed) has its own margins."""
    plant3 = jf.plants.finger3()
    q3 = [0.3, 0.4, 0.2]
    lp = margins.loop(plant3, "ndo_pid", at=q3)
    cl = jf.linearize(plant3, "ndo_pid", at=q3)
    np.testing.assert_allclose(lp.closed.A, cl.A, atol=1e-12 * np.max(np.abs(cl.A)))
    assert cl.A.shape == (24, 24) and len(cl.states) == 24
    res = margins.analyse(plant3, "ndo_pid", at=q3, n_freq=3000)
    assert res.stable and res.gain_margin.shape == (3,) and np.all(res.gain_margin > 1)
    assert np.all((res.phase_margin > 0) & (res.phase_margin < 180)) and res.ms >= 1


@pytest.mark.slow
def test_the_closed_loop_linearises_in_float32_to_the_float64_poles(plant, erl_loop, float32):
    # float32, the library's default: Newton stops at float32's rounding floor (a resting
    # velocity keeps a residual of a few ulp) instead of refusing the equilibrium
    model = jf.linearize(jf.plants.finger(), "ndo_erlsmc", at=Q)
    assert model.A.dtype == np.float32
    radius32 = np.max(np.abs(np.linalg.eigvals(np.asarray(model.A, np.float64))))
    radius64 = np.max(np.abs(np.linalg.eigvals(np.asarray(erl_loop.closed.A))))
    assert abs(radius32 - radius64) < 1e-5, (radius32, radius64)
