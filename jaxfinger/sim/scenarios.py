"""Scenarios: reference trajectory, disturbance, initial error, inertia scale and PRNG key.

Every field is data (scalars, or `(n,)` per-joint arrays that broadcast against the plant's
joints), so a batch of scenarios is a `jax.vmap`. A reference or disturbance is a sum of
components, each zero unless set:

    q_r(t)   = offset + amplitude sin(frequency t + phase) + step H(t - step_time)
               + grasp mj((t - grasp_start) / grasp_duration)
    tau_d(t) = constant H(t - constant_time) + sine_amplitude sin(sine_frequency t + sine_phase)
               + w_k,     w_k ~ N(noise_mean, noise_std^2), held for noise_hold seconds

`mj(u) = 10u^3 - 15u^4 + 6u^5` on [0, 1] is the minimum-jerk profile (Flash & Hogan 1985), the
usual model of a human-like grasp closure. `H` is the unit step. `tau_d` enters the link side as
in eq. (1). The Gaussian noise is drawn once per rollout from the scenario's key, one sample per
hold interval; the hold time is an explicit, recorded parameter because the errors scale with it
(docs/paper_corrections.md sec. 2: a 1 ms hold gives about 100x smaller errors than a 0.1 s hold).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..io import numbers


class Reference(NamedTuple):
    offset: jax.Array | float = 0.0  # rad
    amplitude: jax.Array | float = 0.0  # rad
    frequency: jax.Array | float = 1.0  # rad/s
    phase: jax.Array | float = 0.0  # rad
    step: jax.Array | float = 0.0  # rad
    step_time: jax.Array | float = 0.0  # s
    grasp: jax.Array | float = 0.0  # rad, minimum-jerk closure amplitude
    grasp_start: jax.Array | float = 0.0  # s
    grasp_duration: jax.Array | float = 1.0  # s, > 0


class Disturbance(NamedTuple):
    constant: jax.Array | float = 0.0  # N m, step disturbance after constant_time
    constant_time: jax.Array | float = 0.0  # s
    sine_amplitude: jax.Array | float = 0.0  # N m
    sine_frequency: jax.Array | float = 1.0  # rad/s
    sine_phase: jax.Array | float = 0.0  # rad
    noise_mean: jax.Array | float = 0.0  # N m
    noise_std: jax.Array | float = 0.0  # N m (variance = noise_std^2)
    noise_hold: jax.Array | float = 0.1  # s, zero-order hold of each noise sample


class Scenario(NamedTuple):
    reference: Reference
    disturbance: Disturbance
    initial_error: jax.Array | float = 0.0  # rad, e(0) = q_r(0) - q(0)
    initial_velocity_error: jax.Array | float = 0.0  # rad/s, e'(0)
    inertia_scale: jax.Array | float = 1.0  # true inertia / nominal (Table 2: 0.8, 1.0, 1.2)
    key: jax.Array | None = None  # PRNG key of the noise (uint32[2]); None: PRNGKey(0)


# --- references ------------------------------------------------------------------------------


def sine(amplitude=1.0, frequency=1.0, offset=0.0, phase=0.0) -> Reference:
    """`q_r = offset + amplitude sin(frequency t + phase)`; the paper's `sin(t)` by default."""
    return Reference(offset=offset, amplitude=amplitude, frequency=frequency, phase=phase)


def step_reference(size=0.5, time=0.0, offset=0.0) -> Reference:
    """`q_r = offset + size H(t - time)` (rad)."""
    return Reference(offset=offset, step=size, step_time=time)


def grasp(amplitude=1.2, start=0.5, duration=1.0, offset=0.0) -> Reference:
    """A smooth minimum-jerk closure from `offset` to `offset + amplitude` (rad) over `duration`."""
    return Reference(offset=offset, grasp=amplitude, grasp_start=start, grasp_duration=duration)


def reference_at(ref: Reference, t):
    """`(q_r, q_r', q_r'')` at time `t` (s); shapes follow the broadcast of the fields."""
    w = ref.frequency
    arg = w * t + ref.phase
    q = ref.offset + ref.amplitude * jnp.sin(arg)
    qd = ref.amplitude * w * jnp.cos(arg)
    qdd = -ref.amplitude * w**2 * jnp.sin(arg)
    q = q + ref.step * (t >= ref.step_time)
    u = jnp.clip((t - ref.grasp_start) / ref.grasp_duration, 0.0, 1.0)
    q = q + ref.grasp * (10 * u**3 - 15 * u**4 + 6 * u**5)
    qd = qd + ref.grasp * (30 * u**2 - 60 * u**3 + 30 * u**4) / ref.grasp_duration
    qdd = qdd + ref.grasp * (60 * u - 180 * u**2 + 120 * u**3) / ref.grasp_duration**2
    return q, qd, qdd


# --- disturbances ----------------------------------------------------------------------------


def no_disturbance() -> Disturbance:
    return Disturbance()


def gaussian(variance=0.01, mean=0.0, hold=0.1) -> Disturbance:
    """Gaussian torque noise, variance in N^2 m^2 (paper Sec. 4: mean 0, variance 0.01).

    `hold` (s) is an ASSUMPTION the paper does not state: 0.1 s gives tracking errors of the
    order of its Table 3 on the default finger; 1 ms gives about 100x smaller ones.
    """
    return Disturbance(noise_mean=mean, noise_std=np.sqrt(variance), noise_hold=hold)


def constant(value=-5.0, time=0.0) -> Disturbance:
    """A step disturbance `value H(t - time)` N m (paper Fig. 8: -5 on its plant)."""
    return Disturbance(constant=value, constant_time=time)


def sinusoid(amplitude=0.05, frequency=1.0, phase=0.0) -> Disturbance:
    """`amplitude sin(frequency t + phase)` N m (paper Fig. 9: 0.05 sin t)."""
    return Disturbance(sine_amplitude=amplitude, sine_frequency=frequency, sine_phase=phase)


def combine(*parts: Disturbance) -> Disturbance:
    """Sum of disturbances. At most one sine (and one onset time, one hold) may be non-trivial."""
    out = Disturbance()
    for d in parts:
        sine_set = float(np.max(np.abs(d.sine_amplitude))) != 0.0
        if sine_set and float(np.max(np.abs(out.sine_amplitude))) != 0.0:
            raise ValueError("combine: only one sinusoidal component is supported")
        if np.any(d.constant) and np.any(out.constant):
            if np.any(np.asarray(d.constant_time) != np.asarray(out.constant_time)):
                raise ValueError("combine: constant components must share one constant_time")
        out = Disturbance(
            constant=out.constant + d.constant,
            constant_time=d.constant_time if np.any(d.constant) else out.constant_time,
            sine_amplitude=d.sine_amplitude if sine_set else out.sine_amplitude,
            sine_frequency=d.sine_frequency if sine_set else out.sine_frequency,
            sine_phase=d.sine_phase if sine_set else out.sine_phase,
            noise_mean=out.noise_mean + d.noise_mean,
            noise_std=np.sqrt(np.square(out.noise_std) + np.square(d.noise_std)),
            noise_hold=d.noise_hold if np.any(d.noise_std) else out.noise_hold,
        )
    return out


def deterministic_disturbance_at(dist: Disturbance, t):
    """The step and sine parts of `tau_d` at time `t` (N m)."""
    return dist.constant * (t >= dist.constant_time) + dist.sine_amplitude * jnp.sin(
        dist.sine_frequency * t + dist.sine_phase
    )


def noise_samples(dist: Disturbance, key, n_steps: int, n_joints: int, dtype):
    """One noise sample per control step, (n_steps, n_joints) N m, before holding.

    Sample `k // hold_steps` is applied during control step `k`, with `hold_steps` the hold
    time in control periods (see `held_noise`).
    """
    # Drawn in float32 and cast, so float32 and float64 runs see the same noise realisation.
    white = jax.random.normal(key, (n_steps, n_joints), dtype=jnp.float32).astype(dtype)
    return dist.noise_mean + dist.noise_std * white


def held_noise(dist: Disturbance, samples, k, dt):
    """Noise applied during control step `k` (held for `noise_hold` s), (n,) N m."""
    hold_steps = jnp.maximum(jnp.round(dist.noise_hold / dt), 1).astype(jnp.int32)  # (n,)
    return samples[k // hold_steps, jnp.arange(samples.shape[-1])]


# --- scenarios -------------------------------------------------------------------------------


def scenario(
    reference: Reference | None = None,
    disturbance: Disturbance | None = None,
    *,
    initial_error=0.0,
    initial_velocity_error=0.0,
    inertia_scale=1.0,
    seed: int = 0,
) -> Scenario:
    """A scenario; the noise key is `jax.random.PRNGKey(seed)`."""
    return Scenario(
        reference=sine() if reference is None else reference,
        disturbance=no_disturbance() if disturbance is None else disturbance,
        initial_error=initial_error,
        initial_velocity_error=initial_velocity_error,
        inertia_scale=inertia_scale,
        key=jax.random.PRNGKey(numbers.check_seed(seed)),  # 0 <= seed < 2**32 (no aliasing)
    )


def gaussian_noise(seed: int = 0, variance=0.01, hold=0.1, **kwargs) -> Scenario:
    """Paper Table 3: `sin(t)` tracking, starting on the reference, Gaussian torque noise."""
    return scenario(sine(), gaussian(variance, hold=hold), seed=seed, **kwargs)


def step_disturbance(value=-5.0, time=0.0, **kwargs) -> Scenario:
    """Paper Fig. 8: `sin(t)` tracking under a constant disturbance."""
    return scenario(sine(), constant(value, time), **kwargs)


def sine_disturbance(amplitude=0.05, frequency=1.0, **kwargs) -> Scenario:
    """Paper Fig. 9: `sin(t)` tracking under `0.05 sin t`."""
    return scenario(sine(), sinusoid(amplitude, frequency), **kwargs)


def initial_error(error=1.0, seed: int = 0, variance=0.01, hold=0.1, **kwargs) -> Scenario:
    """Paper Fig. 7 / Table 2: `sin(t)` from `q(0) = q_r(0) - error` at rest, Gaussian noise.

    ASSUMPTION (docs/paper_corrections.md sec. 3): Table 2's MSE/MAE^2 of about 6.3 points to a
    start-up transient of about 1 rad; the finger starts at rest (`e'(0) = q_r'(0)`).
    """
    return scenario(
        sine(),
        gaussian(variance, hold=hold),
        initial_error=error,
        initial_velocity_error=1.0,
        seed=seed,
        **kwargs,
    )


def nominal() -> Scenario:
    """`sin(t)` tracking from the reference, no disturbance."""
    return scenario()


PRESETS = {
    "nominal": nominal,
    "gaussian_noise": gaussian_noise,
    "step_disturbance": step_disturbance,
    "sine_disturbance": sine_disturbance,
    "initial_error": initial_error,
}


def get(name: str, **kwargs) -> Scenario:
    """A preset scenario by name: one of `PRESETS`."""
    if name not in PRESETS:
        raise ValueError(f"unknown scenario {name!r}; valid names: {sorted(PRESETS)}")
    return PRESETS[name](**kwargs)


def check(scen: Scenario, dt: float) -> Scenario:
    """Validate a concrete scenario; raise ValueError naming the bad field."""
    leaves = {
        **{f"reference.{k}": v for k, v in scen.reference._asdict().items()},
        **{f"disturbance.{k}": v for k, v in scen.disturbance._asdict().items()},
        "initial_error": scen.initial_error,
        "initial_velocity_error": scen.initial_velocity_error,
        "inertia_scale": scen.inertia_scale,
    }
    for name, value in leaves.items():
        if isinstance(value, jax.core.Tracer):
            continue
        if not np.all(np.isfinite(np.asarray(value))):
            raise ValueError(f"scenario.{name} must be finite, got {np.asarray(value).tolist()}")
    rules = [
        ("reference.grasp_duration", scen.reference.grasp_duration, 0.0),
        ("inertia_scale", scen.inertia_scale, 0.0),
        ("disturbance.noise_hold", scen.disturbance.noise_hold, 0.0),
    ]
    for name, value, lower in rules:
        if not isinstance(value, jax.core.Tracer) and np.any(np.asarray(value) <= lower):
            raise ValueError(f"scenario.{name} must be > {lower}, got {np.asarray(value)}")
    hold = scen.disturbance.noise_hold
    if not isinstance(hold, jax.core.Tracer):
        # Whole periods compared as integers: `n = round(hold / dt)` periods must give the hold
        # to a relative 1e-6 (float32 storage of 0.1 s is off by 1.5e-8; 0.099 s by 1e-2).
        hold_s = np.asarray(hold, dtype=np.float64)
        periods = np.round(hold_s / dt)
        if np.any(periods < 1) or np.any(np.abs(hold_s - periods * dt) > 1e-6 * hold_s):
            raise ValueError(
                f"scenario.disturbance.noise_hold={np.asarray(hold)} s must be a whole multiple "
                f"(>= 1) of the control period dt={dt} s"
            )
    std = scen.disturbance.noise_std
    if not isinstance(std, jax.core.Tracer) and np.any(np.asarray(std) < 0):
        raise ValueError(f"scenario.disturbance.noise_std must be >= 0, got {np.asarray(std)}")
    return scen
