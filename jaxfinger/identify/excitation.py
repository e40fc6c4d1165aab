"""Torques to record for identification: a Schroeder-phased multisine about a holding torque.

    t, tau = jf.identify.excitation(plant, t_final=4.0)            # (N,), (N, m) N m
    q, theta = jf.identify.angles(plant, state0, tau, dt, substeps)  # what it will do (open loop)

`multisine` is `a sum_k cos(2 pi f_k t + phi_k)` with `K` log-spaced frequencies in `[f_min,
f_max]` Hz and Schroeder's phases `phi_k = -pi k (k - 1) / K` (low crest factor: M. R. Schroeder,
IEEE Trans. Inf. Theory 16, 1970), scaled to a peak of exactly `a`. Each joint gets its own
frequency grid (shifted by a fraction of a step) so the joints' responses are not collinear.
`excitation` adds the torque that holds the finger at the middle of its range (gravity and
return spring, `passive_link_torque` at rest), keeps the peak within `amplitude` of the torque
limit, and halves the amplitude until the open-loop response stays inside the joint range.
What it can identify: every parameter that changes the angles in the band excited; the motor
and tendon parameters need the band to reach the tendon resonance (tens of Hz), and without a
`theta` measurement the motor damping and tendon damping are only weakly separable.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..dynamics import models, plants, stability
from . import response

__all__ = ["excitation", "multisine"]


def multisine(t, f_min: float, f_max: float, n_freq: int, peak: float, shift: float = 0.0):
    """A Schroeder-phased multisine of peak `peak` at times `t` (s); `shift` in [0, 1) moves the
    log-spaced grid by that fraction of one step (distinct grids for distinct joints)."""
    if not 0 < f_min < f_max:
        raise ValueError(f"need 0 < f_min < f_max, got f_min={f_min}, f_max={f_max}")
    if n_freq < 1:
        raise ValueError(f"n_freq must be >= 1, got {n_freq}")
    step = np.log(f_max / f_min) / max(n_freq - 1, 1)
    k = np.arange(n_freq)
    freqs = f_min * np.exp(step * (k + shift))
    freqs = freqs[freqs <= f_max * (1 + 1e-12)] if n_freq > 1 else freqs
    phases = -np.pi * k[: freqs.size] * (k[: freqs.size] - 1) / freqs.size
    s = np.sum(np.cos(2 * np.pi * freqs[None, :] * np.asarray(t)[:, None] + phases), axis=1)
    return peak * s / np.max(np.abs(s))


def excitation(
    plant,
    t_final: float = 4.0,
    dt: float = 1e-3,
    f_min: float = 0.5,
    f_max: float = 40.0,
    n_freq: int = 24,
    amplitude: float = 0.2,
    q_center=None,
):
    """A multisine torque about the holding torque, within the torque limit and joint range.

    Args:
      plant: a flexible-joint `Plant` (a preset name works).
      t_final: s, length of the record.
      dt: s, sample period.
      f_min, f_max: Hz, band of the multisine.
      n_freq: number of sines per joint.
      amplitude: peak of the multisine as a share of the torque limit.
      q_center: (n,) rad, angle held (default: the middle of the joint range).

    Returns:
      `(t (N,) s, tau (N, n) N m)`.
    """
    plant = models.as_plant(plant)
    if models.is_tendon(plant):
        raise ValueError("excitation builds joint torques for a flexible-joint Plant")
    n = plants.n_joints(plant)
    q_min, q_max = np.asarray(plant.q_min), np.asarray(plant.q_max)
    center = 0.5 * (q_min + q_max) if q_center is None else np.broadcast_to(q_center, (n,))
    hold = np.asarray(plants.passive_link_torque(plant, jnp.asarray(center), jnp.zeros(n)))
    t = np.arange(round(t_final / dt)) * dt
    limit = np.asarray(plant.torque_limit)
    peak = np.minimum(amplitude * limit, np.maximum(limit - np.abs(hold), 0.0))
    shape = np.stack([multisine(t, f_min, f_max, n_freq, 1.0, j / n) for j in range(n)], 1)
    rigid = plants.is_rigid(plant)
    sub = stability.recommended_substeps(plant, dt, "rk4", rigid)
    state0 = response.initial_state(plant, jnp.asarray(center), jnp.zeros(n), rigid)
    for _ in range(12):
        tau = hold + peak * shape
        q, _ = response.angles(plant, state0, jnp.asarray(tau), dt, sub, "rk4", rigid)
        q = np.asarray(q)
        if np.all(np.isfinite(q)) and np.all((q >= q_min) & (q <= q_max)):
            return t, tau
        peak = peak / 2
    raise ValueError("excitation: no amplitude keeps the open-loop response in the joint range")
