"""How long a user waits: first calls, cold and warm, and the batch path's throughput.

    python benchmarks/first_call.py [--out docs/benchmarks/first_call.json] [--repeats 2]
    python benchmarks/first_call.py --smoke        # seconds; a 0.2-s horizon, one repeat

1. Each step below runs in a fresh Python process (float32, jaxfinger's defaults), timed from
   inside the process; the wall of the whole process (interpreter start included) is recorded
   too. "cold": an empty compilation-cache folder of its own (`JAXFINGER_CACHE_DIR`); "warm":
   a second process on the same folder (the persistent compilation cache, on by default).
   - `import`: `import jaxfinger` (instant: lazy), then `import jax`;
   - `simulate`: the first `jf.simulate` of 6 s (finger, ndo_nftsm, gaussian_noise);
   - `value_and_grad`: the first `jax.value_and_grad(cost)(gains)` of the 6-s `jf.make_cost`;
   - `tune`: the default `jf.tune(jf.Problem("finger", "ndo_nftsm", gaussian_noise(seed=0)),
     key=PRNGKey(0))` (docs/tuning.md: PSO 20 x 30 on 8 training seeds, refinement when it
     pays, 16 held-out seeds, 6 s), to its first progress line (the first PSO iteration, from
     `RunControl(callback=...)`) and to its end;
   - `sweep`: a 10 x 10 `jf.sweep` (gains.K x scenario.inertia_scale, 6 s, mse).
   Goals (issue "Fast where a user waits"): warm first simulate < 1 s, warm default tune to its
   first progress line < 2 s.
2. Batch throughput in this process (6-s reference workload, `benchmarks/workload.py`):
   `jf.evaluate(cost, swarm)` (every local device) against `jax.jit(jax.vmap(cost))` (one
   device) and Numba `prange` (`baselines.numba_parallel`, when installed) at 20 and 4096
   particles, rollouts/s from the minimum of repeated calls after compilation.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
STEPS = ("import", "simulate", "value_and_grad", "tune", "sweep")


def _child(step: str, t_final: float) -> dict:
    """One measurement in this (fresh) process; returns seconds."""
    t0 = time.perf_counter()
    import jaxfinger as jf

    out = {"import_jaxfinger_s": time.perf_counter() - t0}
    t1 = time.perf_counter()
    import jax

    out["import_jax_s"] = time.perf_counter() - t1
    plant, ctrl = jf.plants.finger(), jf.controllers.get("ndo_nftsm")
    scen = jf.scenarios.gaussian_noise(seed=0)
    t1 = time.perf_counter()
    if step == "simulate":
        traj = jf.simulate(plant, ctrl, ctrl.default_gains, scen, t_final=t_final)
        jax.block_until_ready(traj)
    elif step == "value_and_grad":
        cost = jf.make_cost(plant, ctrl, scen, t_final=t_final)
        jax.block_until_ready(jax.value_and_grad(cost)(ctrl.default_gains))
    elif step == "tune":
        seen = {}

        def callback(stage, count):
            seen.setdefault("first_progress_s", time.perf_counter() - t1)

        problem = jf.Problem(plant, ctrl, scen, config=jf.SimConfig(t_final=t_final))
        run = jf.RunControl(progress=False, callback=callback)
        res = jf.tune(problem, key=jax.random.PRNGKey(0), run=run)
        out.update(seen, holdout_cost=float(res.cost.holdout))
    elif step == "sweep":
        res = jf.sweep(
            ["gains.K=log:5:500:10", "scenario.inertia_scale=lin:0.8:1.2:10"],
            "ndo_nftsm",
            scenario=scen,
            config=jf.SimConfig(t_final=t_final),
            metrics=("mse",),
        )
        out["rows"] = len(res)
    out["call_s"] = time.perf_counter() - t1
    out["total_s"] = time.perf_counter() - t0
    out["cache"] = jf.compile_cache.status()["folder"] is not None
    return out


def _run_child(step: str, folder: str, t_final: float) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_ENABLE_X64", "XLA_FLAGS")}
    env = {k: v for k, v in env.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    env.pop("JAXFINGER_NO_CACHE", None)
    env["JAXFINGER_CACHE_DIR"] = folder
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).strip(os.pathsep)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, __file__, "--child", step, "--t-final", str(t_final)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=1200,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"{step} child failed: {proc.stderr[-2000:]}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["process_s"] = time.perf_counter() - t0
    return out


def first_calls(t_final: float, repeats: int, steps=STEPS) -> dict:
    result = {}
    for step in steps:
        rows = {"cold": [], "warm": []}
        for _ in range(repeats):
            folder = tempfile.mkdtemp(prefix="jaxfinger-first-call-")
            try:
                for kind in ("cold", "warm"):
                    rows[kind].append(_run_child(step, folder, t_final))
                    print(step, kind, json.dumps(rows[kind][-1]), flush=True)
            finally:
                shutil.rmtree(folder, ignore_errors=True)
        result[step] = rows
    return result


def _summary(result: dict) -> dict:
    def best(step, kind, key):
        values = [r[key] for r in result[step][kind] if key in r]
        return min(values) if values else None

    def pair(step, key):
        return {k: best(step, k, key) if step in result else None for k in ("cold", "warm")}

    out = {}
    for step in result:
        key = "import_jaxfinger_s" if step == "import" else "call_s"
        out[step] = {kind: best(step, kind, key) for kind in ("cold", "warm")}
    out["import_jax"] = pair("import", "import_jax_s")
    out["tune_first_progress"] = pair("tune", "first_progress_s")
    warm_simulate, warm_tune = (
        pair("simulate", "call_s")["warm"],
        out["tune_first_progress"]["warm"],
    )
    out["goals"] = {  # measured after `import jax` (its own time is import_jax)
        "warm_simulate_below_1s": None if warm_simulate is None else warm_simulate < 1.0,
        "warm_tune_first_progress_below_2s": None if warm_tune is None else warm_tune < 2.0,
    }
    return out


def batch_throughput(t_final: float, sizes=(20, 4096), repeats: int = 3) -> dict:
    sys.path.insert(0, str(HERE))
    import baselines
    import jax
    import workload as W

    import jaxfinger as jf

    wl = W.make(t_final=t_final)
    one_device = jax.jit(jax.vmap(wl.cost.cost, (0, None, None)))
    prob = baselines.problem(wl) if baselines.numba_available() else None
    out = {"devices": jax.local_device_count(), "t_final_s": t_final, "sizes": {}}
    for n in sizes:
        gains = W.swarm(wl, n)
        row = {}
        ours = lambda g: jf.evaluate(wl.cost, g)  # noqa: E731
        plain = lambda g: one_device(g, wl.plant, wl.scenario)  # noqa: E731
        W.block(ours(gains)), W.block(plain(gains))  # compile
        np_ours, np_plain = W.block(ours(gains)), W.block(plain(gains))
        row["same_bits"] = bool((jax.numpy.asarray(np_ours) == np_plain).all())
        for name, fn in (("evaluate", ours), ("jit_vmap_one_device", plain)):
            t = W.time_call(fn, gains, repeats=repeats, min_time=1.0)
            row[name] = {**t, "rollouts_per_s": n / t["min_s"]}
        if prob is not None:
            matrix = baselines.gains_matrix(prob, W.tuned_matrix(gains))
            baselines.numba_parallel(prob, matrix[:2])  # compile
            t = W.time_call(lambda m: baselines.numba_parallel(prob, m), matrix, repeats=repeats)
            row["numba_parallel"] = {**t, "rollouts_per_s": n / t["min_s"]}
            row["evaluate_over_numba"] = (
                row["evaluate"]["rollouts_per_s"] / row["numba_parallel"]["rollouts_per_s"]
            )
        row["evaluate_over_jit_vmap"] = (
            row["evaluate"]["rollouts_per_s"] / row["jit_vmap_one_device"]["rollouts_per_s"]
        )
        print(n, json.dumps(row), flush=True)
        out["sizes"][str(n)] = row
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--out", default=str(ROOT / "docs" / "benchmarks" / "first_call.json"))
    p.add_argument("--repeats", type=int, default=2, help="cold/warm pairs per step")
    p.add_argument("--t-final", type=float, default=6.0, help="horizon, s")
    p.add_argument("--smoke", action="store_true", help="0.2-s horizon, one repeat, small sizes")
    p.add_argument("--steps", default=",".join(STEPS), help="comma-separated subset of steps")
    p.add_argument("--skip-throughput", action="store_true")
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child, args.t_final)))
        return None
    if args.smoke:
        args.t_final, args.repeats = 0.2, 1
    record = {"uptime_before": os.popen("uptime").read().strip(), "t_final_s": args.t_final}
    steps = tuple(x for x in args.steps.split(",") if x)  # "": the throughput alone
    if not set(steps) <= set(STEPS):
        p.error(f"--steps must be a subset of {','.join(STEPS)}")
    record["first_calls"] = first_calls(args.t_final, args.repeats, steps)
    record["summary"] = _summary(record["first_calls"])
    print(json.dumps(record["summary"]), flush=True)
    record["uptime_mid"] = os.popen("uptime").read().strip()
    if not args.skip_throughput:
        sizes = (20, 64) if args.smoke else (20, 4096)
        record["batch_throughput"] = batch_throughput(args.t_final, sizes)
    record["uptime_after"] = os.popen("uptime").read().strip()
    from jaxfinger.io import provenance

    record["environment"] = provenance.environment()
    record["command"] = [sys.executable, *sys.argv]
    provenance.atomic_write_json(args.out, record)
    print(f"wrote {args.out}")
    return record


if __name__ == "__main__":
    main()
