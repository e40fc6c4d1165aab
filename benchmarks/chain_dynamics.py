"""finger3 rollout cost: the entry-by-entry chain dynamics against an earlier checkout.

Times the eq. (38) cost of one `finger3()` rollout (NDO-PID, `gaussian_noise`, float64, 8 RK4
substeps per 1 ms control period) and of a 4-seed robust batch, warm (compile excluded), in a
subprocess per checkout: this one and, with `--base PATH`, another (e.g. a `git worktree` of
the commit before the change), alternating, so both see the same machine load.

    git worktree add /tmp/base <commit>
    python benchmarks/chain_dynamics.py --base /tmp/base [--t-final 1] [--repeats 5] [--rounds 2]
        [--out docs/benchmarks/chain_dynamics.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import sys, time, json, statistics
sys.path.insert(0, sys.argv[1])
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import jaxfinger as jf
from jaxfinger import tuning
from jaxfinger.optim import holdout
t_final, repeats = float(sys.argv[2]), int(sys.argv[3])
plant, ctrl = jf.plants.finger3(), jf.controllers.get("ndo_pid")
space = tuning.search_space(ctrl, names=["kp", "K"])
x = jnp.asarray(tuning.from_gains(space, ctrl.default_gains))
out = {"jaxfinger": jf.__file__}
for b in (1, 4):
    batch = holdout.training_batch(plant, jf.scenarios.gaussian_noise(seed=0), b)
    prob = tuning.make_objective(plant, ctrl, batch, space, t_final=t_final)
    f = jax.jit(prob.fitness)
    t0 = time.perf_counter(); value = float(f(x, prob.data)); compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter(); jax.block_until_ready(f(x, prob.data))
        times.append(time.perf_counter() - t0)
    out[f"batch{b}"] = {"median_s": statistics.median(times), "min_s": min(times),
                        "first_call_s": compile_s, "cost": value}
print(json.dumps(out))
"""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", default=None, help="another checkout to compare against")
    p.add_argument("--t-final", type=float, default=1.0)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    repos = {"this": here} | ({"base": os.path.abspath(args.base)} if args.base else {})
    runs = {name: [] for name in repos}
    for r in range(args.rounds):
        for name, path in repos.items():
            res = subprocess.run(
                [sys.executable, "-c", CHILD, path, str(args.t_final), str(args.repeats)],
                capture_output=True, text=True, check=True,
            )  # fmt: skip
            row = json.loads(res.stdout.strip().splitlines()[-1])
            row["load"] = os.getloadavg()[0]
            runs[name].append(row)
            print(
                f"round {r} {name:4s}: 1 rollout {row['batch1']['median_s'] * 1e3:7.1f} ms, "
                f"4-seed batch {row['batch4']['median_s'] * 1e3:7.1f} ms "
                f"(cost {row['batch1']['cost']:.15g}; load {row['load']:.1f})",
                flush=True,
            )
    summary = {}
    if "base" in runs:
        for b in ("batch1", "batch4"):
            this = min(x[b]["median_s"] for x in runs["this"])
            base = min(x[b]["median_s"] for x in runs["base"])
            summary[b] = {"this_s": this, "base_s": base, "speedup": base / this}
            print(f"{b}: {base * 1e3:.1f} ms -> {this * 1e3:.1f} ms ({base / this:.1f}x)")
    out = {
        "benchmark": "chain_dynamics",
        "command": "python benchmarks/chain_dynamics.py " + " ".join(argv or sys.argv[1:]),
        "settings": vars(args),
        "runs": runs,
        "summary": summary,
    }
    if args.out:
        from jaxfinger.io.provenance import atomic_write_json

        atomic_write_json(args.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
