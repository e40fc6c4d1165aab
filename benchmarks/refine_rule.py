"""When does refinement after PSO pay? The measurement behind `jf.Refine(when="auto")`.

For each problem (controller x plant x PSO budget) and seed `s` (scenario
`gaussian_noise(seed=s)`, key `PRNGKey(s)`), one `jf.tune` with the robust defaults (8
training, 8 validation, 16 held-out noise seeds; float64 finalists) runs PSO then
`Refine(n_steps, when="always")`. The auto rule's decision (`jf.optim.stages.converged`: PSO's
finalists agree within the validation noise floor) is computed on the same data, so one run
gives both what the rule would do and what refinement did:

- `accepted`: refinement beat its start on the validation seeds above the noise floor;
- `heldout_change`: relative change of the held-out cost, result vs PSO's finalist;
- `refine_s`: refinement's wall time (compile + run).

A rule is good when it skips the runs where refinement is not accepted (or does not help held
out) and keeps those where it is. Written to `docs/benchmarks/refine_rule.json`.

    python benchmarks/refine_rule.py [--seeds 3] [--t-final 2] [--steps 20]
        [--problems nftsm,na_smc,ndo_pid,ndo_erlsmc,pid3x3] [--out docs/benchmarks/refine_rule.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

#: name -> (controller, plant, per_joint, PSO particles, PSO iterations)
PROBLEMS = {
    "nftsm": ("ndo_nftsm", "finger", None, 20, 30),
    "na_smc": ("na_smc", "finger", None, 20, 30),
    "ndo_pid": ("ndo_pid", "finger", None, 20, 30),
    "ndo_erlsmc": ("ndo_erlsmc", "finger", None, 20, 30),
    "nftsm_short_pso": ("ndo_nftsm", "finger", None, 10, 5),
    "pid3x3": ("ndo_pid", "finger3", True, 20, 30),
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=3, help="PSO seeds per problem (default 3)")
    p.add_argument("--t-final", type=float, default=2.0, help="horizon, s (default 2)")
    p.add_argument("--steps", type=int, default=20, help="refinement steps (default 20)")
    p.add_argument("--problems", default=",".join(PROBLEMS), help="comma-separated names")
    p.add_argument("--out", default="docs/benchmarks/refine_rule.json", help="JSON output")
    args = p.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import jaxfinger as jf
    from jaxfinger.io import provenance
    from jaxfinger.optim.stages import StageContext, converged

    commit = _commit()  # the code this run measures (at its start)
    rows = []
    for name in args.problems.split(","):
        ctrl, plant, per_joint, n_p, n_it = PROBLEMS[name]
        for seed in range(args.seeds):
            problem = jf.Problem(
                plant,
                ctrl,
                jf.scenarios.gaussian_noise(seed=seed),
                config=jf.SimConfig(t_final=args.t_final),
                per_joint=per_joint,
            )
            t0 = time.perf_counter()
            res = jf.tune(
                problem,
                (jf.PSO(n_p, n_it), jf.Refine(n_steps=args.steps, when="always")),
                key=jax.random.PRNGKey(seed),
                run=jf.RunControl(progress=False),
            )
            wall = time.perf_counter() - t0
            # The rule's decision on the same data: the context the stage saw.
            ctx = StageContext(
                problem,
                res.training,
                _validation(problem, res),
                None,
                None,
                None,
                None,
                {"pso": res.stages["pso"]},
            )
            skip, facts = converged(ctx, res.stages["pso"].gains)
            rr = res.refine_result
            before, after = res.holdout["finalist"]["cost"], res.holdout["final"]["cost"]
            rows.append(
                {
                    "problem": name,
                    "controller": ctrl,
                    "plant": plant,
                    "dim": res.space.dim,
                    "pso": [n_p, n_it],
                    "seed": seed,
                    "rule_skips": bool(skip),
                    "spread": facts.get("spread"),
                    "floor": facts.get("floor"),
                    "accepted": bool(rr.improved),
                    "gradient": rr.gradient,
                    "heldout_before": before,
                    "heldout_after": after,
                    "heldout_change": after / before - 1.0,
                    "refine_s": rr.compile_time_s + rr.run_time_s,
                    "tune_s": wall,
                    "message": rr.message,
                }
            )
            r = rows[-1]
            print(
                f"{name} seed {seed}: rule {'skip' if skip else 'run '} "
                f"accepted {r['accepted']!s:5}"
                f" held-out {r['heldout_change']:+.1%} refine {r['refine_s']:.1f} s",
                flush=True,
            )
    skipped = [r for r in rows if r["rule_skips"]]
    kept = [r for r in rows if not r["rule_skips"]]
    summary = {
        "runs": len(rows),
        "accepted": sum(r["accepted"] for r in rows),
        "rule_skips": len(skipped),
        "skipped_but_accepted": sum(r["accepted"] for r in skipped),
        "kept_and_accepted": sum(r["accepted"] for r in kept),
        "refine_s_saved": float(sum(r["refine_s"] for r in skipped)),
        "refine_s_total": float(sum(r["refine_s"] for r in rows)),
        "median_heldout_change_skipped": float(np.median([r["heldout_change"] for r in skipped]))
        if skipped
        else None,
        "median_heldout_change_kept": float(np.median([r["heldout_change"] for r in kept]))
        if kept
        else None,
    }
    record = {
        "benchmark": "refine_rule",
        "command": " ".join([sys.executable, *sys.argv]),
        "commit": commit,
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "load_average": list(os.getloadavg()),
        },
        "settings": vars(args),
        "summary": summary,
        "rows": rows,
    }
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    provenance.atomic_write_json(args.out, record)
    print(json.dumps(summary, indent=1))
    return 0


def _commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        )
    except OSError:
        return None
    return out.stdout.strip() or None


def _validation(problem, res):
    """The validation evaluator `tune` refined against (same seeds and config)."""
    import jaxfinger as jf

    _, val, _ = jf.Seeds().batches(problem.plant, problem.scenario, refining=True)
    return None if val is None else problem.evaluator(val, config=res.training.config)


if __name__ == "__main__":
    sys.exit(main())
