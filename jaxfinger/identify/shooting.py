"""Multiple shooting: each recording cut into segments with free initial states, joined by
weighted continuity residuals.

With `jf.identify.Solver(segment_length=L)` a recording of `N` samples becomes `S = max(1,
N // L)` segments starting at samples `0, L, 2L, ...` (the last one takes the rest, `L..2L-1`
samples). Each segment is simulated from its own initial state `x_s` (free, started from the
data at its first samples), all segments of a recording at once (`jax.vmap`: short scans side
by side instead of one long one). The unknowns and residuals:

    z = [ phys | x_1 .. x_S of recording 1 | x_1 .. of recording 2 | ... ]
    r = [ data residuals (laid out as single shooting's) | w * c * (x_end(s) - x_{s+1}) ]

`x_end(s)` is segment `s`'s simulated state at the next one's first sample, `c` is 1 for angles
and the sample period `dt` for velocities (every gap in rad), `w` is `Solver.continuity_weight`.

Why weighted residuals rather than equality constraints: the fit stays one least-squares
problem, so Levenberg–Marquardt, the boxes, the vmapped multi-start and the Gauss–Newton
covariance work unchanged, and early iterations may leave gaps open (the point of multiple
shooting: an unstable or drifting record no longer has to be followed from one initial state).
A gap costs as much as `w` noise-free data residuals of its size, so at the solution the gaps
are `~ noise / w` (reported as `ident.continuity_gap`) and the fit is single shooting's to that
accuracy; the covariance of the physical parameters and of each recording's first state is read
from the full covariance (the other segments' states are nuisance parameters, marginalised).

The Jacobian is per segment (`jax.jacfwd` with one tangent per physical parameter and per
entry of that segment's state, vmapped over the segments) and assembled block-sparse into the
dense `(M, P)` matrix the solver takes.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import parameters, response, uncertainty

__all__ = ["Plan", "compiled", "keep_indices", "plan", "reduce", "segment_data", "start_states"]


class Plan(NamedTuple):
    """Where one recording's segments sit (static, hashable)."""

    n_samples: int
    length: int  # L, samples between segment starts
    n_segments: int  # S
    padded: int  # samples simulated per segment (the last segment's length)

    @property
    def starts(self) -> np.ndarray:
        return np.arange(self.n_segments) * self.length

    def valid(self) -> np.ndarray:
        """(S * padded,) indices of the rows that are real samples, in time order."""
        counts = np.full(self.n_segments, self.length)
        counts[-1] = self.n_samples - self.length * (self.n_segments - 1)
        mask = np.arange(self.padded)[None, :] < counts[:, None]
        return np.flatnonzero(mask.ravel())


def plan(n_samples: int, length: int) -> Plan:
    """The segments of a recording of `n_samples` samples, `length` samples apart."""
    n_seg = max(1, n_samples // length)
    return Plan(n_samples, length, n_seg, n_samples - length * (n_seg - 1))


def segment_data(pl: Plan, arr):
    """`(S, padded, k)` windows of an `(N, k)` array (past the end: its last row, unused)."""
    if arr is None:
        return None
    idx = np.minimum(pl.starts[:, None] + np.arange(pl.padded)[None, :], pl.n_samples - 1)
    return jnp.asarray(np.asarray(arr)[idx])


def start_states(start_state, rec, pl: Plan) -> np.ndarray:
    """(S * state,) the segments' initial states from the data at their first samples
    (`start_state(recording piece)`, as single shooting's start)."""
    return np.concatenate(
        [start_state(rec.segment(int(s), int(s) + max(3, pl.length))) for s in pl.starts]
    )


def _state_vector(st, rigid: bool):
    if rigid:
        return jnp.concatenate([st.q, st.qd], axis=-1)
    return jnp.concatenate([st.q, st.qd, st.theta, st.thetad], axis=-1)


def _gap_scale(lay: parameters.Layout, dt: float) -> np.ndarray:
    n, m = lay.n_joints, lay.n_motors
    if lay.rigid:
        return np.concatenate([np.ones(n), np.full(n, dt)])
    return np.concatenate([np.ones(n), np.full(n, dt), np.ones(m), np.full(m, dt)])


def _unpack(lay: parameters.Layout, x):
    n, m = lay.n_joints, lay.n_motors
    if lay.rigid:
        return x[:n], x[n:], x[:n], x[n:]
    return x[:n], x[n : 2 * n], x[2 * n : 2 * n + m], x[2 * n + m :]


@functools.lru_cache(maxsize=16)
def compiled(lay: parameters.Layout, metas: tuple, plans: tuple, integrator: str):
    """Jitted `res(z, plant, data, w) -> r` and `jac(z, plant, data, w) -> (J, r)`.

    `lay` counts one state per segment (`n_recordings` = all segments); `data` per recording:
    `(tau, q, theta)` as `segment_data` windows (theta None when not recorded).
    """
    p, ss = lay.n_physical, lay.state_size

    def segment(zp, x0, plant, tau, q, theta, meta, pl):
        dt, sub, has_theta = meta
        phys, offset = parameters.apply(plant, lay, zp)
        u = tau if offset is None else tau + offset
        st0 = response.state_type(plant)(*_unpack(lay, x0))
        end, states = response.run(phys, st0, u, dt, sub, integrator, lay.rigid)
        if pl.padded > pl.length:  # the next segment starts inside this window
            end = jax.tree.map(lambda a: a[pl.length], states)
        out = [states.q - q, _state_vector(end, lay.rigid)]
        if has_theta:
            out.append(states.theta - theta)
        return tuple(out)

    def pieces(z, plant, data, with_jac: bool):
        zp, col, parts = z[:p], p, []
        for meta, pl, (tau, q, theta) in zip(metas, plans, data, strict=True):
            xs = z[col : col + pl.n_segments * ss].reshape(pl.n_segments, ss)

            def f(zp_, x0, tau_, q_, th_, meta=meta, pl=pl):
                return segment(zp_, x0, plant, tau_, q_, th_, meta, pl)

            if with_jac:
                g = jax.jacfwd(lambda a, b, *d, f=f: (f(a, b, *d),) * 2, (0, 1), has_aux=True)
                jacs, vals = jax.vmap(g, (None, 0, 0, 0, 0))(zp, xs, tau, q, theta)
            else:
                jacs, vals = None, jax.vmap(f, (None, 0, 0, 0, 0))(zp, xs, tau, q, theta)
            parts.append((meta, pl, col, xs, vals, jacs))
            col += pl.n_segments * ss
        return parts, col

    def residual_rows(parts, w):
        data_rows, gaps = [], []
        for meta, pl, _, xs, vals, _ in parts:
            keep = pl.valid()
            for sig in [0] + ([2] if meta[2] else []):
                v = vals[sig]
                data_rows.append(v.reshape(-1, v.shape[-1])[keep].ravel())
            scale = w * jnp.asarray(_gap_scale(lay, meta[0]))
            gaps.append((scale * (vals[1][:-1] - xs[1:])).ravel())
        return jnp.concatenate(data_rows + gaps)

    def residual(z, plant, data, w):
        parts, _ = pieces(z, plant, data, False)
        return residual_rows(parts, w)

    def with_jacobian(z, plant, data, w):
        parts, n_cols = pieces(z, plant, data, True)
        r = residual_rows(parts, w)
        data_rows, gaps = [], []
        for meta, pl, col, _, _, jacs in parts:
            keep, n_seg = pl.valid(), pl.n_segments
            eye = jnp.eye(n_seg)

            def place(jp, jx, col=col, n_seg=n_seg, eye=eye):
                # jp (S, R, k, p), jx (S, R, k, ss) -> (S, R, k, n_cols), block s at col + s ss
                block = jnp.einsum("srkx,st->srktx", jx, eye).reshape(*jx.shape[:3], -1)
                before = jnp.zeros((*jx.shape[:3], col - p))
                after = jnp.zeros((*jx.shape[:3], n_cols - col - n_seg * ss))
                return jnp.concatenate([jp, before, block, after], axis=-1)

            for sig in [0] + ([2] if meta[2] else []):
                jp, jx = jacs[sig]
                full = place(jp, jx)
                data_rows.append(full.reshape(-1, full.shape[-2], n_cols)[keep].reshape(-1, n_cols))
            jp, jx = jacs[1]  # (S, ss, p), (S, ss, ss)
            full = place(jp[:, None], jx[:, None])[:, 0]  # (S, ss, n_cols)
            nxt = jnp.einsum("st,xy->sxty", jnp.eye(n_seg, k=1), jnp.eye(ss))
            nxt = nxt.reshape(n_seg, ss, n_seg * ss)
            pad = (col, n_cols - col - n_seg * ss)
            full = full - jnp.pad(nxt, ((0, 0), (0, 0), pad))
            scale = w * jnp.asarray(_gap_scale(lay, meta[0]))
            gaps.append((scale[None, :, None] * full[:-1]).reshape(-1, n_cols))
        return jnp.concatenate(data_rows + gaps, axis=0), r

    return jax.jit(residual), jax.jit(with_jacobian)


def keep_indices(lay: parameters.Layout, plans: tuple) -> np.ndarray:
    """Indices in the multiple-shooting `z` of the physical entries and of each recording's
    first state (single shooting's unknowns)."""
    ss, out, col = lay.state_size, [np.arange(lay.n_physical)], lay.n_physical
    for pl in plans:
        out.append(col + np.arange(ss))
        col += pl.n_segments * ss
    return np.concatenate(out)


def reduce(cov: uncertainty.Covariance, keep: np.ndarray) -> uncertainty.Covariance:
    """The covariance of the entries `keep` (the others marginalised: their rows dropped)."""
    where = {int(k): i for i, k in enumerate(keep)}
    bad = tuple(where[i] for i in cov.unidentifiable if i in where)
    sub = cov.cov[np.ix_(keep, keep)]
    return uncertainty.Covariance(sub, cov.std[keep], cov.sigma2, cov.condition, cov.rank, bad)


def gaps(r: np.ndarray, n_data: int, w: float) -> float:
    """The largest continuity gap (rad, velocities times dt) of a residual vector."""
    tail = np.asarray(r)[n_data:]
    return float(np.max(np.abs(tail)) / w) if tail.size else 0.0
