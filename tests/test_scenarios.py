"""jaxfinger.scenarios: references, disturbances, the held Gaussian noise, validation (float64)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfinger as jf
from jaxfinger import scenarios as S

DT = 1e-3


def reference(ref, t):
    return tuple(np.asarray(x) for x in S.reference_at(ref, jnp.asarray(t)))


def central_difference(fn, t, h=2e-6):
    # Truncation h^2 q'''/6 and round-off eps q / h both stay below 1e-9 relative.
    return (fn(t + h) - fn(t - h)) / (2 * h)


# --- references ------------------------------------------------------------------------------


@pytest.mark.slow
def test_sine_reference_value_and_derivatives():
    ref = S.sine(amplitude=0.7, frequency=2.5, offset=0.3, phase=0.4)
    t = np.linspace(0.0, 4.0, 41)
    q, qd, qdd = reference(ref, t)
    np.testing.assert_allclose(q, 0.3 + 0.7 * np.sin(2.5 * t + 0.4), rtol=1e-14)
    np.testing.assert_allclose(qd, central_difference(lambda s: reference(ref, s)[0], t), rtol=1e-8)
    np.testing.assert_allclose(
        qdd, central_difference(lambda s: reference(ref, s)[1], t), rtol=1e-8
    )


def test_step_reference_jumps_and_its_step_free_part_is_smooth():
    ref = S.step_reference(size=0.5, time=0.2, offset=0.1)._replace(amplitude=0.2)  # plus a sine
    t = np.array([0.05, 0.15, 0.25, 0.9])  # away from the step
    q, qd, qdd = reference(ref, t)
    np.testing.assert_allclose(qd, central_difference(lambda s: reference(ref, s)[0], t), rtol=1e-8)
    np.testing.assert_allclose(
        qdd, central_difference(lambda s: reference(ref, s)[1], t), rtol=1e-7
    )
    np.testing.assert_allclose(q - 0.2 * np.sin(t), 0.1 + 0.5 * (t >= 0.2), rtol=1e-14)
    # H(0) = 1: the step is in effect from its time on.
    before, at = reference(ref, 0.2 - 1e-9)[0], reference(ref, 0.2)[0]
    np.testing.assert_allclose(at - before, 0.5, rtol=1e-7)


@pytest.mark.slow
def test_minimum_jerk_grasp_is_c2_with_the_right_end_points():
    amp, start, duration, offset = 1.2, 0.5, 0.8, 0.1
    ref = S.grasp(amplitude=amp, start=start, duration=duration, offset=offset)
    end = start + duration
    for t_edge, q_edge in ((start, offset), (end, offset + amp)):
        for side in (-1e-9, 0.0, 1e-9):  # q, q', q'' continuous: no jump across the end points
            q, qd, qdd = reference(ref, t_edge + side)
            np.testing.assert_allclose(q, q_edge, atol=1e-8)
            np.testing.assert_allclose([qd, qdd], 0.0, atol=1e-6)
    inside = np.linspace(start + 0.05, end - 0.05, 13)
    q, qd, qdd = reference(ref, inside)
    np.testing.assert_allclose(
        qd, central_difference(lambda s: reference(ref, s)[0], inside), rtol=1e-8, atol=1e-10
    )
    np.testing.assert_allclose(
        qdd, central_difference(lambda s: reference(ref, s)[1], inside), rtol=1e-7, atol=1e-8
    )
    # The minimum-jerk peak velocity, 15/8 amp / duration at mid-course.
    np.testing.assert_allclose(reference(ref, start + duration / 2)[1], 1.875 * amp / duration)
    outside = reference(ref, np.array([0.0, 0.2, 2.0, 5.0]))
    np.testing.assert_allclose(outside[0], [offset, offset, offset + amp, offset + amp])


# --- Gaussian noise --------------------------------------------------------------------------


def test_noise_samples_have_the_requested_mean_and_variance(key):
    dist = S.gaussian(variance=0.04, mean=0.1)
    n = 200_000
    w = np.asarray(S.noise_samples(dist, key, n, 2, jnp.float64))
    assert w.dtype == np.float64
    sigma = 0.2
    # 5-sigma bands of the sample mean and variance.
    np.testing.assert_allclose(w.mean(axis=0), 0.1, atol=5 * sigma / math.sqrt(n))
    np.testing.assert_allclose(w.var(axis=0), 0.04, atol=5 * 0.04 * math.sqrt(2 / n))
    assert abs(np.corrcoef(w.T)[0, 1]) < 5 / math.sqrt(n)  # independent joints


@pytest.fixture(scope="module")
def noisy_rollout():
    """Noise only, held 50 ms, on the one-joint finger (1 s, 1 ms, 1 RK4 substep)."""
    ctrl = jf.controllers.get("ndo_erlsmc")
    scen = S.scenario(S.sine(), S.gaussian(variance=0.01, hold=0.05), seed=5)
    traj = jf.simulate(jf.plants.finger(), ctrl, None, scen, t_final=1.0)
    return scen, traj


def test_noise_is_held_for_exactly_noise_hold(noisy_rollout):
    scen, traj = noisy_rollout
    tau_d = np.asarray(traj.tau_d[:, 0, 0])
    jumps = np.flatnonzero(np.diff(tau_d) != 0) + 1
    # Piecewise constant, with a jump at every multiple of 50 steps and nowhere else.
    np.testing.assert_array_equal(jumps, np.arange(50, 1000, 50))
    # The held values are the scenario's samples, one per hold interval, in order.
    dist = jax.tree_util.tree_map(lambda x: jnp.full((1,), x, dtype=float), scen.disturbance)
    samples = np.asarray(S.noise_samples(dist, scen.key, 1000, 1, jnp.float64))
    # (up to the last ulp of `mean + std * white`, fused differently under jit)
    np.testing.assert_allclose(tau_d, samples[np.arange(1000) // 50, 0], rtol=1e-15)


@pytest.mark.slow
def test_held_noise_indexes_one_sample_per_hold(key):
    dist = jax.tree_util.tree_map(lambda x: jnp.full((3,), x, dtype=float), S.gaussian(hold=0.004))
    samples = S.noise_samples(dist, key, 20, 3, jnp.float64)
    for k in range(20):
        np.testing.assert_array_equal(S.held_noise(dist, samples, k, DT), samples[k // 4])


def test_same_key_same_noise_different_key_different(noisy_rollout):
    scen, traj = noisy_rollout
    ctrl = jf.controllers.get("ndo_erlsmc")
    again = jf.simulate(jf.plants.finger(), ctrl, None, scen, t_final=1.0)
    other = scen._replace(key=jax.random.PRNGKey(6))
    moved = jf.simulate(jf.plants.finger(), ctrl, None, other, t_final=1.0)
    np.testing.assert_array_equal(np.asarray(again.tau_d), np.asarray(traj.tau_d))
    assert not np.allclose(np.asarray(moved.tau_d), np.asarray(traj.tau_d))
    dist = S.gaussian()
    k1, k2 = jax.random.PRNGKey(1), jax.random.PRNGKey(2)
    a, b = (np.asarray(S.noise_samples(dist, k, 10, 1, jnp.float64)) for k in (k1, k1))
    c = np.asarray(S.noise_samples(dist, k2, 10, 1, jnp.float64))
    np.testing.assert_array_equal(a, b)
    assert np.all(a != c)


# --- combining disturbances -----------------------------------------------------------------


def test_combine_adds_the_components():
    step, sine = S.constant(-0.2, time=0.3), S.sinusoid(0.05, frequency=2.0, phase=0.1)
    both = S.combine(step, sine, S.gaussian(0.01, mean=0.1), S.gaussian(0.04, mean=-0.05))
    t = np.linspace(0.0, 2.0, 21)
    total = S.deterministic_disturbance_at(both, jnp.asarray(t))
    parts = S.deterministic_disturbance_at(step, jnp.asarray(t)) + S.deterministic_disturbance_at(
        sine, jnp.asarray(t)
    )
    np.testing.assert_allclose(np.asarray(total), np.asarray(parts), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(total), -0.2 * (t >= 0.3) + 0.05 * np.sin(2 * t + 0.1))
    # Independent Gaussian parts: means add, variances add.
    np.testing.assert_allclose(both.noise_mean, 0.05, rtol=1e-14)
    np.testing.assert_allclose(np.square(both.noise_std), 0.05, rtol=1e-14)
    with pytest.raises(ValueError, match="only one sinusoidal component"):
        S.combine(sine, S.sinusoid(0.1))


# --- presets and validation ----------------------------------------------------------------


def test_presets_build_and_match_the_paper_settings():
    for name in S.PRESETS:
        scen = S.get(name)
        assert isinstance(scen, S.Scenario)
        S.check(scen, DT)
    gauss = S.gaussian_noise()
    np.testing.assert_allclose(gauss.disturbance.noise_std**2, 0.01)  # Sec. 4: variance 0.01
    assert gauss.disturbance.noise_hold == 0.1
    assert S.step_disturbance().disturbance.constant == -5.0  # Fig. 8
    assert S.sine_disturbance().disturbance.sine_amplitude == 0.05  # Fig. 9
    np.testing.assert_array_equal(S.scenario(seed=4).key, jax.random.PRNGKey(4))


def test_initial_error_preset_starts_at_rest_one_radian_off():
    ctrl = jf.controllers.get("ndo_erlsmc")
    traj = jf.simulate(jf.plants.finger(), ctrl, None, S.initial_error(), t_final=1.0)
    np.testing.assert_allclose(traj.e[0], 1.0)
    np.testing.assert_allclose(traj.qd[0], 0.0, atol=1e-15)


def test_unknown_scenario_name_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown scenario 'windy'.*gaussian_noise"):
        S.get("windy")


@pytest.mark.parametrize("hold", [0.0015, 0.0005, 0.1001])
def test_check_rejects_a_hold_that_is_not_a_multiple_of_dt(hold):
    scen = S.gaussian_noise(hold=hold)
    message = r"noise_hold=.* must be a whole multiple \(>= 1\) of the control period dt=0\.001"
    with pytest.raises(ValueError, match=message):
        S.check(scen, DT)
    with pytest.raises(ValueError, match="noise_hold"):
        jf.simulate(jf.plants.finger(), jf.controllers.get("ndo_pid"), None, scen, t_final=0.1)


@pytest.mark.parametrize(
    ("scen", "message"),
    [
        (S.scenario(S.grasp(duration=0.0)), r"reference\.grasp_duration must be > 0"),
        (S.scenario(inertia_scale=0.0), r"inertia_scale must be > 0"),
        (S.scenario(S.sine(amplitude=math.nan)), r"reference\.amplitude must be finite"),
        (S.scenario(None, S.constant(math.inf)), r"disturbance\.constant must be finite"),
        (S.scenario(None, S.Disturbance(noise_std=-0.1)), r"noise_std must be >= 0"),
    ],
)
def test_check_rejects_bad_fields_by_name(scen, message):
    with pytest.raises(ValueError, match=message):
        S.check(scen, DT)
