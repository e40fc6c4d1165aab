"""The paper's gain tuning end to end: jaxfinger's PSO against pyswarms and evosax.

Budget of paper Sec. 4: 20 particles x 30 iterations (600 rollouts) over `(beta, k1, K)` of
NDO-NFTSM in the controller's search space (log10 search on all three), on the reference
workload's paper cost (see `workload.py`). Compared, over `--seeds` seeds (median reported):

- jaxfinger: `jf.pso.minimize` on the tuning module's objective (`jf.tuning.make_objective`,
  or a local `(beta, k1, K) -> gains` mapping when `jaxfinger/tuning.py` is absent); paper
  hyperparameters (inertia 0.9 -> 0.4, c1 = 0.8, c2 = 0.5, reflecting walls); compile and run
  time as `PSOResult` reports them;
- pyswarms `GlobalBestPSO` (same box in the same log10 coordinates, same c1, c2, inertia
  0.9 -> 0.4 via `oh_strategy={"w": "lin_variation"}`, reflective walls, the same velocity
  clamp) with the objective a user would write: the per-particle pure-Python loop of
  `baselines.python_loop`, and, as the fastest user-side alternative, `numba_parallel`;
- evosax's PSO (if installed and importable with this jax) on jaxfinger's own cost, the
  initial swarm uniform in the box, positions clipped to the box, evosax's default
  coefficients and the paper's (fixed inertia 0.65, the mean of 0.9 -> 0.4): final cost at
  equal budget (30 evaluations of 20 particles).

Every method's best position is re-evaluated with jaxfinger's float32 cost, so the final costs
compare like with like. Then a large run of jaxfinger alone: 4096 particles x 100 iterations.

    python benchmarks/pso.py              # full run (~8 min on 2 cores: pyswarms + the large run)
    python benchmarks/pso.py --smoke      # seconds; what the test runs

Writes `pso.json` under `--out` (default `benchmarks/out/`).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import baselines  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import workload as W  # noqa: E402

import jaxfinger as jf  # noqa: E402

PAPER = {"n_particles": 20, "n_iterations": 30}
LARGE = {"n_particles": 4096, "n_iterations": 100}
W_START, W_END, C1, C2, V_MAX_FRAC = 0.9, 0.4, 0.8, 0.5, 0.2  # jf.pso.PAPER_PARAMS


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--smoke", action="store_true")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--t-final", type=float, default=None)
    ap.add_argument("--particles", type=int, default=None)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--large", default=None, help="PARTICLESxITERATIONS of the large run, or 0")
    ap.add_argument("--pyswarms-seeds", type=int, default=None, help="seeds of pyswarms runs")
    ap.add_argument(
        "--xla-variant",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="also run jaxfinger in a subprocess with its XLA defaults off (default: on)",
    )
    ap.add_argument("--jaxfinger-only", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, default=W.OUT_DIR)
    args = ap.parse_args(argv)
    if args.xla_variant is None:
        args.xla_variant = not (args.smoke or args.jaxfinger_only)
    if args.smoke:
        args.seeds = args.seeds or 2
        args.t_final = args.t_final or 0.05
        args.particles = args.particles or 4
        args.iterations = args.iterations or 3
        args.large = args.large or "16x2"
    args.seeds = args.seeds or 5
    args.t_final = args.t_final or W.T_FINAL
    args.particles = args.particles or PAPER["n_particles"]
    args.iterations = args.iterations or PAPER["n_iterations"]
    args.pyswarms_seeds = args.pyswarms_seeds or args.seeds
    args.large = args.large or f"{LARGE['n_particles']}x{LARGE['n_iterations']}"
    if args.large in ("0", "none"):
        args.large = None
    else:
        p, i = args.large.lower().split("x")
        args.large = (int(p), int(i))
    return args


def make_fitness(wl):
    """`(f, lower, upper, log, source)`: fitness of one position `[beta, k1, K]` (dim 3)."""
    tuning = getattr(jf, "tuning", None)
    if tuning is not None and hasattr(tuning, "make_objective"):
        space = tuning.search_space(wl.controller, list(W.TUNED))
        # Scenario data in the workload dtype: under jax_enable_x64 the batch would otherwise
        # hold float64 arrays that promote the float32 rollout (see docs/performance.md).
        scen = W.cast_tree(wl.scenario, wl.dtype)
        problem = tuning.make_objective(
            wl.plant, wl.controller, scen, space, t_final=wl.t_final, objective=W.OBJECTIVE
        )
        lower, upper, log = (np.asarray(v) for v in (space.lower, space.upper, space.log))

        def fitness(x):
            # The positions are float64 under jax_enable_x64; the workload is float32.
            return problem.fitness(jnp.asarray(x, wl.dtype), problem.data)

        return fitness, lower, upper, log.astype(bool), "jaxfinger.tuning.make_objective"

    def f(x):
        return wl.cost(W.gains_from_tuned(wl, x))

    lower, upper, log = W.search_bounds(wl)
    return f, lower, upper, log, "benchmarks.workload.gains_from_tuned (no jaxfinger.tuning)"


def _to_internal(x, log):
    return np.where(log, np.log10(x), x)


def _to_user(z, log):
    return np.where(log, 10.0 ** np.asarray(z, dtype=float), z)


_EVALUATORS = {}


def run_jaxfinger(args, f, lower, upper, log, n_particles, n_iterations, seeds) -> dict:
    evaluate = None
    if len(jax.devices()) > 1:  # jaxfinger's defaults: split the swarm over the devices
        # Built once per fitness: a new wrapper would be a new static argument, a recompile.
        evaluate = _EVALUATORS.setdefault(id(f), W.swarm_evaluator(f))
    runs = []
    for seed in seeds:
        start = time.perf_counter()
        res = jf.pso.minimize(
            None if evaluate is not None else f,
            lower,
            upper,
            key=jax.random.PRNGKey(seed),
            swarm=jf.pso.Swarm(
                n_particles,
                n_iterations,
                params=jf.pso.PSOParams(W_START, W_END, C1, C2, V_MAX_FRAC),  # the paper's
            ),
            scale=log,
            evaluate=evaluate,
        )
        wall = time.perf_counter() - start
        runs.append(
            {
                "seed": seed,
                "best_position": np.asarray(res.best_position, dtype=float).tolist(),
                "best_fitness": float(res.best_fitness),
                "compile_s": float(res.compile_time_s),
                "run_s": float(res.run_time_s),
                "wall_s": wall,
            }
        )
        print(
            f"  jaxfinger  seed {seed}: best {runs[-1]['best_fitness']:.6g}  compile "
            f"{res.compile_time_s:.2f} s  run {res.run_time_s:.3f} s  wall {wall:.2f} s",
            flush=True,
        )
    return {"runs": runs}


def run_pyswarms(args, prob, lower, upper, log, objective: str, seeds) -> dict | None:
    try:
        import logging

        import pyswarms

        logging.getLogger("pyswarms").setLevel(logging.ERROR)
    except ImportError:
        print("  pyswarms is not installed (pip install -e '.[bench]'): skipping")
        return None
    fn = baselines.BASELINES[objective]
    lo, hi = _to_internal(lower, log), _to_internal(upper, log)
    clamp = V_MAX_FRAC * (hi - lo)

    def cost(z):  # (n_particles, 3) internal coordinates -> (n_particles,)
        return fn(prob, baselines.gains_matrix(prob, _to_user(z, log)))

    cost(lo[None, :])  # warm-up: Numba compiles at its first call, outside the timing

    runs = []
    for seed in seeds:
        # pyswarms draws its initial swarm and r1, r2 from the legacy global NumPy RNG.
        np.random.seed(seed)  # noqa: NPY002
        opt = pyswarms.single.GlobalBestPSO(
            n_particles=args.particles,
            dimensions=len(lower),
            options={"c1": C1, "c2": C2, "w": W_START},
            bounds=(lo, hi),
            oh_strategy={"w": "lin_variation"},  # w: W_START -> 0.4 (pyswarms' end value)
            bh_strategy="reflective",
            velocity_clamp=(-clamp, clamp),
        )
        start = time.perf_counter()
        best, pos = opt.optimize(cost, iters=args.iterations, verbose=False)
        wall = time.perf_counter() - start
        runs.append(
            {
                "seed": seed,
                "best_position": _to_user(pos, log).tolist(),
                "best_fitness": float(best),
                "wall_s": wall,
            }
        )
        print(
            f"  pyswarms + {objective:16s} seed {seed}: best {best:.6g}  wall {wall:.2f} s",
            flush=True,
        )
    return {"runs": runs, "objective": objective}


def run_evosax(args, f, lower, upper, log, seeds) -> dict:
    try:
        from evosax.algorithms import PSO as EvoPSO
    except Exception as err:  # ImportError, or an evosax built against another jax
        msg = f"evosax unavailable with jax {jax.__version__} ({type(err).__name__}: {err})"
        print(f"  {msg}: skipping the evosax comparison")
        return {"skipped": msg}
    lo = jnp.asarray(_to_internal(lower, log), jnp.float32)
    hi = jnp.asarray(_to_internal(upper, log), jnp.float32)
    log_j = jnp.asarray(log)

    def fitness(z):  # (n, 3) internal -> (n,); NaN (never here) would be dropped by evosax
        x = jnp.where(log_j, 10.0**z, z)
        return jax.vmap(f)(x)

    configs = {"evosax (defaults)": {}, "evosax (c1=0.8, c2=0.5, w=0.65)": {"paper": True}}
    out = {"version": getattr(__import__("evosax"), "__version__", "unknown")}
    for label, cfg in configs.items():
        algo = EvoPSO(population_size=args.particles, solution=jnp.zeros(len(lower), jnp.float32))
        params = algo.default_params
        if cfg.get("paper"):
            params = params.replace(
                inertia_coeff=0.5 * (W_START + W_END), cognitive_coeff=C1, social_coeff=C2
            )

        def run(key, params=params, algo=algo):
            k_init, k_loop = jax.random.split(key)
            u = jax.random.uniform(k_init, (args.particles, len(lower)))
            pop = lo + u * (hi - lo)
            state = algo.init(k_init, pop, fitness(pop), params)

            def it(state, key):
                k_ask, k_tell = jax.random.split(key)
                pop, state = algo.ask(k_ask, state, params)
                pop = jnp.clip(pop, lo, hi)  # evosax's PSO has no bounds: keep to the box
                state, _ = algo.tell(k_tell, pop, fitness(pop), state, params)
                return state, None

            keys = jax.random.split(k_loop, args.iterations - 1)
            state, _ = jax.lax.scan(it, state, keys)
            return state.best_solution, state.best_fitness

        compiled, compile_s = W.compile_jitted(run, jax.random.PRNGKey(0))
        runs = []
        for seed in seeds:
            start = time.perf_counter()
            z, best = W.block(compiled(jax.random.PRNGKey(seed)))
            wall = time.perf_counter() - start
            runs.append(
                {
                    "seed": seed,
                    "best_position": _to_user(np.asarray(z), log).tolist(),
                    "best_fitness": float(best),
                    "run_s": wall,
                }
            )
            print(
                f"  {label:32s} seed {seed}: best {float(best):.6g}  run {wall:.3f} s", flush=True
            )
        out[label] = {"runs": runs, "compile_s": compile_s}
    return out


def run_xla_variant(args) -> dict:
    """jaxfinger alone (paper budget and the large run) with JAXFINGER_XLA_DEFAULTS=0."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["JAXFINGER_XLA_DEFAULTS"] = "0"
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--jaxfinger-only", "--out", tmp]
        cmd += ["--seeds", str(args.seeds), "--t-final", str(args.t_final)]
        cmd += ["--particles", str(args.particles), "--iterations", str(args.iterations)]
        cmd += ["--large", "0" if args.large is None else "x".join(map(str, args.large))]
        print("jaxfinger in a subprocess with JAXFINGER_XLA_DEFAULTS=0", flush=True)
        # Two tries, failures recorded: kept from the time a sharded PSO step held an
        # all-reduce that could abort (jaxfinger/scale/sharding.py); it no longer does.
        failures = []
        for _ in range(2):
            proc = subprocess.run(cmd, env=env)
            if proc.returncode == 0:
                data = json.loads((Path(tmp) / "pso.json").read_text())
                data["failed_attempts"] = failures
                return data
            failures.append(f"exit status {proc.returncode}")
            print(f"  subprocess failed ({failures[-1]}); retrying once", flush=True)
        return {"failed_attempts": failures}


def summarise(runs, cost_of) -> dict:
    """Medians over seeds; `final_cost` re-evaluates each best position with jaxfinger."""
    final = [cost_of(r["best_position"]) for r in runs]
    for r, c in zip(runs, final, strict=True):
        r["final_cost_jaxfinger"] = c
    keys = [k for k in ("wall_s", "run_s", "compile_s") if k in runs[0]]
    return {
        "median_final_cost": statistics.median(final),
        "best_final_cost": min(final),
        "worst_final_cost": max(final),
        **{f"median_{k}": statistics.median(r[k] for r in runs) for k in keys},
    }


def main(argv=None) -> dict:
    args = parse_args(argv)
    info = W.machine_info()
    wl = W.make(args.t_final)
    f, lower, upper, log, source = make_fitness(wl)
    seeds = list(range(args.seeds))
    print(f"machine: {info['cpu']}, {info['cores']} cores, jax {info['versions']['jax']}")
    print(f"workload: {W.describe(wl)}")
    print(f"fitness: {source}; box {lower.tolist()} .. {upper.tolist()}, log10 {log.tolist()}")
    budget = f"{args.particles} particles x {args.iterations} iterations"
    print(f"paper budget: {budget}, {args.seeds} seeds")

    f_eval = jax.jit(f)

    def cost_of(x):
        return float(f_eval(jnp.asarray(x, jnp.float32)))

    print(f"devices: {jax.devices()}; XLA_FLAGS={info['xla_flags']!r}")
    results = {
        "jaxfinger": run_jaxfinger(
            args, f, lower, upper, log, args.particles, args.iterations, seeds
        )
    }
    prob = baselines.problem(wl)
    objectives = () if args.jaxfinger_only else ("python_loop", "numba_parallel")
    py_seeds = seeds[: args.pyswarms_seeds]
    for objective in objectives:
        if objective == "numba_parallel" and not baselines.numba_available():
            print("  numba is not installed: skipping pyswarms + numba_parallel")
            continue
        res = run_pyswarms(args, prob, lower, upper, log, objective, py_seeds)
        if res is not None:
            results[f"pyswarms + {objective}"] = res
    evo = {} if args.jaxfinger_only else run_evosax(args, f, lower, upper, log, seeds)
    for label, res in evo.items():
        if isinstance(res, dict) and "runs" in res:
            results[label] = res
    sub = None
    if args.xla_variant:
        sub = run_xla_variant(args)
        if "results" in sub:
            results["jaxfinger_defaults_off"] = sub["results"]["jaxfinger"]
        else:
            print(f"  jaxfinger_defaults_off variant failed: {sub['failed_attempts']}")
    summary = {name: summarise(res["runs"], cost_of) for name, res in results.items()}
    for name in ("jaxfinger", "jaxfinger_defaults_off"):
        if name in results:
            summary[name]["compile_s_first"] = results[name]["runs"][0]["compile_s"]

    print(f"summary ({budget}; final cost = jaxfinger float32 cost of the best position):")
    for name, s in summary.items():
        times = "  ".join(
            f"{k[7:]} {v:.3g} s"
            for k, v in s.items()
            if k.startswith("median_") and k != "median_final_cost"
        )
        print(f"  {name:34s} median final cost {s['median_final_cost']:.6g}  {times}")
    jf_run = summary["jaxfinger"]["median_run_s"]
    for name in [n for n in summary if n.startswith("pyswarms")]:
        ratio = summary[name]["median_wall_s"] / jf_run
        print(f"  {name} wall / jaxfinger run: {ratio:.3g}x")

    large = None
    if args.large:
        n_p, n_i = args.large
        print(f"large run: {n_p} particles x {n_i} iterations (jaxfinger)")
        large = run_jaxfinger(args, f, lower, upper, log, n_p, n_i, [0])["runs"][0]
        large["rollouts_per_s"] = n_p * n_i / large["run_s"]
        large["final_cost_jaxfinger"] = cost_of(large["best_position"])
        print(f"  {large['rollouts_per_s']:.4g} rollouts/s, best {large['best_fitness']:.6g}")

    data = {
        "benchmark": "pso",
        "command": "python benchmarks/pso.py " + " ".join(argv or sys.argv[1:]),
        "machine": info,
        "workload": W.describe(wl),
        "fitness": source,
        "box": {"lower": lower.tolist(), "upper": upper.tolist(), "log10": log.tolist()},
        "budget": {"n_particles": args.particles, "n_iterations": args.iterations},
        "hyperparameters": {"w": [W_START, W_END], "c1": C1, "c2": C2, "v_max_frac": V_MAX_FRAC},
        "results": results,
        "summary": summary,
        "evosax": evo if "skipped" in evo else {"version": evo.get("version")},
        "large": large,
        "large_defaults_off": None if sub is None else sub.get("large"),
        "xla_defaults": jf.runtime.status(),
        "defaults_off_failed_attempts": None if sub is None else sub["failed_attempts"],
    }
    path = W.write_json(args.out / "pso.json", data)
    print(f"wrote {path}")
    return data


if __name__ == "__main__":
    main()
