"""`jf.pso.minimize` as a general optimiser: standard test functions against pyswarms and evosax.

Functions (minimum ``f* = 0`` unless noted; the ones centred on the origin are shifted by a
fixed offset ``o`` (seeded, the same for every optimiser, ``|o_i| <= 0.4`` half-width) so that
no optimiser profits from a bias to the box centre):

- sphere      ``sum z^2``, box [-5.12, 5.12], ``z = x - o``
- rosenbrock  ``sum 100 (x_{i+1} - x_i^2)^2 + (1 - x_i)^2``, box [-5, 10] (minimum at 1)
- rastrigin   ``10 d + sum z^2 - 10 cos(2 pi z)``, box [-5.12, 5.12]
- ackley      ``-20 exp(-0.2 sqrt(mean z^2)) - exp(mean cos 2 pi z) + 20 + e``, [-32.768, 32.768]
- griewank    ``sum z^2 / 4000 - prod cos(z_i / sqrt(i)) + 1``, box [-600, 600]
- schwefel    ``418.9829 d - sum x sin sqrt|x|``, box [-500, 500] (minimum at 420.9687)

in ``--dims`` (default 2, 10, 30), at an equal budget per dimension (particles x iterations,
every method evaluates exactly that many points), over ``--seeds`` seeds (default 10). Reported
per (function, dim, method): median and IQR (25 / 75 %) of the error ``f(best) - f*`` and of the
wall time of one run, plus each method's mean rank of the median error over all problems.

Methods (all start from a uniform swarm in the box):

- jaxfinger ``jf.pso.minimize`` (reflecting walls) with ``paper`` (w 0.9 -> 0.4, c1 0.8,
  c2 0.5, v_max_frac 0.2), ``constriction`` (Clerc-Kennedy w 0.7298, c1 = c2 = 1.49618,
  v_max_frac 0.2), ``constriction_vmax1`` (same, v_max_frac 1.0), ``ldiw_2`` (w 0.9 -> 0.4,
  c1 = c2 = 2.0, Shi-Eberhart) and ``ldiw_1.5`` (w 0.9 -> 0.4, c1 = c2 = 1.49618);
- pyswarms ``GlobalBestPSO`` with its documented example options (c1 0.5, c2 0.3, w 0.9) and
  with constriction (c1 = c2 = 1.49618, w 0.7298); library defaults otherwise (periodic
  bound handling, no velocity clamp);
- evosax ``PSO`` with its default params (w 0.75, c1 1.5, c2 2.0) and with constriction; evosax
  has no bound handling, so each asked position is clipped into the box (and told clipped).
  The initial uniform swarm is its first evaluated generation (``init``), so it gets
  ``iterations - 1`` ask/tell steps.

Wall time: one run (after a warm-up run of the same problem, so JAX compilation is excluded;
jaxfinger: the whole ``minimize`` call minus its reported ``compile_time_s``; evosax: one
jitted ``lax.scan`` over the iterations). JAX runs in float64, like pyswarms' NumPy.

    python benchmarks/pso_functions.py                      # ~5 min on 2 loaded cores
    python benchmarks/pso_functions.py --smoke              # seconds
    python benchmarks/pso_functions.py --out docs/benchmarks/pso_functions.json

Missing libraries (pyswarms, evosax: ``pip install -e .[bench]``) are skipped and reported.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxfinger as jf  # noqa: E402

pso = jf.pso

# Budget (n_particles, n_iterations) per dimension; other dims: (20 + d, 50 + 10 d) capped.
BUDGETS = {2: (20, 50), 10: (30, 150), 30: (40, 300)}


def budget(dim: int) -> tuple[int, int]:
    return BUDGETS.get(dim, (min(20 + dim, 60), min(50 + 10 * dim, 400)))


# ----------------------------------------------------------------------------------------------
# Test functions: f(x, o) with x (dim,), o (dim,) a fixed shift (ignored where not shifted);
# written with an `xp` (numpy or jax.numpy) so both backends evaluate the same formula.


def _sphere(xp, x, o):
    z = x - o
    return xp.sum(z * z, axis=-1)


def _rosenbrock(xp, x, o):
    a, b = x[..., :-1], x[..., 1:]
    return xp.sum(100.0 * (b - a * a) ** 2 + (1.0 - a) ** 2, axis=-1)


def _rastrigin(xp, x, o):
    z = x - o
    return 10.0 * x.shape[-1] + xp.sum(z * z - 10.0 * xp.cos(2.0 * np.pi * z), axis=-1)


def _ackley(xp, x, o):
    z = x - o
    s = xp.sqrt(xp.mean(z * z, axis=-1))
    c = xp.mean(xp.cos(2.0 * np.pi * z), axis=-1)
    return -20.0 * xp.exp(-0.2 * s) - xp.exp(c) + 20.0 + np.e


def _griewank(xp, x, o):
    z = x - o
    i = xp.arange(1, x.shape[-1] + 1, dtype=x.dtype)
    return xp.sum(z * z, axis=-1) / 4000.0 - xp.prod(xp.cos(z / xp.sqrt(i)), axis=-1) + 1.0


def _schwefel(xp, x, o):
    return 418.9828872724339 * x.shape[-1] - xp.sum(x * xp.sin(xp.sqrt(xp.abs(x))), axis=-1)


# name: (formula, half-width box (lower, upper), shifted?)
FUNCTIONS = {
    "sphere": (_sphere, (-5.12, 5.12), True),
    "rosenbrock": (_rosenbrock, (-5.0, 10.0), False),
    "rastrigin": (_rastrigin, (-5.12, 5.12), True),
    "ackley": (_ackley, (-32.768, 32.768), True),
    "griewank": (_griewank, (-600.0, 600.0), True),
    "schwefel": (_schwefel, (-500.0, 500.0), False),
}


def _make_jax(formula):
    def f(x, o):  # (dim,), (dim,) -> (): a module-level-stable callable per function
        return formula(jnp, x, o)

    return f


JAX_F = {name: _make_jax(spec[0]) for name, spec in FUNCTIONS.items()}


def shift(name: str, dim: int) -> np.ndarray:
    """The fixed offset of the optimum (zeros for unshifted functions)."""
    _, (lo, hi), shifted = FUNCTIONS[name]
    if not shifted:
        return np.zeros(dim)
    rng = np.random.default_rng([sorted(FUNCTIONS).index(name), dim])
    return rng.uniform(-0.4, 0.4, dim) * (hi - lo) / 2.0


# ----------------------------------------------------------------------------------------------
# Methods. Each returns (error, wall_s) for one seed.

JF_CONFIGS = {
    "jf_paper": pso.PSOParams(w_start=0.9, w_end=0.4, c1=0.8, c2=0.5, v_max_frac=0.2),
    "jf_constriction": pso.PSOParams(0.7298, 0.7298, 1.49618, 1.49618, 0.2),
    "jf_constriction_vmax1": pso.PSOParams(0.7298, 0.7298, 1.49618, 1.49618, 1.0),
    "jf_ldiw_2": pso.PSOParams(0.9, 0.4, 2.0, 2.0, 0.2),
    "jf_ldiw_1.5": pso.PSOParams(0.9, 0.4, 1.49618, 1.49618, 0.2),
}
PYSWARMS_CONFIGS = {
    "pyswarms_doc": {"c1": 0.5, "c2": 0.3, "w": 0.9},
    "pyswarms_constriction": {"c1": 1.49618, "c2": 1.49618, "w": 0.7298},
}
EVOSAX_CONFIGS = {
    "evosax_default": None,  # PSO.default_params: inertia 0.75, cognitive 1.5, social 2.0
    "evosax_constriction": {
        "inertia_coeff": 0.7298,
        "cognitive_coeff": 1.49618,
        "social_coeff": 1.49618,
    },
}


def run_jaxfinger(params, name, dim, seed):
    _, (lo, hi), _ = FUNCTIONS[name]
    n, t = budget(dim)
    o = jnp.asarray(shift(name, dim))
    t0 = time.perf_counter()
    res = pso.minimize(
        JAX_F[name],
        np.full(dim, lo),
        np.full(dim, hi),
        key=jax.random.PRNGKey(seed),
        data=(o,),
        swarm=pso.Swarm(n, t, params=params),
    )
    wall = time.perf_counter() - t0 - res.compile_time_s
    return float(res.best_fitness), wall


def run_pyswarms(options, name, dim, seed):
    from pyswarms.single import GlobalBestPSO

    formula, (lo, hi), _ = FUNCTIONS[name]
    n, t = budget(dim)
    o = shift(name, dim)
    np.random.seed(seed)  # noqa: NPY002 (pyswarms draws from NumPy's global generator)
    t0 = time.perf_counter()
    opt = GlobalBestPSO(
        n_particles=n,
        dimensions=dim,
        options=dict(options),
        bounds=(np.full(dim, lo), np.full(dim, hi)),
    )
    cost, _ = opt.optimize(lambda x: formula(np, x, o), iters=t, verbose=False)
    return float(cost), time.perf_counter() - t0


_EVOSAX_RUNNERS: dict = {}


def _evosax_runner(name, dim):
    """A jitted `(key, o, params) -> best fitness` for one problem (compiled once)."""
    if (name, dim) in _EVOSAX_RUNNERS:
        return _EVOSAX_RUNNERS[(name, dim)]
    from evosax.algorithms import PSO

    _, (lo, hi), _ = FUNCTIONS[name]
    n, t = budget(dim)
    f = jax.vmap(JAX_F[name], in_axes=(0, None))
    strategy = PSO(population_size=n, solution=jnp.zeros(dim))

    @jax.jit
    def run(key, o, params):
        k0, k1, k2 = jax.random.split(key, 3)
        pop = jax.random.uniform(k0, (n, dim), minval=lo, maxval=hi)
        state = strategy.init(k1, pop, f(pop, o), params)

        def step(state, k):
            ka, kt = jax.random.split(k)
            x, state = strategy.ask(ka, state, params)
            x = jnp.clip(x, lo, hi)
            state, _ = strategy.tell(kt, x, f(x, o), state, params)
            return state, None

        state, _ = jax.lax.scan(step, state, jax.random.split(k2, t - 1))
        return state.best_fitness

    _EVOSAX_RUNNERS[(name, dim)] = (strategy, run)
    return strategy, run


def run_evosax(overrides, name, dim, seed):
    strategy, run = _evosax_runner(name, dim)
    params = strategy.default_params
    if overrides is not None:
        params = params.replace(**overrides)
    o = jnp.asarray(shift(name, dim))
    t0 = time.perf_counter()
    best = float(jax.block_until_ready(run(jax.random.PRNGKey(seed), o, params)))
    return best, time.perf_counter() - t0


def available_methods():
    methods = {k: (run_jaxfinger, p) for k, p in JF_CONFIGS.items()}
    skipped = {}
    try:
        import pyswarms  # noqa: F401

        methods.update({k: (run_pyswarms, o) for k, o in PYSWARMS_CONFIGS.items()})
    except Exception as e:  # noqa: BLE001
        skipped["pyswarms"] = f"{type(e).__name__}: {e}"
    try:
        from evosax.algorithms import PSO  # noqa: F401

        methods.update({k: (run_evosax, o) for k, o in EVOSAX_CONFIGS.items()})
    except Exception as e:  # noqa: BLE001
        skipped["evosax"] = f"{type(e).__name__}: {e}"
    return methods, skipped


# ----------------------------------------------------------------------------------------------
# Controller tuning (`jf.tune`, the problem `tune`'s default PSO settings serve).


def tune_comparison(configs, seeds, controllers, t_final, holdout_seeds):
    """`jf.tune` with each PSO setting (default budget 20 x 30, one noise seed, no finalists).

    Returns one row per (controller, config): the PSO optimum's training cost (what the swarm
    minimises) and held-out cost, per tuning seed, with median and IQR.
    """
    rows = []
    plant = jf.plants.finger()
    for ctrl in controllers:
        for label, params in configs.items():
            train, held, walls = [], [], []
            for seed in seeds:
                t0 = time.perf_counter()
                res = jf.tune(
                    plant,
                    ctrl,
                    jf.scenarios.gaussian_noise(seed=seed),
                    key=jax.random.PRNGKey(seed),
                    params=params,
                    noise_seeds=1,
                    holdout_seeds=holdout_seeds,
                    validation_seeds=0,
                    finalists=0,
                    t_final=t_final,
                )
                walls.append(time.perf_counter() - t0)
                train.append(float(res.cost_pso))
                held.append(float(res.holdout["pso"]["cost"]) if res.holdout else float("nan"))
            rows.append(
                {
                    "controller": ctrl,
                    "config": label,
                    "seeds": list(seeds),
                    "train_cost": _quartiles(train),
                    "holdout_cost": _quartiles(held),
                    "wall_s": _quartiles(walls),
                    "train_costs": train,
                    "holdout_costs": held,
                }
            )
            print(
                f"tune {ctrl:10s} {label:16s} train median {rows[-1]['train_cost']['median']:.6g}"
                f" held-out {rows[-1]['holdout_cost']['median']:.6g}",
                file=sys.stderr,
                flush=True,
            )
    return rows


def _quartiles(v):
    q = np.percentile(np.asarray(v, dtype=float), [25, 50, 75])
    return {"median": float(q[1]), "q25": float(q[0]), "q75": float(q[2])}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--smoke", action="store_true", help="2-D only, 2 seeds, 2 functions")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--dims", type=int, nargs="+", default=[2, 10, 30])
    ap.add_argument("--functions", nargs="+", default=list(FUNCTIONS), choices=list(FUNCTIONS))
    ap.add_argument("--methods", nargs="+", default=None, help="subset of the method names")
    ap.add_argument(
        "--part",
        choices=["functions", "tune", "all"],
        default="all",
        help="test functions, the jf.tune comparison, or both (a partial run keeps "
        "the other part of an existing --out file)",
    )
    ap.add_argument("--tune-seeds", type=int, default=8)
    ap.add_argument(
        "--tune-controllers", nargs="+", default=["ndo_nftsm", "ndo_erlsmc", "na_smc", "ndo_pid"]
    )
    ap.add_argument("--tune-t-final", type=float, default=2.0)
    ap.add_argument("--out", default=os.path.join("benchmarks", "out", "pso_functions.json"))
    args = ap.parse_args(argv)
    if args.smoke:
        args.seeds, args.dims, args.functions = 2, [2], ["sphere", "rastrigin"]
    if args.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {args.seeds}")
    methods, skipped = available_methods()
    if args.methods:
        unknown = sorted(set(args.methods) - set(methods))
        if unknown:
            ap.error(f"--methods: unknown or unavailable {unknown}; available {sorted(methods)}")
        methods = {k: methods[k] for k in args.methods}
    for lib, why in skipped.items():
        print(f"skipped {lib}: {why}", file=sys.stderr)

    t_start = time.perf_counter()
    out = {}
    if os.path.exists(args.out) and args.part != "all":
        with open(args.out) as fh:
            out = json.load(fh)  # keep the part not rerun
    out["command_" + args.part] = "python benchmarks/pso_functions.py " + " ".join(
        sys.argv[1:] if argv is None else argv
    )
    out["versions"] = {
        "jax": jax.__version__,
        "jaxfinger": getattr(jf, "__version__", "?"),
        "pyswarms": _version("pyswarms"),
        "evosax": _version("evosax"),
        "python": platform.python_version(),
    }
    out["cpu_count"] = os.cpu_count()
    if args.part in ("functions", "all"):
        out["functions"] = run_functions(args, methods, skipped)
    if args.part in ("tune", "all"):
        configs = {"jf_paper": pso.PAPER_PARAMS, "jf_default": pso.DEFAULT_PARAMS}
        load_before = os.getloadavg()
        t0 = time.perf_counter()
        rows = tune_comparison(
            configs,
            list(range(args.tune_seeds)),
            args.tune_controllers,
            args.tune_t_final,
            holdout_seeds=8,
        )
        out["tune"] = {
            "configs": {k: p._asdict() for k, p in configs.items()},
            "budget": "jf.tune defaults: 20 particles x 30 iterations; noise_seeds=1, "
            "holdout_seeds=8, finalists=0, validation_seeds=0, scenario "
            "gaussian_noise(seed), key PRNGKey(seed)",
            "t_final": args.tune_t_final,
            "rows": rows,
            "loadavg_before": load_before,
            "loadavg_after": os.getloadavg(),
            "total_time_s": time.perf_counter() - t0,
        }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=1)
    print(f"wrote {args.out} in {time.perf_counter() - t_start:.0f} s", file=sys.stderr)
    return out


def run_functions(args, methods, skipped):
    """The test-function part: one row per (function, dim), the methods' error and wall time."""
    t_start = time.perf_counter()
    load_before = os.getloadavg()
    results = []
    for dim in args.dims:
        n, t = budget(dim)
        for name in args.functions:
            row = {
                "function": name,
                "dim": dim,
                "n_particles": n,
                "n_iterations": t,
                "evaluations": n * t,
                "methods": {},
            }
            for label, (runner, cfg) in methods.items():
                runner(cfg, name, dim, 10_000)  # warm-up (compiles; seed outside the set)
                errs, walls = [], []
                for seed in range(args.seeds):
                    e, w = runner(cfg, name, dim, seed)
                    errs.append(max(e, 0.0))  # f* = 0; tiny negatives are rounding
                    walls.append(w)
                row["methods"][label] = {
                    "error": _quartiles(errs),
                    "wall_s": _quartiles(walls),
                    "errors": errs,
                }
            results.append(row)
            med = {k: v["error"]["median"] for k, v in row["methods"].items()}
            print(
                f"{name:10s} d={dim:2d} " + " ".join(f"{k}={v:.3g}" for k, v in med.items()),
                file=sys.stderr,
                flush=True,
            )

    # Mean rank of the median error (1 = best; ties share the mean rank).
    labels = list(methods)
    ranks = {k: [] for k in labels}
    for row in results:
        med = np.array([row["methods"][k]["error"]["median"] for k in labels])
        for k in labels:
            v = row["methods"][k]["error"]["median"]
            ranks[k].append(float(np.sum(med < v) + (np.sum(med == v) + 1) / 2.0))
    summary = {
        k: {"mean_rank": float(np.mean(r)), "wins": int(sum(x <= 1.0 for x in r))}
        for k, r in ranks.items()
    }
    print(f"mean rank of the median error over {len(results)} problems:", file=sys.stderr)
    for k, s in sorted(summary.items(), key=lambda kv: kv[1]["mean_rank"]):
        print(f"  {k:24s} {s['mean_rank']:5.2f}  (best on {s['wins']})", file=sys.stderr)
    return {
        "seeds": args.seeds,
        "budgets": {str(d): list(budget(d)) for d in args.dims},
        "dtype": "float64",
        "skipped": skipped,
        "jf_configs": {k: p._asdict() for k, p in JF_CONFIGS.items() if k in methods},
        "jf_default_is": [k for k, p in JF_CONFIGS.items() if p == pso.DEFAULT_PARAMS],
        "loadavg_before": load_before,
        "loadavg_after": os.getloadavg(),
        "total_time_s": time.perf_counter() - t_start,
        "summary": summary,
        "results": results,
    }


def _version(mod):
    try:
        from importlib.metadata import version

        return version(mod)
    except Exception:  # noqa: BLE001
        return None


if __name__ == "__main__":
    main()
