"""PSO + refinement against PSO alone at equal wall time, on held-out seeds (issue 14 goals).

For each controller and PSO seed `s` (scenario `gaussian_noise(seed=s)`, key `PRNGKey(s)`),
every arm is one `jf.tune` call with its robust defaults (8 training noise seeds, float64
finalists, refinement accepted on 8 validation seeds):

- `pso`: PSO alone, `--iterations` iterations (the start of both refinements);
- `adam`: the same PSO, then `--adam-steps` Adam steps (rate 5e-2, `gradient="auto"`);
- `lbfgs`: the same PSO, then `--lbfgs-steps` L-BFGS steps (line search, `gradient="autodiff"`:
  forced, because "auto" may pick the smoothed gradient, with which L-BFGS falls back to Adam);
- `pso_eq_<opt>`: PSO alone with more iterations, `iterations + round(extra / t_iter)`, where
  `extra` is the refined arm's wall time minus PSO alone's and `t_iter` PSO's measured run time
  per iteration: equal wall time. Each arm's wall time is measured (warm: compilation is
  excluded by a warm-up call per arm; `tune` is cached across calls) and reported.

Held-out: one batch of 16 noise seeds from the held-out key stream (never trained or validated
on), the same for every arm; paired per-scenario differences give each run's relative change
and its standard error; across the seeds, the median, min/max, and a one-sided exact sign-flip
(permutation) test on the per-seed relative changes (H1: refinement lower), and Wilcoxon's
signed-rank test when SciPy is installed.

    python benchmarks/refine_walltime.py [--seeds 5] [--t-final 2] [--particles 20]
        [--iterations 20] [--adam-steps 30] [--lbfgs-steps 10] [--controllers all]
        [--out docs/benchmarks/refine_walltime.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import time

CONTROLLERS = ("ndo_nftsm", "na_smc", "ndo_pid", "ndo_erlsmc")


def sign_flip_p(x) -> float:
    """One-sided exact sign-flip p-value of mean(x) < 0 (all 2^n sign patterns)."""
    import numpy as np

    x = np.asarray(x, dtype=float)
    obs = x.mean()
    means = [np.mean(x * np.asarray(s)) for s in itertools.product((1.0, -1.0), repeat=x.size)]
    return float(np.mean(np.asarray(means) <= obs + 1e-15))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--t-final", type=float, default=2.0)
    p.add_argument("--particles", type=int, default=20)
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--adam-steps", type=int, default=30)
    p.add_argument("--lbfgs-steps", type=int, default=10)
    p.add_argument("--controllers", default="all")
    p.add_argument("--float32", action="store_true", help="default: float64 throughout")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)

    import jax

    if not args.float32:
        jax.config.update("jax_enable_x64", True)
    import numpy as np

    import jaxfinger as jf
    from jaxfinger import tuning
    from jaxfinger.optim import holdout

    names = CONTROLLERS if args.controllers == "all" else tuple(args.controllers.split(","))
    plant = jf.plants.finger()
    t_start = time.perf_counter()
    load = os.getloadavg()

    def run(ctrl, seed, iterations, opt=None, steps=0):
        kw = {}
        if opt == "adam":
            kw = dict(optimizer="adam", gradient="auto")
        elif opt == "lbfgs":
            kw = dict(optimizer="lbfgs", gradient="autodiff")
        t0 = time.perf_counter()
        res = tuning.tune(
            plant,
            ctrl,
            jf.scenarios.gaussian_noise(seed=seed),
            key=jax.random.PRNGKey(seed),
            n_particles=args.particles,
            n_iterations=iterations,
            refine_steps=steps,
            t_final=args.t_final,
            **kw,
        )
        return res, time.perf_counter() - t0

    rows = []
    for name in names:
        ctrl = jf.controllers.get(name)
        arms = {"adam": args.adam_steps, "lbfgs": args.lbfgs_steps}
        # Warm-up (compilation) of every arm's programs, on a seed not in the benchmark.
        for opt, steps in (("pso", 0), *arms.items()):
            run(ctrl, 1000, args.iterations, None if opt == "pso" else opt, steps)
        for seed in range(args.seeds):
            scen = jf.scenarios.gaussian_noise(seed=seed)
            held = holdout.stream_batch(plant, scen, tuning.DEFAULT_HOLDOUT_SEEDS, "holdout")
            res0, w0 = run(ctrl, seed, args.iterations)
            problem = tuning.make_objective(plant, ctrl, held, res0.space, t_final=args.t_final)
            c0 = np.asarray(problem.evaluate(res0.gains))
            t_iter = res0.pso_result.run_time_s / max(res0.pso_result.n_iterations_run, 1)
            row = {
                "controller": name,
                "seed": seed,
                "pso": {
                    "iterations": args.iterations,
                    "wall_s": w0,
                    "holdout": float(c0.mean()),
                    "on_face": res0.on_face,
                    "gains": {
                        n: float(np.asarray(getattr(res0.gains, n))) for n in res0.space.names
                    },
                },
                "pso_s_per_iteration": t_iter,
            }
            for opt, steps in arms.items():
                res, w = run(ctrl, seed, args.iterations, opt, steps)
                c = np.asarray(problem.evaluate(res.gains))
                n_eq = args.iterations + max(0, int(round((w - w0) / t_iter)))
                res_eq, w_eq = run(ctrl, seed, n_eq)
                c_eq = np.asarray(problem.evaluate(res_eq.gains))
                rr = res.refine_result

                def paired(a, b):
                    d = a - b
                    return float(d.mean() / b.mean()), float(
                        d.std(ddof=1) / np.sqrt(d.size) / b.mean()
                    )

                vs_start, vs_start_se = paired(c, c0)
                vs_eq, vs_eq_se = paired(c, c_eq)
                row[opt] = {
                    "steps": steps,
                    "wall_s": w,
                    "holdout": float(c.mean()),
                    "change_vs_pso_start": vs_start,
                    "change_vs_pso_start_se": vs_start_se,
                    "optimizer_used": rr.optimizer,
                    "gradient": rr.gradient,
                    "gradient_cosine": rr.gradient_cosine,
                    "improved": bool(rr.improved),
                    "message": rr.message,
                }
                row[f"pso_eq_{opt}"] = {
                    "iterations": n_eq,
                    "wall_s": w_eq,
                    "holdout": float(c_eq.mean()),
                    "change_refined_vs_this": vs_eq,
                    "change_refined_vs_this_se": vs_eq_se,
                }
                print(
                    f"{name} seed {seed} {opt}: held-out PSO {c0.mean():.5g} ({w0:.1f} s) -> "
                    f"refined {c.mean():.5g} ({w:.1f} s; {100 * vs_start:+.2f} % ± "
                    f"{100 * vs_start_se:.2f}); PSO x{n_eq} it {c_eq.mean():.5g} ({w_eq:.1f} s): "
                    f"refined vs equal-time PSO {100 * vs_eq:+.2f} % ± {100 * vs_eq_se:.2f} "
                    f"[{rr.optimizer}, {rr.gradient}, improved {rr.improved}]",
                    flush=True,
                )
            rows.append(row)

    try:
        from scipy import stats
    except ImportError:  # pragma: no cover
        stats = None
    summary = {}
    for name in names:
        mine = [r for r in rows if r["controller"] == name]
        summary[name] = {}
        for opt in ("adam", "lbfgs"):
            s = {}
            for key, se_key, src in (
                ("change_vs_equal_time_pso", "change_refined_vs_this_se", f"pso_eq_{opt}"),
                ("change_vs_pso_start", "change_vs_pso_start_se", opt),
            ):
                field = "change_refined_vs_this" if src.startswith("pso_eq") else key
                ch = np.asarray([r[src][field] for r in mine])
                se = np.asarray([r[src][se_key] for r in mine])
                entry = {
                    "median": float(np.median(ch)),
                    "mean": float(np.mean(ch)),
                    "min": float(np.min(ch)),
                    "max": float(np.max(ch)),
                    "n_lower": int(np.sum(ch < 0)),
                    "n_worse_beyond_se": int(np.sum(ch > se)),
                    "sign_flip_p_one_sided": sign_flip_p(ch),
                }
                if stats is not None and np.any(ch != 0):
                    entry["wilcoxon_p_one_sided"] = float(
                        stats.wilcoxon(ch, alternative="less", zero_method="zsplit").pvalue
                    )
                s[key] = entry
            walls = np.asarray([r[opt]["wall_s"] / r[f"pso_eq_{opt}"]["wall_s"] for r in mine])
            s["wall_ratio_refined_over_equal_time_pso_median"] = float(np.median(walls))
            s["optimizer_used"] = sorted({r[opt]["optimizer_used"] for r in mine})
            s["gradient_used"] = sorted({r[opt]["gradient"] for r in mine})
            summary[name][opt] = s
            e = s["change_vs_equal_time_pso"]
            print(
                f"{name} {opt}: vs equal-time PSO median {100 * e['median']:+.2f} % "
                f"(min {100 * e['min']:+.2f}, max {100 * e['max']:+.2f}; mean "
                f"{100 * e['mean']:+.2f}), lower in {e['n_lower']}/{len(mine)}, sign-flip p "
                f"{e['sign_flip_p_one_sided']:.3f}; vs its PSO start median "
                f"{100 * s['change_vs_pso_start']['median']:+.2f} %; wall ratio "
                f"{s['wall_ratio_refined_over_equal_time_pso_median']:.2f}"
            )
    total = time.perf_counter() - t_start
    print(f"total {total:.0f} s, load average at start {load}")
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        try:
            commit = subprocess.run(
                ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False
            ).stdout.strip()
        except OSError:  # pragma: no cover
            commit = ""
        with open(args.out, "w") as f:
            json.dump(
                {
                    "benchmark": "refine_walltime",
                    "settings": vars(args),
                    "dtype": "float32" if args.float32 else "float64",
                    "load_average_at_start": load,
                    "total_s": total,
                    "commit_base": commit,
                    "rows": rows,
                    "summary": summary,
                },
                f,
                indent=1,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
