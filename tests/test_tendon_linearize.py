"""`jf.linearize` of the tendon plant against references (float64, `finger_tendon`, q = 0.3 rad).

The references are the rollout's own step maps, not the linearisation's: `tendon_rollout.open_loop`
(open loop) and the scan body of `tendon_rollout.closed_loop` (closed loop, a constant reference),
so the Jacobians are checked against independently written code:

- autodiff Jacobians = central finite differences of those maps;
- python-control's finite-difference `linearize` of the open-loop map agrees (skipped without it);
- the closed-loop poles predict the decay of a small perturbation of the nonlinear closed loop;
- a slack tendon, an engaged stop and a fingertip on its object are refused in one line.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import jaxfinger as jf
from jaxfinger.dynamics import contact, tendons
from jaxfinger.sim import linearize as lin
from jaxfinger.sim import scenarios, tendon_rollout

Q = 0.3  # rad
CTRL = "ndo_pid"


@pytest.fixture(scope="module")
def tp():
    return tendons.finger_tendon()


@pytest.fixture(scope="module")
def cfg(tp):
    return lin.resolve_config(tp)


def _central(f, x, eps):
    cols = []
    for i in range(x.size):
        dx = np.zeros(x.size)
        dx[i] = eps[i]
        cols.append((np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * eps[i]))
    return np.stack(cols, axis=1)


def _open_map(tp, cfg):
    """`(x, u) -> x'` through `tendon_rollout.open_loop` (one period)."""
    n, m = tp.routing.shape
    sizes = np.cumsum([n, n, m])

    def f(x, u):
        st = tendons.TendonState(*np.split(np.asarray(x), sizes))
        states, _ = tendon_rollout.open_loop(
            tp, st, jnp.asarray(u)[None], cfg.dt, cfg.substeps, cfg.integrator
        )
        return np.concatenate([np.asarray(a[-1]) for a in states])

    return f


@pytest.fixture(scope="module")
def open_model(tp):
    return jf.linearize(tp, at=Q)


@pytest.mark.slow
def test_open_loop_equals_central_differences_and_python_control(tp, cfg, open_model):
    m = open_model
    assert m.A.shape == (6, 6) and m.B.shape == (6, 2) and m.inputs == ("u_motor[0]", "u_motor[1]")
    assert m.states[2:4] == ("plant.theta[0]", "plant.theta[1]")
    f = _open_map(tp, cfg)
    np.testing.assert_allclose(f(m.x0, m.u0), m.x0, atol=1e-12)  # held still: a fixed point
    eps = 1e-6 * np.maximum(np.abs(m.x0), 1.0)
    a_fd = _central(lambda x: f(x, m.u0), m.x0, eps)
    b_fd = _central(lambda u: f(m.x0, u), m.u0, [1e-6, 1e-6])
    # measured 3e-10 and 1e-10 of the largest entry (rounding of the differences)
    np.testing.assert_allclose(m.A, a_fd, rtol=0, atol=1e-7 * np.max(np.abs(m.A)))
    np.testing.assert_allclose(m.B, b_fd, rtol=0, atol=1e-7 * np.max(np.abs(m.B)))
    control = pytest.importorskip("control")
    sys_nl = control.nlsys(
        lambda t, x, u, params: f(x, u), lambda t, x, u, params: x[:1],
        states=6, inputs=2, outputs=1, dt=cfg.dt,
    )  # fmt: skip
    theirs = control.linearize(sys_nl, m.x0, m.u0, eps=1e-6)
    np.testing.assert_allclose(theirs.A, m.A, rtol=0, atol=1e-5 * np.max(np.abs(m.A)))
    np.testing.assert_allclose(theirs.B, m.B, rtol=0, atol=1e-5 * np.max(np.abs(m.B)))
    assert isinstance(m.to_control(), control.StateSpace)


def _closed_map(tp, cfg, gains):
    """The rollout's closed-loop body as `x -> x'` on the flattened (plant, controller) state."""
    ctrl = jf.controllers.get(CTRL)
    scen = scenarios.scenario(reference=scenarios.Reference(offset=Q))
    carry0, body, _ = tendon_rollout.closed_loop(tp, ctrl, gains, scen, cfg)
    x0, unravel = ravel_pytree((tuple(carry0.state), carry0.ctrl_state))

    @jax.jit
    def f(x):
        parts, cs = unravel(x)
        new, _ = body(carry0._replace(state=tendons.TendonState(*parts), ctrl_state=cs), 0)
        return ravel_pytree((tuple(new.state), new.ctrl_state))[0]

    return f


@pytest.mark.slow
def test_closed_loop_equals_differences_of_the_rollout_and_poles_predict_the_decay(
    tp, cfg, open_model
):
    """A 10 urad perturbation of the rollout's nonlinear closed loop follows `A^k dx0` and its
    dominant modal coordinate decays like `|z|^k` (400 periods), the pole of largest modulus."""
    ctrl = jf.controllers.get(CTRL)
    gains = jax.tree_util.tree_map(jnp.asarray, ctrl.default_gains)
    cl = jf.linearize(tp, ctrl, gains, at=Q)
    assert cl.A.shape == (10, 10) and cl.states[:6] == open_model.states
    f = _closed_map(tp, cfg, gains)
    x_eq = jnp.asarray(cl.x0)
    np.testing.assert_allclose(np.asarray(f(x_eq)), cl.x0, atol=1e-10)  # the rollout's fixed point
    eps = 1e-6 * np.maximum(np.abs(cl.x0), 1.0)
    a_fd = _central(lambda x: f(jnp.asarray(x)), cl.x0, eps)
    np.testing.assert_allclose(cl.A, a_fd, rtol=0, atol=1e-6 * np.max(np.abs(cl.A)))

    z, v = np.linalg.eig(cl.A)
    i = int(np.argmax(np.abs(z)))
    dx0 = np.zeros(cl.x0.size)
    dx0[0] = 1e-5

    def step(x, _):
        x1 = f(x)
        return x1, x1 - x_eq

    _, dx = jax.lax.scan(step, x_eq + dx0, None, length=400)
    dx = np.asarray(dx)
    linear = [dx0]
    for _ in range(400):
        linear.append(cl.A @ linear[-1])
    err = np.max(np.abs(dx - np.asarray(linear[1:]))) / np.max(np.abs(dx))
    assert err < 1e-5, err
    modal = np.abs(np.linalg.solve(v, dx.T)[i])
    rate = (modal[-1] / modal[99]) ** (1 / 300)
    assert abs(z[i]) < 1 and abs(rate - abs(z[i])) < 1e-5, (rate, abs(z[i]))
    states = tendons.TendonState(*np.split(dx[:, :6] + cl.x0[:6], [1, 2, 4], axis=1))
    assert np.asarray(jax.vmap(lambda s: tendons.tension(tp, s))(states)).min() > 1.0  # taut


def test_refuses_slack_tendons_stops_and_contact_in_one_line(tp):
    loose = tendons.check(tp._replace(f_min=0 * tp.f_min, f_internal=jnp.asarray(0.0)))
    for plant, at, match in (
        (loose, Q, "tendon 1 is slack"),  # gravity on the flexor, the extensor at 0 N
        (tp, float(tp.q_max[0]) + 0.01, "joint 0 at q = 1.58 rad is on or past its stop"),
        (tp._replace(contact=contact.above(tp.link.length, Q)), Q, "fingertip touches"),
    ):
        with pytest.raises(ValueError, match=match) as err:
            jf.linearize(plant, at=at)
        assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="on or past its stop"):  # before any Newton step
        jf.linearize(tp, CTRL, at=float(tp.q_max[0]) + 0.01)
