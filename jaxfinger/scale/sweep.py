"""`jf.sweep`: grids and samples over plant, scenario, gains and static configuration.

    res = jf.sweep(["plant.tendon_stiffness=log:1:1000:40", "gains.K=log:5:500:40"],
                   controllers=["ndo_nftsm", "ndo_pid"], config=jf.SimConfig(t_final=6.0),
                   metrics=("paper", "mse"), out="sweep_out")    # chunked, resumable
    res["mse"], res["diverged"], res.grid("mse", controller="ndo_pid")
    res.to_csv("table.csv")

Data axes (`plant.*`, `scenario.*`, `gains.*`) are one compiled, vmapped program per static
group; the static axes (`config.dt`, `config.substeps`, `config.integrator`, `config.model`) and
the controllers make the groups. Each distinct true plant is resolved once: with `substeps`
automatic every point runs at its own true plant's recommended count, as `jf.simulate` and
`jf.make_cost` would run that point (so a sweep point equals a single evaluation), and the points
of one count share a program (a map over tendon stiffness 1-1000 N m/rad compiles one program per
count, 1 to 14 at 1 ms); fix `config.substeps` to run the whole map as one program. With
`substeps` given, a point whose true plant it integrates unstably is reported (`status`
"unstable" and `stable_substeps`) and not run, and the rest goes on. Only the swept fields are
batched: the rest of the plant, scenario and gains is one value the chunk shares.

Evaluation is chunked (chunks of equal size, at most `chunk_size` rollouts, the last one padded
so no chunk retraces; one chunk is dispatched before the previous one is fetched) and spread
over every device (`shard_evaluate`; every process's devices after
`jax.distributed.initialize`). With `out`, each finished chunk is an atomic file
`out/chunks/chunk_NNNNNN.npz`; `resume=True` reloads them after a kill and computes only the
rest. `out/spec.json` holds a fingerprint of the sweep, so another sweep refuses to resume
there. A diverged rollout is a row like any other: `diverged` True, `t_diverged` its time, every
metric `inf`.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import os
import time
from collections.abc import Sequence

import jax
import numpy as np

from .. import _legacy
from ..controllers.base import gains_to_dict
from ..dynamics import models
from ..dynamics import plants as plants_mod
from ..dynamics.plants import Plant
from ..io import files, progress, provenance
from ..sim import scenarios as scenarios_mod
from ..sim.config import SimConfig
from ..sim.objective import Objective
from ..sim.scenarios import Scenario
from ..sim.summary import METRICS, metric_values, summary_terms
from . import distributed, sharding, sweep_checks, sweep_points, sweep_store
from .axes import as_axes, points
from .sample import Sample
from .sweep_run import SweepRun
from .table import SweepResult, build_columns

__all__ = ["Sample", "SweepResult", "SweepRun", "sweep"]

_TRACES: collections.Counter = collections.Counter()  # (controller name, config) -> traces


# --- evaluation --------------------------------------------------------------------------------


@functools.cache
def _evaluator(controller, config, window, metrics, weights, n_joints, paths):
    """The sharded, vmapped summary of one static group.

    `evaluate(columns, gains, plant, scenario) -> (values, diverged, t_diverged)`: `columns`
    holds one `(B,)` array per swept field (`paths`: `(group, field path)` pairs, `group` one of
    "gains", "plant", "scenario"), the only batched data; the base gains, plant and scenario
    are replicated, so a field nobody sweeps (the scenario's noise key, the plant's masses)
    stays one value for the whole chunk instead of `B` copies.
    """

    def batched(columns, gains, plant, scen):
        _TRACES[(controller.name, config)] += 1  # runs once per trace (tests: no retracing)

        def one(point):
            data = {"gains": gains, "plant": plant, "scenario": scen}
            # Not strict: with no data axis `point` is one dummy value and `paths` is empty.
            for (group, path), value in zip(paths, point, strict=False):
                data[group] = sweep_points.with_point(data[group], path, value)
            summary = summary_terms(
                data["plant"], controller, data["gains"], data["scenario"], config, window
            )
            values = metric_values(summary, metrics, n_joints, weights)
            return values, summary.terms.diverged, summary.t_diverged

        return jax.vmap(one)(columns)

    # All devices: after jax.distributed.initialize() the chunk is split over every process.
    mesh = sharding.particle_mesh(jax.devices())
    return sharding.shard_evaluate(batched, mesh=mesh)


def _run_plan(
    plan,
    loaded,
    dispatch,
    finish,
    save,
    values,
    diverged,
    t_div,
    metrics,
    n_points,
    bar,
    callback,
) -> None:
    """Fill the result columns chunk by chunk (loaded from its file, or computed and saved).

    One chunk ahead: chunk `k + 1` is dispatched (JAX runs it asynchronously) before chunk `k`'s
    result is fetched, saved and recorded, so the devices do not wait for the host in between.
    """

    def record(k, chunk) -> None:
        ci, _, rows, _ = plan[k]
        idx = ci * n_points + rows
        for m in metrics:
            values[m][idx] = chunk[f"metric_{m}"]
        diverged[idx], t_div[idx] = chunk["diverged"], chunk["t_diverged"]
        if bar is not None:
            first = values[metrics[0]]
            finite = first[np.isfinite(first)]
            best = float(finite.min()) if finite.size else float("nan")
            bar.update(k + 1, best, float(finite.mean()) if finite.size else float("nan"))
        if callback is not None:
            callback(k + 1, len(plan))

    pending = None  # (k, the dispatched, not yet fetched result of chunk k)
    for k, (ci, pi, rows, size) in enumerate(plan):
        chunk = loaded.get(k)
        started = None if chunk is not None else (k, dispatch(ci, pi, rows, size))
        if pending is not None:
            done = finish(pending[1], len(plan[pending[0]][2]))
            save(pending[0], done)
            record(pending[0], done)
        pending = started
        if chunk is not None:
            record(k, chunk)
    if pending is not None:
        done = finish(pending[1], len(plan[pending[0]][2]))
        save(pending[0], done)
        record(pending[0], done)


#: The previous version's keywords of `Sample` and `SweepRun` (deprecated): `{old: field}`.
_SAMPLE = {"n": "n", "seed": "seed"}
_RUN = {k: k for k in ("out", "resume", "chunk_size", "callback")} | {"show_progress": "progress"}


def _options(sample, run, legacy: dict) -> tuple[Sample, SweepRun]:
    """The option objects (built from the deprecated keywords where given), checked."""
    if isinstance(sample, str):
        sample = _legacy.group("jf.sweep", legacy, "sample", None, Sample, "jf.Sample", _SAMPLE,
                               base={"method": sample}) or Sample(sample)  # fmt: skip
    else:
        sample = _legacy.group("jf.sweep", legacy, "sample", sample, None, "jf.Sample", _SAMPLE)
    run = _legacy.group("jf.sweep", legacy, "run", run, SweepRun, "jf.SweepRun", _RUN)
    _legacy.refuse_rest("jf.sweep", legacy)
    if not isinstance(sample, Sample):
        raise TypeError(f"sample must be a jf.Sample or a method name, got {sample!r}")
    if not isinstance(run, SweepRun | None):
        raise TypeError(f"run must be a jf.SweepRun, got {type(run).__name__}")
    return sample, run or SweepRun()


def sweep(
    axes,
    controllers="ndo_nftsm",
    *,
    plant: Plant | None = None,
    scenario: Scenario | None = None,
    gains=None,
    config: SimConfig | None = None,
    metrics: Sequence[str] = ("paper",),
    weights=(0.999, 0.001),
    window=(0.0, None),
    sample: Sample | str = "grid",
    run: SweepRun | None = None,
    **legacy,
) -> SweepResult:
    """Evaluate `metrics` at every point of `axes` for every controller.

    Args:
      axes: spec strings (`"plant.tendon_stiffness=log:1:1000:40"`), `Axis` objects, or a
        mapping `{name: values or "lin:..."}` (see `jaxfinger.scale.axes`).
      controllers: names or `Controller`s; every point is run for each.
      plant, scenario: the base data (default `finger()`, `nominal()`); axes override fields.
      gains: base gains (one controller) or `{controller name: gains or dict}` (default: each
        controller's defaults).
      config: the base `SimConfig` (default `SimConfig(t_final=6.0)`); config axes override.
      metrics: names from `jaxfinger.sim.summary.METRICS`; `weights` of "paper"; `window` (s).
      sample: `jf.Sample(method, n, seed)`: the grid (default), or `n` "random" or "sobol"
        points; a method name alone is `jf.Sample(method)`.
      run: `jf.SweepRun(out, resume, chunk_size, progress, callback)`: the output folder
        (resumable chunk files, `sweep.csv`, `sweep.npz`), rollouts per compiled call, the
        progress line and a per-chunk callback (default `jf.SweepRun()`: nothing written).
      **legacy: the previous version's keywords (`n`, `seed`; `out`, `resume`, `chunk_size`,
        `show_progress`, `callback`), deprecated: each group becomes its object with a
        `DeprecationWarning`.

    Returns:
      A `SweepResult`.

    Raises:
      TypeError: an unknown keyword.
    """
    t_start = time.perf_counter()
    sample, run = _options(sample, run, legacy)
    sample, n, seed = sample.method, sample.n, sample.seed
    out, resume, chunk_size = run.out, run.resume, run.chunk_size
    show_progress, callback = run.progress, run.callback
    axes = as_axes(axes)
    ctrls = sweep_checks.controllers_of(controllers)
    sweep_checks.check_size(axes, sample, n, len(ctrls))  # before anything is allocated
    plant = plants_mod.finger() if plant is None else models.as_plant(plant)
    scenario = scenarios_mod.nominal() if scenario is None else scenario
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    if config is not None and not isinstance(config, SimConfig):
        raise TypeError(f"config must be a SimConfig, got {type(config).__name__}")
    if scenario.key is None:
        scenario = scenario._replace(key=jax.random.PRNGKey(0))
    config = SimConfig(t_final=6.0) if config is None else config
    metrics = (metrics,) if isinstance(metrics, str) else tuple(metrics or ())
    bad = [m for m in metrics if m not in METRICS]
    if bad or not metrics:
        raise ValueError(f"metrics must be names from {list(METRICS)}, got {list(metrics)}")
    objective = Objective("paper", weights, window)
    weights, window = objective.weights, objective.window
    if window[0] > config.t_final - config.dt + 1e-12:
        raise ValueError(f"window starts at {window[0]} s, after the {config.t_final:g} s horizon")
    models.check(plant)
    base_gains = sweep_checks.base_gains_of(gains, ctrls)
    sweep_checks.check_axes(axes, ctrls, plant, scenario, config)
    sweep_checks.check_base(axes, plant, scenario, config)  # base data against base config
    pts = points(axes, sample, n, seed)
    n_points = len(next(iter(pts.values()))) if pts else 1
    dtype = np.dtype(jax.numpy.result_type(plant.jbar))
    n_joints = models.n_joints(plant)

    programs, row_program, row_substeps, stable = sweep_points.static_groups(
        pts, axes, plant, scenario, config, n_points
    )
    # The plan: per (controller, program) the rows it runs, in chunks.
    plan = []
    for ci, _ in enumerate(ctrls):
        for pi, _ in enumerate(programs):
            rows = np.flatnonzero(row_program == pi)
            # Chunks of equal size (the fewest of at most `chunk_size` rows): padding the last
            # one to `chunk_size` would compute up to a chunk of repeated rows.
            size = -(-len(rows) // -(-len(rows) // chunk_size))
            plan += [(ci, pi, rows[i : i + size], size) for i in range(0, len(rows), size)]
    spec = {
        "axes": [dataclasses.asdict(a) for a in axes],
        "controllers": [c.name for c in ctrls],
        "gains": {k: gains_to_dict(v) for k, v in base_gains.items()},
        "plant": plant,
        "scenario": scenario,
        "config": config,
        "metrics": metrics,
        "weights": weights,
        "window": window,
        "sample": sample,
        "n": n,
        "seed": seed,
        "chunk_size": chunk_size,
        "dtype": str(dtype),
        "points": sweep_store.points_hash(pts),
    }
    fingerprint = sweep_store.fingerprint(spec)
    chunk_dir = None if out is None else sweep_store.prepare_out(out, fingerprint, spec, resume)

    n_rows = len(ctrls) * n_points
    values = {m: np.full(n_rows, np.nan) for m in metrics}
    diverged = np.zeros(n_rows, bool)
    t_div = np.full(n_rows, np.nan)
    if show_progress is None:
        show_progress = progress.on_terminal()
    bar = progress.Progress(len(plan), desc="sweep") if show_progress else None
    data_axes = {
        "plant": {
            models.field_path(plant, a.field): pts[a.name] for a in axes if a.group == "plant"
        }
    }
    scen_axes = {a.field: pts[a.name] for a in axes if a.group == "scenario"}
    gain_axes = {a.field: pts[a.name] for a in axes if a.group == "gains"}

    # The swept data fields, `{(group, field path): (n_points,) values}`, and the base data
    # every point shares.
    swept = {
        (group, tuple(field.split("."))): values
        for group, columns in (
            ("gains", gain_axes),
            ("plant", data_axes["plant"]),
            ("scenario", scen_axes),
        )  # fmt: skip
        for field, values in columns.items()
    }
    paths = tuple(swept)
    base_plant, base_scen = sweep_points.cast(plant, dtype), sweep_points.cast(scenario, dtype)

    def dispatch(ci, pi, rows, size):
        """Start chunk `(ci, pi, rows)` on the devices; its result, not yet on the host."""
        padded = np.concatenate([rows, np.repeat(rows[-1:], size - len(rows))])
        ctrl = ctrls[ci]
        # No data axis (only static ones): one dummy column gives the chunk its rows.
        columns = tuple(np.asarray(c[padded], dtype) for c in swept.values()) or (
            np.zeros(size, dtype),
        )
        evaluate = _evaluator(ctrl, programs[pi], window, metrics, weights, n_joints, paths)
        gains0 = sweep_points.cast(base_gains[ctrl.name], dtype)
        return evaluate(columns, gains0, base_plant, base_scen)

    def finish(out, m: int) -> dict:
        """The first `m` rows of a dispatched chunk's result, on the host."""
        vals, div, td = jax.tree.map(distributed.to_host, out)  # every process
        chunk = {f"metric_{name}": np.asarray(v[:m], float) for name, v in vals.items()}
        chunk.update(diverged=np.asarray(div[:m]), t_diverged=np.asarray(td[:m], float))
        return chunk

    def path_of(k):
        return None if chunk_dir is None else os.path.join(chunk_dir, f"chunk_{k:06d}.npz")

    def digest(k) -> str:  # the identity of chunk k's rows, stored in its file
        ci, pi, rows, _ = plan[k]
        return sweep_checks.rows_digest(ci, pi, rows, pts)

    def save(k, chunk) -> None:
        path = path_of(k)
        if path is not None:
            ids = dict(fingerprint=np.asarray(fingerprint), rows=np.asarray(digest(k)))
            files.atomic_savez(path, **chunk, **ids)

    def stored(k):
        path = path_of(k)
        if not (resume and path and os.path.exists(path)):
            return None
        return sweep_store.load_chunk(path, fingerprint, digest(k), len(plan[k][2]))

    loaded = {k: stored(k) for k in range(len(plan))} if resume else {}
    try:
        _run_plan(plan, loaded, dispatch, finish, save, values, diverged, t_div, metrics,
                  n_points, bar, callback)  # fmt: skip
    finally:
        if bar is not None:
            bar.close()

    columns = build_columns(
        axes,
        pts,
        ctrls,
        n_points,
        values,
        diverged,
        t_div,
        row_substeps,
        stable,
    )
    wall = time.perf_counter() - t_start
    record = provenance.collect(
        {**spec, "fingerprint": fingerprint, "programs": [p.as_dict() for p in programs]},
        seeds=[seed],
        wall_times={"sweep": wall},
    )
    result = SweepResult(
        columns,
        axes,
        metrics,
        tuple(c.name for c in ctrls),
        sample,
        record,
        len(programs) * len(ctrls),
        None if out is None else os.path.abspath(out),
    )
    if out is not None:
        result.to_csv(os.path.join(out, "sweep.csv"))
        result.save_npz(os.path.join(out, "sweep.npz"))
        sweep_store.finish_out(out)
    return result
