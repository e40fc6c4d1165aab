"""A/B timing of candidate hot-path changes, interleaved in one process (the speed work).

The candidate changes live in a scratch copy of the package, each behind an environment toggle
read at trace time (`docs/benchmarks/speed_experiments.diff`, applied to a copy, never to the
package itself):

    JF_POW=explog     _math.safe_abs_pow as exp(a log|x|); ndo_nftsm shares one log between
                      sig(e')^gamma and sig(e')^(2-gamma)
    JF_STACK=1        integrators.rk4 on one raveled state vector (ravel_pytree)
    JF_STACK=2|3      variants: leaves stacked on a new axis / stages as a 4-trip fori_loop
    JF_HOIST=1        rollout: reference and disturbance precomputed before the scan
    JF_NO_D=1         rollout: skip the observer-truth `d` (qdd0) computation
    JF_UNROLL=n       rollout_cost_terms: lax.scan(..., unroll=n)
    NOCKPT=1          make_cost(..., checkpoint=False)

Each variant is traced and compiled in this process (the toggles are set before tracing), then
the compiled programs are called in turn for `--rounds` rounds; the minimum wall time and the
minimum process CPU time are reported (the machine is shared: CPU time with
`XLA_FLAGS=--xla_cpu_multi_thread_eigen=false` is the steadiest figure), with the largest
relative cost difference to the first variant.

    cp -r jaxfinger /tmp/scratch/ && (cd /tmp/scratch && git apply --directory=. \\
        /path/to/docs/benchmarks/speed_experiments.diff)
    PYTHONPATH=/tmp/scratch python benchmarks/speed_variants.py --particles 1024 \\
        base: E:JF_POW=explog S:JF_STACK=1 SE:JF_STACK=1,JF_POW=explog
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import numpy as np  # noqa: E402
import workload as W  # noqa: E402

TOGGLES = ("JF_POW", "JF_STACK", "JF_HOIST", "JF_NO_D", "JF_UNROLL", "NOCKPT")


def parse_variant(spec: str) -> tuple[str, dict]:
    """`"tag:K1=V1,K2=V2"` -> `(tag, {K1: V1, K2: V2})`."""
    tag, _, rest = spec.partition(":")
    env = dict(kv.split("=", 1) for kv in rest.split(",") if kv)
    unknown = set(env) - set(TOGGLES)
    if unknown:
        raise SystemExit(f"unknown toggles {sorted(unknown)}; known: {TOGGLES}")
    return tag, env


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("variants", nargs="+", help="tag:TOGGLE=value,... (first = reference)")
    ap.add_argument("--particles", type=int, default=1024)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--t-final", type=float, default=W.T_FINAL)
    args = ap.parse_args(argv)
    print(f"jaxfinger from {W.jf.__file__}; XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
    compiled = {}
    for spec in args.variants:
        tag, env = parse_variant(spec)
        for k in TOGGLES:
            os.environ.pop(k, None)
        os.environ.update(env)
        wl = W.make(args.t_final, checkpoint=not env.get("NOCKPT"))
        sw = W.swarm(wl, args.particles)
        fn, compile_s = W.compile_jitted(jax.vmap(wl.cost), sw)
        compiled[tag] = (fn, sw, compile_s, np.asarray(fn(sw)))
    wall = {t: [] for t in compiled}
    cpu = {t: [] for t in compiled}
    for _ in range(args.rounds):
        for tag, (fn, sw, _, _) in compiled.items():
            t0, c0 = time.perf_counter(), time.process_time()
            W.block(fn(sw))
            wall[tag].append(time.perf_counter() - t0)
            cpu[tag].append(time.process_time() - c0)
    ref_tag = next(iter(compiled))
    ref_out = compiled[ref_tag][3]
    out = {}
    for tag in compiled:
        w, c = min(wall[tag]), min(cpu[tag])
        rel = float(np.max(np.abs(compiled[tag][3] / ref_out - 1)))
        out[tag] = {
            "wall_min_s": w,
            "wall_median_s": statistics.median(wall[tag]),
            "cpu_min_s": c,
            "speedup_wall": min(wall[ref_tag]) / w,
            "speedup_cpu": min(cpu[ref_tag]) / c,
            "compile_s": compiled[tag][2],
            "max_rel_cost_diff": rel,
        }
        print(
            f"{tag:14s} n={args.particles}  wall {w * 1e3:9.2f} ms  cpu {c * 1e3:9.2f} ms  "
            f"x{out[tag]['speedup_cpu']:5.2f} (cpu)  {args.particles / w:8.0f} rollouts/s  "
            f"compile {compiled[tag][2]:.2f} s  max rel cost diff {rel:.1e}"
        )
    return out


if __name__ == "__main__":
    main()
