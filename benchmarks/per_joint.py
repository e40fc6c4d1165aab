"""Per-joint gains on finger3: PSO alone vs PSO + gradient refinement at equal wall time (issue 14).

Problem: `jf.plants.finger3()` (3 joints), NDO-NFTSM with the boundary-layer preset
(`phi = 0.01`, `jf.tuning.boundary_layer_gains`), `beta, k1, K` tuned per joint
(`search_space(ctrl, per_joint=3)`: 9 numbers), eq. (38) cost on `gaussian_noise`, robust
training on `--noise-seeds` noise seeds, held-out cost on `--holdout-seeds` seeds of a separate
key stream (never used in tuning).

Arms, for each PSO key `s` (the same training/held-out seeds for every `s`):

- "pso+refine": `jf.tune(..., n_iterations=I, refine_steps=R)`;
- "pso alone": `jf.tune(..., n_iterations=I_pso, refine_steps=0)`, with `I_pso` the iteration
  count whose measured (warm, compiled) wall time matches the refine arm's: `I_pso = I +
  round(t_refinement / t_iteration)` from a timed warm-up of both arms on a throw-away key.
  With `--match-each-key`, `I_pso` is recomputed for each key from that key's own refine-arm
  wall time (the refinement's cost varies with its line searches and the load). Prefer it:
  with `gradient="auto"` the timed throw-away key can take another gradient path than the
  compiled one, so its "warm" time can include compilation (2026-12-17: 31.8 s timed against
  12-16 s per key, docs/tuning.md "Per-joint NFTSM after the finger3 speed-up").

Wall times of every run are recorded (compile excluded: every program is compiled in the
warm-up), so the equal-time claim can be checked in the JSON. Statistic: relative held-out
change `(alone - refined) / alone` per key; medians, min/max; paired sign test and Wilcoxon
signed-rank test (scipy) on the held-out costs.

    python benchmarks/per_joint.py [--seeds 5] [--particles 10] [--iterations 6]
        [--refine-steps 6] [--t-final 1] [--noise-seeds 4] [--validation-seeds 4]
        [--holdout-seeds 8] [--controller ndo_nftsm] [--x64]
        [--gains k1,K,...] [--bounds k2=40:4000,...] [--optimizer adam|lbfgs]
        [--learning-rate LR] [--gradient auto|autodiff|smoothed] [--cache-dir DIR]
        [--match-each-key]
        [--out docs/benchmarks/per_joint.json]

Without `--gains`/`--bounds`/`--optimizer`/`--learning-rate` the problem is the original one
(every declared gain of the controller per joint, `jf.tune`'s default refinement):
`python benchmarks/per_joint.py --x64` runs the problem and settings of
`docs/benchmarks/per_joint.json` (the PSO-alone iteration count is measured, so it follows the
load).
`--gains` picks the tuned gains (each per joint); `--bounds name=lo:hi` gives a box (log-scaled)
to a gain without a declared range (or overrides one); `--cache-dir` turns on JAX's persistent
compilation cache there (compilation only: it changes no number, only the warm-up time).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time


def sign_test(diffs) -> float:
    """Two-sided exact sign test p-value of paired differences (zeros dropped)."""
    pos = sum(d > 0 for d in diffs)
    neg = sum(d < 0 for d in diffs)
    n = pos + neg
    if n == 0:
        return 1.0
    k = min(pos, neg)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2 * tail)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=5, help="PSO keys 0..N-1, one pair of arms each")
    p.add_argument("--particles", type=int, default=10, help="swarm size")
    p.add_argument(
        "--iterations",
        type=int,
        default=6,
        help="PSO iterations of the refine arm (PSO alone gets more)",
    )
    p.add_argument("--refine-steps", type=int, default=6, help="refinement steps")
    p.add_argument("--t-final", type=float, default=1.0, help="horizon of each rollout (s)")
    p.add_argument("--noise-seeds", type=int, default=4, help="training noise seeds")
    p.add_argument(
        "--validation-seeds", type=int, default=4, help="seeds that accept refinement iterates"
    )
    p.add_argument(
        "--holdout-seeds", type=int, default=8, help="held-out seeds, never used in tuning"
    )
    p.add_argument("--controller", default="ndo_nftsm")
    p.add_argument("--gradient", default="auto", choices=("auto", "autodiff", "smoothed"))
    p.add_argument("--gains", default=None, help="comma-separated gains, each tuned per joint")
    p.add_argument(
        "--bounds", default=None, help="comma-separated name=lower:upper boxes (log-scaled)"
    )
    p.add_argument("--optimizer", default=None, choices=("adam", "lbfgs"))
    p.add_argument("--learning-rate", type=float, default=None)
    p.add_argument("--cache-dir", default=None, help="JAX persistent compilation cache folder")
    p.add_argument("--x64", action="store_true", help="float64 (one program for every cost)")
    p.add_argument(
        "--match-each-key",
        action="store_true",
        help="give PSO alone, per key, the iterations that fit that key's refine-arm wall time",
    )
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)

    import jax

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    if args.cache_dir:
        os.makedirs(args.cache_dir, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", args.cache_dir)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    import numpy as np

    import jaxfinger as jf
    from jaxfinger import tuning

    plant = jf.plants.finger3()
    ctrl = jf.controllers.get(args.controller)
    n = jf.plants.n_joints(plant)
    bounds = {}
    try:
        for item in (args.bounds or "").split(","):
            if item.strip():
                name, _, box = item.partition("=")
                lo, _, hi = box.partition(":")
                bounds[name.strip()] = (float(lo), float(hi))
    except ValueError:
        p.error(f"--bounds must be name=lower:upper[,name=lower:upper...], got {args.bounds!r}")
    names = None if args.gains is None else [g.strip() for g in args.gains.split(",") if g.strip()]
    try:
        if names is None and not bounds:
            space = tuning.search_space(ctrl, per_joint=n)  # the original problem
        else:
            space = tuning.search_space(
                ctrl,
                names=names,
                bounds=bounds or None,
                log={b: True for b in bounds},
                per_joint=n,
            )
    except ValueError as exc:
        p.error(str(exc))
    base = tuning.boundary_layer_gains(ctrl) if "phi" in ctrl.default_gains._fields else None
    scenario = jf.scenarios.gaussian_noise(seed=0)
    common = dict(
        space=space,
        base_gains=base,
        n_particles=args.particles,
        noise_seeds=args.noise_seeds,
        holdout_seeds=args.holdout_seeds,
        t_final=args.t_final,
    )

    def run(seed, iterations, refine_steps):
        kw = dict(common)
        if refine_steps > 0:
            kw.update(validation_seeds=args.validation_seeds, gradient=args.gradient)
            if args.optimizer is not None:
                kw.update(optimizer=args.optimizer)
            if args.learning_rate is not None:
                kw.update(learning_rate=args.learning_rate)
        t0 = time.perf_counter()
        res = jf.tune(
            plant,
            ctrl,
            scenario,
            key=jax.random.PRNGKey(seed),
            n_iterations=iterations,
            refine_steps=refine_steps,
            **kw,
        )
        return res, time.perf_counter() - t0

    def load():
        return os.getloadavg()[0]

    print(f"per-joint space: {space.dim} numbers {space.names}; load {load():.2f}", flush=True)
    # Warm-up on a throw-away key: compile every program, then time both arms warm.
    t0 = time.perf_counter()
    run(10_000, args.iterations, args.refine_steps)
    run(10_000, args.iterations, 0)
    compile_s = time.perf_counter() - t0
    res_r, t_r = run(10_001, args.iterations, args.refine_steps)
    res_p, t_p = run(10_001, args.iterations, 0)
    per_iter = res_p.pso_result.run_time_s / args.iterations
    extra = max(0, round((t_r - t_p) / per_iter))
    iters_alone = args.iterations + extra
    print(
        f"warm-up {compile_s:.0f} s; warm: pso+refine {t_r:.1f} s, pso {t_p:.1f} s "
        f"({per_iter:.2f} s/iteration) -> PSO alone gets {iters_alone} iterations; "
        f"load {load():.2f}",
        flush=True,
    )

    rows = []
    for seed in range(args.seeds):
        a, ta = run(seed, args.iterations, args.refine_steps)
        iters_key = iters_alone
        if args.match_each_key:  # this key's refine-arm time, not the warm-up's
            iters_key = args.iterations + max(0, round((ta - t_p) / per_iter))
        b, tb = run(seed, iters_key, 0)
        row = {
            "seed": seed,
            "refined": {
                "holdout": a.cost_holdout,
                "holdout_se": a.cost_holdout_se,
                "holdout_before_refine": a.holdout["finalist"]["cost"],
                "train": a.cost.train,
                "wall_s": ta,
                "selected": a.selected,
                "gradient": a.refine_result.gradient,
                "refine_message": a.refine_result.message,
                "refine_steps_run": int(a.refine_result.n_steps_run),
                "gains": jf.controllers.gains_to_dict(a.gains),
            },
            "alone": {
                "holdout": b.cost_holdout,
                "holdout_se": b.cost_holdout_se,
                "train": b.cost.train,
                "wall_s": tb,
                "selected": b.selected,
                "iterations": iters_key,
                "gains": jf.controllers.gains_to_dict(b.gains),
            },
            "load": load(),
        }
        row["relative_holdout_gain"] = (b.cost_holdout - a.cost_holdout) / b.cost_holdout
        rows.append(row)
        print(
            f"seed {seed}: held-out pso+refine {a.cost_holdout:.5g} ± {a.cost_holdout_se:.2g} "
            f"({ta:.1f} s, {a.refine_result.gradient}) vs pso alone {b.cost_holdout:.5g} ± "
            f"{b.cost_holdout_se:.2g} ({tb:.1f} s): {100 * row['relative_holdout_gain']:+.1f} %"
            f"; load {row['load']:.2f}",
            flush=True,
        )

    gain = np.asarray([r["relative_holdout_gain"] for r in rows])
    ha = np.asarray([r["refined"]["holdout"] for r in rows])
    hb = np.asarray([r["alone"]["holdout"] for r in rows])
    wa = np.asarray([r["refined"]["wall_s"] for r in rows])
    wb = np.asarray([r["alone"]["wall_s"] for r in rows])
    try:
        from scipy.stats import wilcoxon

        p_wilcoxon = float(wilcoxon(hb, ha).pvalue)
    except Exception:  # scipy missing, or all differences zero
        p_wilcoxon = float("nan")
    summary = {
        "median_holdout_refined": float(np.median(ha)),
        "median_holdout_alone": float(np.median(hb)),
        "median_relative_gain": float(np.median(gain)),
        "min_relative_gain": float(gain.min()),
        "max_relative_gain": float(gain.max()),
        "refined_better": int((ha < hb).sum()),
        "n": len(rows),
        "sign_test_p": sign_test(hb - ha),
        "wilcoxon_p": p_wilcoxon,
        "median_wall_refined_s": float(np.median(wa)),
        "median_wall_alone_s": float(np.median(wb)),
        "goal": ">= 10 % held-out (issue 14)",
        "goal_met": bool(np.median(gain) >= 0.10),
    }
    print(
        f"median held-out: pso+refine {summary['median_holdout_refined']:.5g}, pso alone "
        f"{summary['median_holdout_alone']:.5g}; relative gain median "
        f"{100 * summary['median_relative_gain']:+.1f} % (min {100 * gain.min():+.1f}, max "
        f"{100 * gain.max():+.1f}); refined better in {summary['refined_better']}/{len(rows)}; "
        f"sign test p={summary['sign_test_p']:.3g}, Wilcoxon p={p_wilcoxon:.3g}; median wall "
        f"{summary['median_wall_refined_s']:.1f} s vs {summary['median_wall_alone_s']:.1f} s",
        flush=True,
    )
    record = {
        "benchmark": "per_joint",
        "problem": {
            "plant": "finger3",
            "controller": ctrl.name,
            "base_gains": jf.controllers.gains_to_dict(
                ctrl.default_gains if base is None else base
            ),
            "space": space.as_dict(),
            "n_tuned": space.dim,
            "scenario": "gaussian_noise(seed=0)",
            "objective": "paper (eq. 38)",
        },
        "settings": {
            **{k: v for k, v in vars(args).items() if k != "out"},
            "iterations_alone": iters_alone,
            "x64": bool(jax.config.jax_enable_x64),
        },
        "warmup": {
            "compile_s": compile_s,
            "wall_refined_s": t_r,
            "wall_alone_at_same_iterations_s": t_p,
            "pso_s_per_iteration": per_iter,
        },
        "runs": rows,
        "summary": summary,
        "machine": {"cpus": os.cpu_count(), "load_end": load(), "argv": sys.argv},
    }
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            json.dump(record, f, indent=1, default=float)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
