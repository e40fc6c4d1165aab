"""System identification: truth recovered, interval coverage, and wall time against FD Jacobians.

Synthetic experiments: the preset with known perturbed parameters (tendon stiffness x1.3,
tendon damping x0.7, link damping x1.2, motor damping x0.8) driven open loop by
`jf.identify.excitation` (multisine about the mid-range holding torque), 1 kHz, measurement
noise 1e-4 rad on `q` from `PRNGKey(seed)`; `jf.identify` starts from the nominal preset.

- `coverage`: over `--seeds` noise seeds, the share of 95 % intervals that hold the truth and
  the largest |error| / standard error (finger, `--coverage-t` s);
- `speed`: the free parameters of `--plant` (all four fields per joint: 12 for `finger3`) from
  `--t-final` s, with autodiff Jacobians (`jax.jacfwd`) and with forward-difference Jacobians
  (MuJoCo sysid's method), each timed after compilation (the second of two calls), with the
  iterations, the residual RMS and the largest |error| / standard error; with multiple
  shooting (`Solver(segment_length=--segment)`) the same way; where the time goes (one
  residual and one Jacobian evaluation of each, timed alone); and jaxfinger's own PSO
  (`jf.optim.pso.minimize`) on the same cost `0.5 |r|^2` over the same unknowns (the 12
  log-parameters in `log(start) +- log 2`, the initial state in a box around its start), with
  `--pso-particles` for `--pso-iterations`: its best cost after each iteration and the time it
  first reached the LM's cost (never, within its budget, is recorded as null).

    python benchmarks/identification.py [--plant finger3] [--t-final 4] [--seeds 50]
        [--coverage-t 0.5] [--out docs/benchmarks/identification.json] [--no-fd]
        [--segment 500] [--pso-particles 32] [--pso-iterations 40]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxfinger as jf  # noqa: E402
from jaxfinger.identify import fit, parameters, response, shooting  # noqa: E402
from jaxfinger.io import provenance  # noqa: E402

FACTORS = {
    "tendon_stiffness": 1.3,
    "tendon_damping": 0.7,
    "link_damping": 1.2,
    "motor_damping": 0.8,
}


def experiment(plant, t_final: float, free):
    """(true plant, t, tau, noise-free q) of one synthetic experiment."""
    true = plant._replace(**{k: getattr(plant, k) * FACTORS[k] for k in free})
    t, tau = jf.identify.excitation(true, t_final=t_final)
    sub = jf.stability.recommended_substeps(true, 1e-3, "rk4", False)
    center = 0.5 * (np.asarray(true.q_min) + np.asarray(true.q_max))
    st0 = response.initial_state(true, jnp.asarray(center), jnp.zeros_like(jnp.asarray(center)))
    q, _ = response.angles(true, st0, jnp.asarray(tau), 1e-3, sub)
    return true, t, tau, np.asarray(q)


def noisy(t, tau, q, seed: int):
    noise = 1e-4 * np.asarray(jax.random.normal(jax.random.PRNGKey(seed), q.shape))
    return jf.Recording(t, tau, q + noise)


def errors(ident, true, free) -> dict:
    z = {k: (ident.values[k] - np.asarray(getattr(true, k))) / ident.std[k] for k in free}
    rel = {k: ident.values[k] / np.asarray(getattr(true, k)) - 1 for k in free}
    return {
        "max_abs_z": float(max(np.max(np.abs(v)) for v in z.values())),
        "max_rel_error": float(max(np.max(np.abs(v)) for v in rel.values())),
        "z": {k: v.tolist() for k, v in z.items()},
        "identified": {k: ident.values[k].tolist() for k in free},
        "true": {k: np.asarray(getattr(true, k)).tolist() for k in free},
        "std": {k: ident.std[k].tolist() for k in free},
    }


def coverage(seeds: int, t_final: float) -> dict:
    plant = jf.plants.finger()
    free = ("tendon_stiffness", "tendon_damping", "link_damping")
    true, t, tau, q = experiment(plant, t_final, free)
    covered = total = 0
    worst = 0.0
    iterations = []
    for seed in range(seeds):
        ident = jf.identify(plant, [noisy(t, tau, q, seed)], free=free)
        iterations.append(ident.iterations)
        for k in free:
            lo, hi = ident.ci95[k]
            truth = np.asarray(getattr(true, k))
            covered += int(np.sum((lo <= truth) & (truth <= hi)))
            total += truth.size
        worst = max(worst, errors(ident, true, free)["max_abs_z"])
    return {
        "plant": "finger",
        "free": list(free),
        "t_final_s": t_final,
        "seeds": seeds,
        "coverage_95": covered / total,
        "max_abs_z": worst,
        "iterations_median": float(np.median(iterations)),
    }


def _timed(fn, *args, repeat: int = 3) -> float:
    """The least wall time of `repeat` calls of a compiled `fn` (after one warm-up call)."""
    jax.block_until_ready(fn(*args))
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def profile(plant, rec, free, substeps: int, segment: int) -> dict:
    """Seconds per residual and per Jacobian evaluation, single and multiple shooting."""
    lay = parameters.layout(plant, free, (), len(plant.q_min), 1, False)
    metas = ((rec.dt, substeps, False),)
    x0 = fit._start_state(plant, rec, False)
    z = np.concatenate([parameters.start_values(plant, lay, {}), x0])
    pd = jax.tree_util.tree_map(jnp.asarray, plant)
    data = ((jnp.asarray(rec.tau), jnp.asarray(rec.q), None),)
    res_fn, jac_fn = fit._compiled(lay, metas, "rk4")
    zj = jnp.asarray(z)
    out = {"single": {"residual_s": _timed(res_fn, zj, pd, data),
                      "jacobian_s": _timed(jac_fn, zj, pd, data),
                      "unknowns": int(z.size)}}  # fmt: skip
    pl = shooting.plan(rec.q.shape[0], segment)
    seg_lay = lay._replace(n_recordings=pl.n_segments)
    sdata = (tuple(shooting.segment_data(pl, a) for a in (rec.tau, rec.q, None)),)
    zs = np.concatenate([z[: lay.n_physical], shooting.start_states(
        lambda piece: fit._start_state(plant, piece, False), rec, pl)])  # fmt: skip
    res_ms, jac_ms = shooting.compiled(seg_lay, metas, (pl,), "rk4")
    w = jnp.asarray(1e3)
    out["multiple"] = {"residual_s": _timed(res_ms, jnp.asarray(zs), pd, sdata, w),
                       "jacobian_s": _timed(jac_ms, jnp.asarray(zs), pd, sdata, w),
                       "segments": pl.n_segments, "unknowns": int(zs.size)}  # fmt: skip
    for k in out.values():
        k["jacobian_over_residual"] = k["jacobian_s"] / k["residual_s"]
    return out


_PSO = {}


def _pso_cost(x, plant, data):
    """0.5 |r(z)|^2 of the single-shooting residual (the compiled one `identify` uses)."""
    r = _PSO["res"](x, plant, data)
    return jnp.where(jnp.all(jnp.isfinite(r)), 0.5 * jnp.sum(r**2), jnp.inf)


def pso(plant, rec, free, substeps: int, target: float, lm_wall: float, n_p: int, n_it: int):
    """jaxfinger's PSO on the LM's cost and unknowns: best cost per iteration, time to target."""
    n = len(plant.q_min)
    lay = parameters.layout(plant, free, (), n, 1, False)
    z_phys = parameters.start_values(plant, lay, {})
    x0 = fit._start_state(plant, rec, False)
    box = np.concatenate([np.full(n, 0.01), np.full(n, 1.0), np.full(n, 0.05), np.full(n, 5.0)])
    lower = np.concatenate([z_phys - np.log(2), x0 - box])
    upper = np.concatenate([z_phys + np.log(2), x0 + box])
    _PSO["res"] = fit._compiled(lay, ((rec.dt, substeps, False),), "rk4")[0]
    pd = jax.tree_util.tree_map(jnp.asarray, plant)
    data = ((jnp.asarray(rec.tau), jnp.asarray(rec.q), None),)
    times, bests = [], []
    t0 = time.perf_counter()

    def callback(it, state, row):
        times.append(time.perf_counter() - t0)
        bests.append(float(row.best_fitness))

    res = jf.optim.pso.minimize(
        _pso_cost, lower, upper, key=jax.random.PRNGKey(0), data=(pd, data),
        swarm=jf.optim.pso.Swarm(n_particles=n_p, n_iterations=n_it),
        x0=np.concatenate([z_phys, x0]), run=jf.LoopControl(callback=callback),
    )  # fmt: skip
    reached = [t for t, b in zip(times, bests, strict=True) if b <= target]
    return {
        "particles": n_p,
        "iterations": n_it,
        "compile_s": float(res.compile_time_s),
        "run_s": float(res.run_time_s),
        "best_cost": float(res.best_fitness),
        "lm_cost": target,
        "best_over_lm_cost": float(res.best_fitness) / target,
        "time_to_lm_cost_s": reached[0] if reached else None,
        "lm_wall_s": lm_wall,
        "ratio_lower_bound": (reached[0] if reached else float(res.run_time_s)) / lm_wall,
        "best_cost_per_iteration": bests,
        "time_per_iteration_s": times,
    }


def _one(plant, rec, free, solver, true) -> dict:
    t0 = time.perf_counter()
    jf.identify(plant, [rec], free=free, solver=solver)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    ident = jf.identify(plant, [rec], free=free, solver=solver)
    wall = time.perf_counter() - t0
    return {
        "first_call_s": first,
        "wall_s": wall,
        "iterations": ident.iterations,
        "converged": ident.converged,
        "rms_q": ident.rms["q"],
        "cost": ident.history[-1],
        "substeps": ident.substeps,
        **({} if ident.continuity_gap is None else {"continuity_gap": ident.continuity_gap}),
        **errors(ident, true, free),
    }


def speed(plant_name: str, t_final: float, fd: bool, segment: int, n_p: int, n_it: int) -> dict:
    plant = jf.plants.get(plant_name)
    free = tuple(FACTORS)
    true, t, tau, q = experiment(plant, t_final, free)
    rec = noisy(t, tau, q, 0)
    out = {"plant": plant_name, "free": list(free), "t_final_s": t_final}
    out["n_unknowns"] = int(sum(np.size(getattr(plant, k)) for k in free))
    out["uptime_before"] = _load()
    runs = {"autodiff": jf.identify.Solver(jacobian="autodiff")}
    if fd:
        runs["finite_differences"] = jf.identify.Solver(jacobian="finite_differences")
    runs["multiple_shooting"] = jf.identify.Solver(segment_length=segment)
    for mode, solver in runs.items():
        out[mode] = _one(plant, rec, free, solver, true)
        print(mode, json.dumps({k: out[mode][k] for k in ("wall_s", "iterations", "rms_q")}))
    out["multiple_shooting"]["segment_length"] = segment
    sub = out["autodiff"]["substeps"]
    out["profile"] = profile(plant, rec, free, sub, segment)
    print("profile", json.dumps(out["profile"]))
    best = min(out[m]["wall_s"] for m in ("autodiff", "multiple_shooting"))
    if fd:
        out["fd_over_autodiff"] = out["finite_differences"]["wall_s"] / out["autodiff"]["wall_s"]
        out["fd_over_best"] = out["finite_differences"]["wall_s"] / best
    if n_it:
        out["pso"] = pso(plant, rec, free, sub, out["autodiff"]["cost"], best, n_p, n_it)
        print("pso", json.dumps({k: out["pso"][k] for k in ("run_s", "best_over_lm_cost")}))
    out["uptime_after"] = _load()
    return out


def _load() -> list:
    """The 1, 5 and 15 min load averages (the machine is shared: read figures against them)."""
    return [round(x, 2) for x in __import__("os").getloadavg()]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--plant", default="finger3", help="plant of the speed run (default finger3)")
    p.add_argument("--t-final", type=float, default=4.0, help="speed run length, s (default 4)")
    p.add_argument("--seeds", type=int, default=50, help="coverage noise seeds (default 50)")
    p.add_argument("--coverage-t", type=float, default=0.5, help="coverage run length, s")
    p.add_argument("--no-fd", action="store_true", help="skip the finite-difference run")
    p.add_argument("--segment", type=int, default=500, help="multiple shooting segment length")
    p.add_argument("--pso-particles", type=int, default=32, help="PSO swarm size")
    p.add_argument("--pso-iterations", type=int, default=40, help="PSO budget (0: no PSO)")
    p.add_argument("--no-coverage", action="store_true", help="skip the coverage run")
    p.add_argument("--out", default="docs/benchmarks/identification.json", help="JSON output")
    args = p.parse_args(argv)
    record = {}
    if not args.no_coverage:
        record["coverage"] = coverage(args.seeds, args.coverage_t)
        print("coverage", json.dumps(record["coverage"]))
    record["speed"] = speed(args.plant, args.t_final, not args.no_fd, args.segment,
                            args.pso_particles, args.pso_iterations)  # fmt: skip
    record["environment"] = provenance.environment()
    given = sys.argv[1:] if argv is None else list(argv)
    record["command"] = ["python", "benchmarks/identification.py", *given]
    provenance.atomic_write_json(args.out, record)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
