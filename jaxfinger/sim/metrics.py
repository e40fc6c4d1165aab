"""Performance metrics of a `Trajectory` (pure JAX; differentiable where it makes sense).

Every windowed metric takes `t_start` and `t_end` (s, inclusive; `None` = end of the run) and
uses the samples at the control instants `t_k` (rectangle rule, weight `dt`). Errors are
`e = q_r - q` in rad, pooled over time and joints. Names and definitions follow
python-control's `step_info` where one exists (2 % settling band, overshoot in percent).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from .trajectory import Trajectory


def check_window(t_start, t_end) -> None:
    """Raise ValueError for an empty or non-finite window `[t_start, t_end]` (s)."""
    if isinstance(t_start, jax.core.Tracer) or isinstance(t_end, jax.core.Tracer):
        return
    if not math.isfinite(float(t_start)):
        raise ValueError(f"window start t_start must be finite, got {t_start!r}")
    if t_end is not None and not float(t_end) > float(t_start):
        raise ValueError(f"window end t_end={t_end!r} must be > t_start={t_start!r} (empty window)")


def window_mask(t, t_start=0.0, t_end=None):
    """Boolean mask of the instants `t` in the window `[t_start, t_end]` (s, inclusive).

    `t_end=None` is the end of the run; the 1e-12 s slack keeps the end points of a window that
    falls on the grid `k dt` inside it despite rounding.
    """
    check_window(t_start, t_end)
    mask = t >= t_start - 1e-12
    if t_end is not None:
        mask = mask & (t <= t_end + 1e-12)
    return mask


def _mask(traj: Trajectory, t_start, t_end):
    return window_mask(traj.t, t_start, t_end)[:, None]


def _mean(x, mask):
    w = jnp.broadcast_to(mask, x.shape)
    return jnp.sum(jnp.where(w, x, 0.0)) / jnp.sum(w)


def _integral(x, traj: Trajectory, mask):
    return jnp.sum(jnp.where(jnp.broadcast_to(mask, x.shape), x, 0.0)) * traj.dt


def mse(traj: Trajectory, t_start=0.0, t_end=None):
    """Mean squared tracking error, rad^2: `mean(e^2)` over the window and joints."""
    return _mean(traj.e**2, _mask(traj, t_start, t_end))


def mae(traj: Trajectory, t_start=0.0, t_end=None):
    """Mean absolute tracking error, rad: `mean(|e|)`."""
    return _mean(jnp.abs(traj.e), _mask(traj, t_start, t_end))


def iae(traj: Trajectory, t_start=0.0, t_end=None):
    """Integral of absolute error, rad s: `integral |e| dt` (summed over joints)."""
    return _integral(jnp.abs(traj.e), traj, _mask(traj, t_start, t_end))


def ise(traj: Trajectory, t_start=0.0, t_end=None):
    """Integral of squared error, rad^2 s."""
    return _integral(traj.e**2, traj, _mask(traj, t_start, t_end))


def itae(traj: Trajectory, t_start=0.0, t_end=None):
    """Integral of time-weighted absolute error, rad s^2: `integral t |e| dt`."""
    return _integral(traj.t[:, None] * jnp.abs(traj.e), traj, _mask(traj, t_start, t_end))


def control_effort(traj: Trajectory, t_start=0.0, t_end=None):
    """Integral of squared torque, N^2 m^2 s: `integral |tau|^2 dt`."""
    return _integral(traj.tau**2, traj, _mask(traj, t_start, t_end))


def chattering_index(traj: Trajectory, t_start=0.0, t_end=None):
    """Total variation of the torque, N m: `sum_k |tau_{k+1} - tau_k|` (summed over joints).

    A smooth torque over the window has a total variation close to that of its envelope; a
    chattering one adds about twice its switching amplitude per period.
    """
    mask = _mask(traj, t_start, t_end)
    pair = mask[1:] & mask[:-1]
    diff = jnp.abs(jnp.diff(traj.tau, axis=0))
    return jnp.sum(jnp.where(jnp.broadcast_to(pair, diff.shape), diff, 0.0))


def observer_error(traj: Trajectory, t_start=0.0, t_end=None):
    """RMS observer error `sqrt(mean((d - d_hat)^2))`, N m."""
    return jnp.sqrt(_mean((traj.d - traj.d_hat) ** 2, _mask(traj, t_start, t_end)))


def paper_cost(traj: Trajectory, w1=0.999, w2=0.001, t_start=0.0, t_end=None):
    """The paper's eq. (38): `J = integral(w1 |e| + w2 |u|) dt` (sums over joints).

    Weights `w1 = 0.999`, `w2 = 0.001`: ASSUMPTION (docs/paper_corrections.md sec. 2, Liu-style
    tuning).
    """
    mask = _mask(traj, t_start, t_end)
    return w1 * _integral(jnp.abs(traj.e), traj, mask) + w2 * _integral(
        jnp.abs(traj.tau), traj, mask
    )


def settling_time(traj: Trajectory, band=0.02, scale=None):
    """Time after which `|e|` stays within `band * scale` for good, s (per joint, (n,)).

    For tracking, `scale` defaults to the peak `|q_r|` of each joint (the reference amplitude;
    a 2 % band as python-control's `SettlingTime`); pass `scale=1.0` for an absolute band in
    rad. Returns the first control instant after the last sample outside the band (0 if it
    never leaves, `inf` if it is outside at the end).
    """
    scale = jnp.max(jnp.abs(traj.q_ref), axis=0) if scale is None else jnp.asarray(scale)
    outside = jnp.abs(traj.e) > band * scale  # (N, n)
    idx = jnp.arange(traj.t.shape[0])[:, None]
    last = jnp.max(jnp.where(outside, idx, -1), axis=0)  # (n,)
    n_steps = traj.t.shape[0]
    t_next = traj.t[0] + (last + 1) * traj.dt
    return jnp.where(last < 0, 0.0, jnp.where(last >= n_steps - 1, jnp.inf, t_next))


def overshoot(traj: Trajectory):
    """Percent overshoot of a step response, per joint, (n,).

    `100 * max(sign * (q - q_final)) / |q_final - q_0|` with `q_final` the final reference and
    `sign` the direction of the step (python-control's `Overshoot`); 0 when it never overshoots.
    """
    q_final = traj.q_ref[-1]
    span = q_final - traj.q[0]
    direction = jnp.sign(span)
    peak = jnp.max(direction * (traj.q - q_final), axis=0)
    return 100.0 * jnp.maximum(peak, 0.0) / jnp.maximum(jnp.abs(span), 1e-12)


def peak_torque(traj: Trajectory, t_start=0.0, t_end=None):
    """Peak `|tau|`, N m, per joint, (n,)."""
    mask = _mask(traj, t_start, t_end)
    return jnp.max(jnp.where(mask, jnp.abs(traj.tau), 0.0), axis=0)


def summary(traj: Trajectory, t_start=0.0, t_end=None) -> dict[str, float]:
    """The main metrics as plain floats (for tables and the CLI)."""
    return {
        "mse": float(mse(traj, t_start, t_end)),
        "mae": float(mae(traj, t_start, t_end)),
        "iae": float(iae(traj, t_start, t_end)),
        "itae": float(itae(traj, t_start, t_end)),
        "settling_time": float(jnp.max(settling_time(traj))),
        "control_effort": float(control_effort(traj, t_start, t_end)),
        "chattering_index": float(chattering_index(traj, t_start, t_end)),
        "peak_torque": float(jnp.max(peak_torque(traj, t_start, t_end))),
        "observer_rms_error": float(observer_error(traj, t_start, t_end)),
        "paper_cost": float(paper_cost(traj, t_start=t_start, t_end=t_end)),
        "diverged": bool(traj.diverged),
    }
