"""Where the Jacobian's time goes: one residual and one `jax.jacfwd` Jacobian of the fit, timed
under jaxfinger's XLA:CPU defaults and with a larger small-while-loop threshold.

The speed benchmark (`benchmarks/identification.py`) measures a forward-mode Jacobian of
`finger3` (24 tangents) at about 40-50 residual evaluations. This script times both in fresh
processes (XLA reads its options once per process) for each `XLA_FLAGS` setting: jaxfinger's
defaults (`xla_cpu_small_while_loop_byte_threshold=20000`) and the same with a threshold of
`--threshold` bytes, so the loop of the tangent rollout stays on XLA's single-kernel path.

    python benchmarks/identification_xla.py [--plant finger3] [--t-final 4]
        [--threshold 10000000] [--out docs/benchmarks/identification_xla.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

FLAGS = (
    "--xla_backend_extra_options=xla_cpu_use_multi_output_fusion,"
    "xla_cpu_small_while_loop_byte_threshold={}"
)


def child(plant_name: str, t_final: float) -> None:
    """Run in the child: print the JSON of `identification.profile` for this process's flags."""
    import jax

    jax.config.update("jax_enable_x64", True)
    sys.path.insert(0, os.path.dirname(__file__))
    import identification as bench

    import jaxfinger as jf

    plant = jf.plants.get(plant_name)
    free = tuple(bench.FACTORS)
    _, t, tau, q = bench.experiment(plant, t_final, free)
    rec = bench.noisy(t, tau, q, 0)
    sub = jf.stability.recommended_substeps(plant, 1e-3, "rk4", False)
    out = bench.profile(plant, rec, free, sub, 500)
    print("RESULT " + json.dumps(out["single"]))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--plant", default="finger3")
    p.add_argument("--t-final", type=float, default=4.0)
    p.add_argument("--threshold", type=int, default=10_000_000)
    p.add_argument("--out", default="docs/benchmarks/identification_xla.json")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        child(args.plant, args.t_final)
        return 0
    from jaxfinger.io import provenance

    record = {"plant": args.plant, "t_final_s": args.t_final, "runs": {}}
    for label, threshold in (("defaults", 20000), ("large_threshold", args.threshold)):
        ncpu = len(os.sched_getaffinity(0))
        env = dict(os.environ, XLA_FLAGS=f"{FLAGS.format(threshold)} "
                   f"--xla_force_host_platform_device_count={ncpu}")  # fmt: skip
        load = os.getloadavg()
        cmd = [sys.executable, __file__, "--child", "--plant", args.plant,
               "--t-final", str(args.t_final)]  # fmt: skip
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
        line = [s for s in done.stdout.splitlines() if s.startswith("RESULT ")][-1]
        run = json.loads(line[len("RESULT ") :])
        run["xla_flags"] = env["XLA_FLAGS"]
        run["load_before"] = [round(x, 2) for x in load]
        run["load_after"] = [round(x, 2) for x in os.getloadavg()]
        record["runs"][label] = run
        print(label, json.dumps(run))
    d, big = record["runs"]["defaults"], record["runs"]["large_threshold"]
    record["jacobian_speedup"] = d["jacobian_s"] / big["jacobian_s"]
    record["residual_speedup"] = d["residual_s"] / big["residual_s"]
    record["environment"] = provenance.environment()
    record["command"] = ["python", "benchmarks/identification_xla.py", *(argv or sys.argv[1:])]
    provenance.atomic_write_json(args.out, record)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
