"""jaxfinger.metrics on synthetic trajectories with known errors and torques (float64).

Samples sit at `t_k = k dt`; integrals are the rectangle rule `dt sum_k f(t_k)`, so for
`e = a exp(-t/T)` every integral is a geometric series with a closed form, and differs from the
continuous integral by the rectangle rule's `dt (f(0) - f(t_N)) / 2 + O(dt^2)`.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfinger import metrics
from jaxfinger.sim.rollout import Trajectory

DT = 1e-3
N = 3000  # 3 s
T_CONST = 0.2  # s, time constant of the synthetic error
A = np.array([0.8, -0.3])  # rad, per joint (one negative: |e| matters)


def synthetic(e, tau=None, q_ref=None, d=None, d_hat=None, dt=DT):
    """A `Trajectory` with tracking error `e` (N, n) and torque `tau`; other fields benign."""
    e = jnp.asarray(e)
    n_steps = e.shape[0]
    zeros = jnp.zeros_like(e)
    q_ref = zeros if q_ref is None else jnp.broadcast_to(jnp.asarray(q_ref), e.shape)
    return Trajectory(
        t=jnp.arange(n_steps) * dt,
        q=q_ref - e,
        qd=zeros,
        theta=q_ref - e,
        thetad=zeros,
        tau=zeros if tau is None else jnp.asarray(tau),
        q_ref=q_ref,
        qd_ref=zeros,
        qdd_ref=zeros,
        tau_d=zeros[:, None, :],
        d=zeros if d is None else jnp.asarray(d),
        d_hat=zeros if d_hat is None else jnp.asarray(d_hat),
        s=zeros,
        diverged=jnp.asarray(False),
        t_diverged=jnp.asarray(jnp.inf),
    )


def exponential_error(a=A, n_steps=N):
    t = np.arange(n_steps) * DT
    return a[None, :] * np.exp(-t[:, None] / T_CONST)


def geometric(r, k0, k1):
    """`sum_{k=k0}^{k1} r^k`."""
    return (r**k0 - r ** (k1 + 1)) / (1.0 - r)


def arith_geometric(r, k0, k1):
    """`sum_{k=k0}^{k1} k r^k`, from `d/dr sum r^k`."""

    def upto(m):  # sum_{k=0}^{m} k r^k
        return r * (1 - (m + 1) * r**m + m * r ** (m + 1)) / (1 - r) ** 2

    return upto(k1) - (upto(k0 - 1) if k0 > 0 else 0.0)


R = math.exp(-DT / T_CONST)


@pytest.fixture(scope="module")
def exp_traj():
    return synthetic(exponential_error())


def test_integral_metrics_of_an_exponential_error(exp_traj):
    n_joints = len(A)
    abs_a, a2 = np.sum(np.abs(A)), np.sum(A**2)
    iae = DT * abs_a * geometric(R, 0, N - 1)
    ise = DT * a2 * geometric(R**2, 0, N - 1)
    itae = DT**2 * abs_a * arith_geometric(R, 0, N - 1)
    np.testing.assert_allclose(metrics.iae(exp_traj), iae, rtol=1e-11)
    np.testing.assert_allclose(metrics.ise(exp_traj), ise, rtol=1e-11)
    np.testing.assert_allclose(metrics.itae(exp_traj), itae, rtol=1e-10)
    np.testing.assert_allclose(metrics.mae(exp_traj), iae / (DT * N * n_joints), rtol=1e-11)
    np.testing.assert_allclose(metrics.mse(exp_traj), ise / (DT * N * n_joints), rtol=1e-11)
    # Against the continuous integrals: Euler-Maclaurin for the left rectangle rule,
    # sum - integral = dt (f(0) - f(t_N)) / 2 + dt^2 (f'(t_N) - f'(0)) / 12 + O(dt^4).
    t_end = N * DT
    iae_c = abs_a * T_CONST * (1 - math.exp(-t_end / T_CONST))
    ise_c = a2 * T_CONST / 2 * (1 - math.exp(-2 * t_end / T_CONST))
    x = t_end / T_CONST
    itae_c = abs_a * T_CONST**2 * (1 - math.exp(-x) * (1 + x))
    decay = math.exp(-x)

    def excess(f0, f_end, df0, df_end):
        return DT * (f0 - f_end) / 2 + DT**2 * (df_end - df0) / 12

    iae_excess = excess(abs_a, abs_a * decay, -abs_a / T_CONST, -abs_a * decay / T_CONST)
    ise_excess = excess(a2, a2 * decay**2, -2 * a2 / T_CONST, -2 * a2 * decay**2 / T_CONST)
    itae_excess = excess(0.0, abs_a * t_end * decay, abs_a, abs_a * decay * (1 - x))
    np.testing.assert_allclose(float(metrics.iae(exp_traj)) - iae_c, iae_excess, rtol=1e-5)
    np.testing.assert_allclose(float(metrics.ise(exp_traj)) - ise_c, ise_excess, rtol=1e-5)
    np.testing.assert_allclose(float(metrics.itae(exp_traj)) - itae_c, itae_excess, rtol=1e-5)


def test_windowed_metrics_use_the_inclusive_window(exp_traj):
    k0, k1 = 500, 1000  # [0.5 s, 1.0 s], both ends included
    abs_a, a2 = np.sum(np.abs(A)), np.sum(A**2)
    count = (k1 - k0 + 1) * len(A)
    np.testing.assert_allclose(
        metrics.iae(exp_traj, 0.5, 1.0), DT * abs_a * geometric(R, k0, k1), rtol=1e-11
    )
    np.testing.assert_allclose(
        metrics.mse(exp_traj, 0.5, 1.0), a2 * geometric(R**2, k0, k1) / count, rtol=1e-11
    )
    np.testing.assert_allclose(
        metrics.mae(exp_traj, t_start=0.5), abs_a * geometric(R, k0, N - 1) / ((N - k0) * 2)
    )
    np.testing.assert_allclose(
        metrics.itae(exp_traj, 0.5, 1.0), DT**2 * abs_a * arith_geometric(R, k0, k1), rtol=1e-10
    )


def test_settling_time_of_an_exponential_in_the_2_percent_band():
    e = exponential_error(np.array([1.0]))
    # Tracking a unit step: the band is 2 % of the peak |q_ref|.
    traj = synthetic(e, q_ref=jnp.ones((N, 1)))
    t_s = float(metrics.settling_time(traj)[0])
    exact = T_CONST * math.log(50.0)
    assert exact <= t_s <= exact + DT
    # A reference of amplitude 2 doubles the band: |e| <= 0.04 after T ln 25.
    t_s2 = float(metrics.settling_time(synthetic(e, q_ref=2 * jnp.ones((N, 1))))[0])
    assert T_CONST * math.log(25.0) <= t_s2 <= T_CONST * math.log(25.0) + DT
    # An absolute band of 0.01 rad.
    t_abs = float(metrics.settling_time(traj, band=0.01, scale=1.0)[0])
    assert T_CONST * math.log(100.0) <= t_abs <= T_CONST * math.log(100.0) + DT


def test_settling_time_edge_cases():
    ref = jnp.ones((100, 1))
    never_out = synthetic(jnp.full((100, 1), 0.001), q_ref=ref)
    out_at_end = synthetic(jnp.full((100, 1), 0.5), q_ref=ref)
    assert float(metrics.settling_time(never_out)[0]) == 0.0
    assert math.isinf(float(metrics.settling_time(out_at_end)[0]))


def second_order_step(zeta, omega, t):
    wd = omega * math.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * omega * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)
    )


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_overshoot_of_an_underdamped_step_response(direction):
    zeta, omega = 0.3, 10.0
    t = np.arange(N) * DT
    q = direction * second_order_step(zeta, omega, t)[:, None]  # from 0 to +-1
    traj = synthetic(direction * np.ones((N, 1)) - q, q_ref=direction * np.ones((N, 1)))
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))  # 37.2 %
    # The sampled peak misses the true one by O((omega_d dt)^2) ~ 1e-4 relative.
    np.testing.assert_allclose(float(metrics.overshoot(traj)[0]), expected, rtol=1e-3)


def test_overshoot_is_zero_for_a_monotone_response():
    t = np.arange(N) * DT
    q = (1 - np.exp(-t / T_CONST))[:, None]
    traj = synthetic(1.0 - q, q_ref=np.ones((N, 1)))
    assert float(metrics.overshoot(traj)[0]) == 0.0


def square_wave(amplitude, period_samples, n_steps):
    k = np.arange(n_steps)
    return amplitude * np.where((k // period_samples) % 2 == 0, 1.0, -1.0)


def test_chattering_index_effort_and_peak_of_a_square_wave():
    amp = np.array([0.3, 0.05])
    m = 7  # samples between switches
    tau = np.stack([square_wave(a, m, N) for a in amp], axis=1)
    traj = synthetic(np.zeros((N, 2)), tau=tau)
    switches = (N - 1) // m  # jumps between samples k and k + 1
    np.testing.assert_allclose(metrics.chattering_index(traj), 2 * np.sum(amp) * switches)
    np.testing.assert_allclose(metrics.control_effort(traj), np.sum(amp**2) * N * DT, rtol=1e-12)
    np.testing.assert_allclose(metrics.peak_torque(traj), amp, rtol=1e-15)
    # Window [0.5 s, 1.0 s]: only pairs with both samples inside count.
    k = np.arange(500, 1000)
    inside = np.sum((k // m) != ((k + 1) // m))
    np.testing.assert_allclose(
        metrics.chattering_index(traj, 0.5, 1.0), 2 * np.sum(amp) * inside, rtol=1e-12
    )
    # A smooth torque of the same amplitude barely registers.
    smooth = synthetic(np.zeros((N, 2)), tau=np.outer(np.sin(np.arange(N) * DT), amp))
    assert float(metrics.chattering_index(smooth)) < 2 * np.sum(amp)


def test_observer_error_is_the_rms_of_d_minus_d_hat():
    t = np.arange(N) * DT
    d = np.full((N, 1), -0.4)
    b = 0.02
    d_hat = d - b * np.sin(2 * np.pi * t / 0.5)[:, None]  # 6 whole periods
    traj = synthetic(np.zeros((N, 1)), d=d, d_hat=d_hat)
    np.testing.assert_allclose(metrics.observer_error(traj), b / math.sqrt(2), rtol=1e-12)


def test_paper_cost_is_weighted_iae_plus_absolute_effort(exp_traj):
    tau = np.stack([square_wave(0.3, 5, N), np.full(N, -0.1)], axis=1)
    traj = exp_traj._replace(tau=jnp.asarray(tau))
    effort = DT * np.sum(np.abs(tau))
    np.testing.assert_allclose(
        metrics.paper_cost(traj, w1=0.7, w2=0.3),
        0.7 * float(metrics.iae(traj)) + 0.3 * effort,
        rtol=1e-12,
    )
    default = 0.999 * float(metrics.iae(traj)) + 0.001 * effort
    np.testing.assert_allclose(metrics.paper_cost(traj), default, rtol=1e-12)


def test_summary_reports_plain_numbers(exp_traj):
    out = metrics.summary(exp_traj)
    assert out["diverged"] is False
    for key, value in out.items():
        if key != "diverged":
            assert isinstance(value, float), key
    np.testing.assert_allclose(out["mse"], float(metrics.mse(exp_traj)))
    np.testing.assert_allclose(out["iae"], float(metrics.iae(exp_traj)))


@pytest.mark.slow
def test_metrics_are_differentiable_where_smooth():
    t = jnp.arange(N) * DT

    def traj_of(a):
        return synthetic((a * jnp.exp(-t / T_CONST))[:, None])

    a = 0.6
    n = float(N)
    np.testing.assert_allclose(
        jax.grad(lambda a: metrics.mse(traj_of(a)))(a), 2 * a * geometric(R**2, 0, N - 1) / n
    )
    np.testing.assert_allclose(
        jax.grad(lambda a: metrics.mae(traj_of(a)))(a), geometric(R, 0, N - 1) / n
    )
    for fn in (metrics.iae, metrics.ise, metrics.itae, metrics.paper_cost):
        g = jax.grad(lambda a, fn=fn: fn(traj_of(a)))(a)
        assert np.isfinite(float(g)) and float(g) > 0
