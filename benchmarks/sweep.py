"""Benchmarks of `jf.sweep` against the goals of issue 10; writes docs/benchmarks/sweep.json.

    python benchmarks/sweep.py [--out docs/benchmarks/sweep.json] [--stream-n 1000000]

1. A 100 x 100 map of 6-s rollouts (10,000 rollouts, ndo_nftsm, observer gain K x inertia
   scale 0.8-1.2 (two substeps: the lightest plant needs them), and K x noise level (one
   substep), scenario gaussian_noise) in a default (float32) process: wall time of the first call
   (compilation included) and of a second call with new values (compiled program reused).
   Goal: < 2 s after compilation on 2 CPU cores.
2. A streamed sweep of `--stream-n` rollouts (random sample of K x noise level, 0.1-s horizon
   so it fits a benchmark run: the memory of the cost path does not grow with the horizon),
   chunks of 8192, to a folder; killed with SIGKILL after a few chunks, then resumed: the chunks
   lost, and the peak resident memory (ru_maxrss) of the resumed process. Goal: < 2 GB, at most
   one chunk lost.
3. Compile time of a sweep with two static axes of 3 values each (config.dt x config.substeps,
   9 programs, 6-s horizon, one data point each), in a fresh process. Goal: < 15 s.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _child(kind: str, folder: str, n: int) -> None:
    import jaxfinger as jf

    if kind == "stream":
        res = jf.sweep(
            ["gains.K=log:5:500:2", "scenario.noise_std=lin:0:0.3:2"],
            "ndo_nftsm",
            scenario=jf.scenarios.gaussian_noise(),
            config=jf.SimConfig(t_final=0.1),
            metrics=("mse",),
            sample="random",
            n=n,
            chunk_size=8192,
            out=folder,
            resume=os.path.exists(os.path.join(folder, "spec.json")),
        )
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(json.dumps({"rows": len(res), "maxrss_kib": rss}))
    elif kind == "compile":
        t0 = time.perf_counter()
        res = jf.sweep(
            ["config.dt=0.001,0.002,0.005", "config.substeps=2,3,4"],
            "ndo_nftsm",
            config=jf.SimConfig(t_final=6.0),
            metrics=("mse",),
        )
        wall = time.perf_counter() - t0
        print(json.dumps({"programs": res.n_programs, "wall_s": wall, "rows": len(res)}))


def _run_child(kind: str, folder: str, n: int) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--child", kind, folder, str(n)],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _raw_cost_path(jf, scen) -> float:
    """Seconds for 10,000 rollouts of the bare cost path (compiled first), for comparison."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    ctrl, plant = jf.controllers.get("ndo_nftsm"), jf.plants.finger()
    cost = jf.make_cost(ctrl, jf.SimConfig(t_final=6.0).resolve(plant), jf.Objective("mse"))
    f = jax.jit(jax.vmap(cost, (0, None, None)))
    base = {k: jnp.full(2500, v, jnp.float32) for k, v in ctrl.default_gains._asdict().items()}

    def gains(scale):
        k = jnp.asarray(np.geomspace(5, 500, 2500) * scale, jnp.float32)
        return ctrl.gains_type(**base)._replace(K=k)

    f(gains(1.0), plant, scen).block_until_ready()
    t0 = time.perf_counter()
    for i in range(4):
        f(gains(1.2 + 1e-3 * i), plant, scen).block_until_ready()
    return time.perf_counter() - t0


def bench_map() -> dict:
    import jaxfinger as jf

    kwargs = dict(
        scenario=jf.scenarios.gaussian_noise(),
        config=jf.SimConfig(t_final=6.0),
        metrics=("mse",),
        chunk_size=2500,
    )
    t0 = time.perf_counter()
    first = jf.sweep(
        ["gains.K=log:5:500:100", "scenario.inertia_scale=lin:0.8:1.2:100"], "ndo_nftsm", **kwargs
    )
    t1 = time.perf_counter()
    second = jf.sweep(
        ["gains.K=log:6:600:100", "scenario.inertia_scale=lin:0.8:1.2:100"], "ndo_nftsm", **kwargs
    )
    t2 = time.perf_counter()
    # The same size at the nominal inertia: one substep instead of two.
    axes1 = ["gains.K=log:5:500:100", "scenario.noise_std=lin:0:0.3:100"]
    jf.sweep(axes1, "ndo_nftsm", **kwargs)
    t3 = time.perf_counter()
    third = jf.sweep(["gains.K=log:6:600:100", "scenario.noise_std=lin:0:0.3:100"], "ndo_nftsm",
                     **kwargs)  # fmt: skip
    t4 = time.perf_counter()
    raw = _raw_cost_path(jf, kwargs["scenario"])
    return {
        "raw_cost_path_10000_s": round(raw, 3),
        "raw_cost_path_note": "jax.jit(jax.vmap(make_cost(ndo_nftsm, 6 s, mse))) over 4 x 2500 "
        "gains, one shared scenario: the simulator's own speed on this machine now",
        "K_x_noise_std_after_compilation_s": round(t4 - t3, 3),
        "K_x_noise_std_substeps": sorted({int(s) for s in third["substeps"]}),
        "rollouts": len(second),
        "t_final_s": 6.0,
        "substeps": sorted({int(s) for s in second["substeps"]}),
        "first_call_incl_compile_s": round(t1 - t0, 3),
        "after_compilation_s": round(t2 - t1, 3),
        "rollouts_per_s": round(len(second) / (t2 - t1), 1),
        "goal_s": 2.0,
        "met": (t2 - t1) < 2.0,
        "diverged": int(first["diverged"].sum() + second["diverged"].sum()),
    }


def bench_stream(n: int) -> dict:
    folder = tempfile.mkdtemp(prefix="jaxfinger-sweep-bench-")
    try:
        chunks = os.path.join(folder, "chunks")
        proc = subprocess.Popen(
            [sys.executable, __file__, "--child", "stream", folder, str(n)],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        while proc.poll() is None and len(glob.glob(os.path.join(chunks, "*.npz"))) < 3:
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        killed_at = time.time()
        done = sorted(glob.glob(os.path.join(chunks, "*.npz")))
        stamps = {p: os.stat(p).st_mtime for p in done}
        t0 = time.perf_counter()
        child = _run_child("stream", folder, n)
        wall = time.perf_counter() - t0
        after = sorted(glob.glob(os.path.join(chunks, "*.npz")))
        recomputed = [p for p in after if p not in stamps or os.stat(p).st_mtime > killed_at]
        kept = [p for p in done if os.stat(p).st_mtime == stamps[p]]
        total = -(-n // 8192)
        return {
            "rollouts": child["rows"],
            "t_final_s": 0.1,
            "chunk_size": 8192,
            "chunks_total": total,
            "chunks_done_at_sigkill": len(done),
            "chunks_kept_on_resume": len(kept),
            "chunks_computed_on_resume": len(recomputed),
            "finished_chunks_lost": len(done) - len(kept),
            "resume_wall_s": round(wall, 2),
            "resume_maxrss_mib": round(child["maxrss_kib"] / 1024, 1),
            "goal_maxrss_mib": 2048,
            "met": child["maxrss_kib"] / 1024 < 2048
            and len(kept) == len(done)
            and len(recomputed) == total - len(done),
        }
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="benchmarks of jf.sweep (issue 10 goals)")
    p.add_argument("--out", default=os.path.join(ROOT, "docs", "benchmarks", "sweep.json"))
    p.add_argument("--stream-n", type=int, default=1_000_000)
    p.add_argument("--child", nargs=3, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        _child(args.child[0], args.child[1], int(args.child[2]))
        return 0
    from jaxfinger.io import provenance

    record = {"uptime_before": os.popen("uptime").read().strip()}
    record["map_100x100"] = bench_map()
    print(json.dumps(record["map_100x100"]), flush=True)
    record["stream"] = bench_stream(args.stream_n)
    print(json.dumps(record["stream"]), flush=True)
    comp = _run_child("compile", "-", 0)
    record["compile_two_static_axes"] = {
        **comp,
        "goal_s": 15.0,
        "met": comp["wall_s"] < 15.0,
        "note": "fresh process, "
        "config.dt=0.001,0.002,0.005 x config.substeps=2,3,4, t_final 6 s, wall of the sweep",
    }
    print(json.dumps(record["compile_two_static_axes"]), flush=True)
    record["uptime_after"] = os.popen("uptime").read().strip()
    record["environment"] = provenance.environment()
    record["command"] = [sys.executable, *sys.argv]
    provenance.atomic_write_json(args.out, record)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
