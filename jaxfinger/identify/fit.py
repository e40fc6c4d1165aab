"""`identify`: fit a plant's parameters to recordings by output error, with uncertainty.

    ident = jf.identify(plant3, recordings, free=("tendon_stiffness", "tendon_damping"))
    ident.plant; ident.std; ident.correlation; ident.save("ident/")

Output error: the residual is the simulated open-loop response (`identify.response`, the plant's
own integrator and substeps, one `lax.scan` per recording) minus the measured `q` (and `theta`
when recorded), over every sample of every recording, stacked. The unknowns `z`
(`identify.parameters`) are the free fields, log-parametrised when positive, per joint unless
`shared`, and each recording's initial state (started from its first samples). The minimiser is
Levenberg–Marquardt (`identify.lm`) on the exact Jacobian `jax.jacfwd` (forward mode: one pass
with `p` tangents, for `p` = tens of unknowns and thousands of residuals); residual and Jacobian
are compiled once per set of shapes and reused by later calls. Uncertainty: `identify.uncertainty`.
Options of `Solver`: multiple shooting (`identify.shooting`) and several starts in one vmapped
program (`identify.multistart`); with both off the fit is the single-shooting one above.
"""

from __future__ import annotations

import functools
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import _legacy
from ..dynamics import models, stability, tendons
from . import lm, multistart, parameters, response, shooting, uncertainty
from .recording import Recording
from .result import Identification
from .solver import Solver

__all__ = ["identify"]


def _motors(plant) -> int:
    return tendons.n_tendons(plant) if models.is_tendon(plant) else models.n_joints(plant)


def _substeps(plant, dt: float, integrator: str, rigid: bool) -> int:
    if models.is_tendon(plant):
        return tendons.recommended_substeps(plant, dt, integrator)
    return stability.recommended_substeps(plant, dt, integrator, rigid)


@functools.lru_cache(maxsize=32)
def _compiled(lay: parameters.Layout, metas: tuple, integrator: str):
    """Jitted `res(z, plant, data) -> r` and `jac(z, plant, data) -> (J, r)` for these shapes."""

    def residual(z, plant, data):
        p, offset = parameters.apply(plant, lay, z)
        state = response.state_type(plant)
        out = []
        for (dt, sub, has_theta), (tau, q, theta), x0 in zip(
            metas, data, parameters.initial_states(lay, z), strict=True
        ):
            u = tau if offset is None else tau + offset
            qs, ths = response.angles(p, state(*x0), u, dt, sub, integrator, lay.rigid)
            out.append((qs - q).ravel())
            if has_theta:
                out.append((ths - theta).ravel())
        return jnp.concatenate(out)

    def with_jacobian(z, plant, data):
        return jax.jacfwd(lambda z_: (residual(z_, plant, data),) * 2, has_aux=True)(z)

    return jax.jit(residual), jax.jit(with_jacobian)


def _start_state(plant, rec: Recording, rigid: bool) -> np.ndarray:
    """The initial state's start from the first samples: `q[0]`, a one-sided difference for
    `q'(0)` (or the recorded `qd[0]`), `theta[0]` when recorded, else the tendon at rest."""
    dt = rec.dt

    def slope(y):
        return (-3 * y[0] + 4 * y[1] - y[2]) / (2 * dt)

    q0 = rec.q[0]
    qd0 = rec.qd[0] if rec.qd is not None else slope(rec.q)
    if rigid:
        return np.concatenate([q0, qd0])
    rest = response.initial_state(plant, jnp.asarray(q0), jnp.asarray(qd0))
    theta0 = rec.theta[0] if rec.theta is not None else np.asarray(rest.theta)
    thetad0 = slope(rec.theta) if rec.theta is not None else np.asarray(rest.thetad)
    return np.concatenate([q0, qd0, theta0, thetad0])


def _check_recordings(plant, recordings, m: int) -> list[Recording]:
    if isinstance(recordings, Recording):
        recordings = [recordings]
    recordings = list(recordings)
    if not recordings:
        raise ValueError("identify needs at least one recording")
    n = models.n_joints(plant)
    for rec in recordings:
        if not isinstance(rec, Recording):
            raise TypeError(f"recordings must be Recording objects, got {type(rec).__name__}")
        if rec.n_joints != n:
            raise ValueError(f"{rec.name}: q has {rec.n_joints} joints, the plant has {n}")
        if rec.n_motors != m:
            raise ValueError(
                f"{rec.name}: tau has {rec.n_motors} columns, the plant has {m} motors"
            )
    return recordings


#: The previous version's keywords of `Solver` (deprecated): `{old keyword: field}`.
_SOLVER = {"options": "lm", "progress": "progress", "jacobian": "jacobian"}


def _solver(solver, legacy: dict) -> Solver:
    """The solver (built from the deprecated keywords where given), checked."""
    solver = _legacy.group("jf.identify", legacy, "solver", solver, Solver,
                           "jf.identify.Solver", _SOLVER)  # fmt: skip
    _legacy.refuse_rest("jf.identify", legacy)
    if not isinstance(solver, Solver | None):
        raise TypeError(f"solver must be a jf.identify.Solver, got {type(solver).__name__}")
    return solver or Solver()


def identify(
    plant,
    recordings,
    free=("tendon_stiffness", "tendon_damping"),
    *,
    shared=(),
    start=None,
    bounds=None,
    substeps: int | None = None,
    integrator: str = "rk4",
    validation=(),
    name: str | None = None,
    solver: Solver | None = None,
    **legacy,
) -> Identification:
    """Fit the free fields of `plant` to recordings by output error (Levenberg–Marquardt).

    Args:
      plant: the model to fit (a `Plant` or `TendonPlant`, or a preset name); its other fields
        stay fixed. Its values of the free fields are the start unless `start` says otherwise.
      recordings: a `Recording` or a sequence of them (several experiments fitted together).
      free: plant fields to fit (`models.field_names(plant)`), and/or `"torque_offset"` (a
        constant motor-torque offset, N m). Per joint (per motor) unless named in `shared`.
      shared: free fields fitted as one value for every joint.
      start: `{field: value or (n,) values}` start values in the field's units.
      bounds: `{field: (low, high)}` boxes in the field's units (the fit stays inside).
      substeps: plant substeps per sample; None: the start plant's recommended count.
      integrator: `"rk4"` or `"euler"`.
      validation: held-out recordings: after the fit, only their initial states are fitted
        (the identified plant fixed), and their residual RMS is reported.
      name: the plant's name for the files (default: the preset name, or the type's name).
      solver: `jf.identify.Solver(jacobian, lm, progress)`: the Jacobian ("autodiff" or
        "finite_differences"), the LM rules (`jf.identify.Options`) and a progress callback
        (default `Solver()`).
      **legacy: the previous version's keywords `options`, `progress`, `jacobian`, deprecated:
        they become a `Solver` with a `DeprecationWarning`.

    Returns:
      An `Identification` (`.plant`, `.values`, `.std`, `.ci95`, `.correlation`, `.rms`, ...).

    Raises:
      ValueError: one line: an unknown field, a recording of the wrong size, a bad start.
      TypeError: an unknown keyword.
    """
    solver = _solver(solver, legacy)
    jacobian, options, progress = solver.jacobian, solver.lm, solver.progress
    if isinstance(plant, str):
        name = name or plant
    plant = models.as_plant(plant)
    name = name or type(plant).__name__
    models.check(plant)
    rigid = models.is_rigid(plant)
    m = _motors(plant)
    recordings = _check_recordings(plant, recordings, m)
    lay = parameters.layout(plant, tuple(free), tuple(shared), m, len(recordings), rigid)
    start = dict(start or {})
    unknown = [k for k in start if k not in tuple(free)]
    if unknown:
        raise ValueError(f"start names parameters that are not free: {unknown}")
    z_phys = parameters.start_values(plant, lay, start)
    start_plant, _ = parameters.apply(plant, lay, jnp.asarray(z_phys))
    if substeps is None:
        substeps = max(_substeps(start_plant, r.dt, integrator, rigid) for r in recordings)
    metas = tuple((r.dt, int(substeps), r.theta is not None) for r in recordings)
    z0 = np.concatenate([z_phys] + [_start_state(start_plant, r, rigid) for r in recordings])
    lower, upper = parameters.z_bounds(lay, dict(bounds or {}))
    plant_data = jax.tree_util.tree_map(jnp.asarray, plant)
    problem = _problem(solver, lay, metas, recordings, start_plant, z0, lower, upper, integrator)
    res_fn, jac_fn, data, zs0, lo, hi, extra, _ = problem

    def res(z):
        return res_fn(jnp.asarray(z), plant_data, data, *extra)

    def jac(z):
        if jacobian == "autodiff":
            return jac_fn(jnp.asarray(z), plant_data, data, *extra)
        return _forward_differences(res, z)

    t0 = time.perf_counter()
    starts, zs_start = (), zs0
    if solver.starts is not None and not (isinstance(solver.starts, int) and solver.starts == 1):
        zs_start, starts = _multistart(solver, lay, plant, start, zs0, lo, hi, jac_fn,
                                       options, plant_data, data, extra)  # fmt: skip
    sol = lm.solve(jac, res, zs_start, lo, hi, options, progress)
    wall = time.perf_counter() - t0
    cov = uncertainty.covariance(sol.jacobian, sol.residual)
    gap = None
    if solver.segment_length is not None:
        keep = shooting.keep_indices(lay, problem.plans)
        n_data = sum(r.q.size + (0 if r.theta is None else r.theta.size) for r in recordings)
        gap = shooting.gaps(sol.residual, n_data, solver.continuity_weight)
        cov = shooting.reduce(cov, keep)
        sol = sol._replace(z=sol.z[keep], residual=sol.residual[:n_data])
    uncertainty.warn_unidentifiable(lay.labels(), cov.unidentifiable, cov.condition)
    fitted, _ = parameters.apply(plant, lay, jnp.asarray(sol.z))
    ident = Identification.build(
        name, plant, fitted, lay, z0, sol, cov, recordings, metas, wall, integrator
    )
    if starts or gap is not None:
        ident = ident.with_solver_report(starts, gap)
    if validation:
        ident = ident.with_validation(_validate(fitted, validation, m, rigid, metas, integrator))
    return ident


class _Problem(NamedTuple):
    """The least-squares problem: compiled `res_fn(z, plant, data, *extra)` and `jac_fn`, their
    data, the start and boxes on their `z`, and the segment plans (multiple shooting only)."""

    res_fn: object
    jac_fn: object
    data: tuple
    z0: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    extra: tuple
    plans: tuple = ()


def _problem(solver, lay, metas, recordings, start_plant, z0, lower, upper, integrator):
    """The compiled residual and Jacobian, their data and the start and boxes on their `z`:
    single shooting's (`_compiled`), or multiple shooting's (`shooting.compiled`)."""
    if solver.segment_length is None:
        data = tuple(
            (jnp.asarray(r.tau), jnp.asarray(r.q),
             None if r.theta is None else jnp.asarray(r.theta))
            for r in recordings
        )  # fmt: skip
        res_fn, jac_fn = _compiled(lay, metas, integrator)
        return _Problem(res_fn, jac_fn, data, z0, lower, upper, ())
    plans = tuple(shooting.plan(r.q.shape[0], solver.segment_length) for r in recordings)
    seg_lay = lay._replace(n_recordings=sum(pl.n_segments for pl in plans))
    data = tuple(
        tuple(shooting.segment_data(pl, a) for a in (r.tau, r.q, r.theta))
        for pl, r in zip(plans, recordings, strict=True)
    )
    p = lay.n_physical

    def start_state(piece):
        return _start_state(start_plant, piece, lay.rigid)

    pieces = [shooting.start_states(start_state, r, pl) for r, pl in
              zip(recordings, plans, strict=True)]  # fmt: skip
    zs = np.concatenate([z0[:p], *pieces])
    # Each recording's first segment starts from single shooting's start.
    col = p
    for i, pl in enumerate(plans):
        zs[col : col + lay.state_size] = z0[p + i * lay.state_size : p + (i + 1) * lay.state_size]
        col += pl.n_segments * lay.state_size
    n_states = zs.size - p
    lo = np.concatenate([lower[:p], np.full(n_states, -np.inf)])
    hi = np.concatenate([upper[:p], np.full(n_states, np.inf)])
    res_fn, jac_fn = shooting.compiled(seg_lay, metas, plans, integrator)
    w = (jnp.asarray(float(solver.continuity_weight)),)
    return _Problem(res_fn, jac_fn, data, zs, lo, hi, w, plans)


def _multistart(solver, lay, plant, start, zs0, lo, hi, jac_fn, options, plant_data, data, extra):
    """The best start after all LM runs in one vmapped program, and the summary of the runs."""
    p = lay.n_physical
    if isinstance(solver.starts, int):
        phys = multistart.draw(lay, zs0, lo, hi, solver.starts, solver.key, solver.spread)
    else:
        phys = np.stack([parameters.start_values(plant, lay, {**start, **d})
                         for d in solver.starts])  # fmt: skip
    Z0 = np.tile(zs0, (phys.shape[0], 1))
    Z0[:, :p] = phys
    z, cost, conv, its = multistart.run(jac_fn, Z0, lo, hi, options or lm.Options(),
                                        plant_data, data, extra)  # fmt: skip
    chosen = multistart.best(cost, conv)
    return z[chosen], multistart.summary(lay, Z0, z, cost, conv, its, chosen)


def _forward_differences(res, z):
    """`(J, r)` by forward differences: `p + 1` rollouts, step `sqrt(eps) max(1, |z_i|)`."""
    z = np.asarray(z, float)
    r = np.asarray(res(z))
    cols = []
    for i in range(z.size):
        h = np.sqrt(np.finfo(float).eps) * max(1.0, abs(z[i]))
        zp = z.copy()
        zp[i] += h
        cols.append((np.asarray(res(zp)) - r) / h)
    return np.stack(cols, axis=1), r


def _validate(fitted, validation, m: int, rigid: bool, metas: tuple, integrator: str) -> dict:
    """Residual RMS per signal on held-out recordings, their initial states fitted alone."""
    recs = _check_recordings(fitted, validation, m)
    lay = parameters.layout(fitted, (), (), m, len(recs), rigid)
    sub = metas[0][1]
    vmetas = tuple((r.dt, sub, r.theta is not None) for r in recs)
    data = tuple(
        (jnp.asarray(r.tau), jnp.asarray(r.q), None if r.theta is None else jnp.asarray(r.theta))
        for r in recs
    )
    res_fn, jac_fn = _compiled(lay, vmetas, integrator)
    z0 = np.concatenate([_start_state(fitted, r, rigid) for r in recs])
    inf = np.full(z0.shape, np.inf)
    sol = lm.solve(
        lambda z: jac_fn(jnp.asarray(z), fitted, data),
        lambda z: res_fn(jnp.asarray(z), fitted, data),
        z0, -inf, inf, lm.Options(max_iterations=30),
    )  # fmt: skip
    return uncertainty.rms_per_signal(sol.residual, recs)
