"""Benchmarks of `jf.sweep` against the goals of issue 10; writes docs/benchmarks/sweep.json.

    python benchmarks/sweep.py [--out docs/benchmarks/sweep.json] [--stream-n 1000000]

1. The sweep against the engine (issue 21): 10,000 6-s rollouts of ndo_nftsm (observer gain K,
   scenario gaussian_noise, one substep, float32) through `jf.sweep` and through the bare sharded
   path `shard_evaluate(vmap(make_cost))` on the same points, interleaved, best of 4 each
   (goal: sweep / bare <= 1.2), and a 100 x 100 map K x noise level: first call (compilation
   included) and after compilation (goal < 2 s on 2 CPU cores).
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
            sample=jf.Sample("random", n=n),
            run=jf.SweepRun(
                out=folder,
                resume=os.path.exists(os.path.join(folder, "spec.json")),
                chunk_size=8192,
            ),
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
    # No persistent compilation cache: the compile time measured is a cold one.
    env = {**os.environ, "JAXFINGER_NO_CACHE": "1"}
    out = subprocess.run(
        [sys.executable, __file__, "--child", kind, folder, str(n)],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
        env=env,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _timed(fn, repeats: int = 3) -> list[float]:
    """Wall seconds of `repeats` calls of `fn` (compiled by a first, untimed call)."""
    jax = __import__("jax")
    jax.block_until_ready(fn(0))
    out = []
    for i in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(i + 1))
        out.append(time.perf_counter() - t0)
    return out


def bench_map() -> dict:
    """Sweep against the bare sharded swarm path on the same 10,000 points, one run."""
    import jax
    import numpy as np

    import jaxfinger as jf

    n = 10_000
    ctrl, plant = jf.controllers.get("ndo_nftsm"), jf.plants.finger()
    scen = jf.scenarios.gaussian_noise()
    config = jf.SimConfig(t_final=6.0)
    k_values = np.geomspace(5, 500, n)

    # The bare path: shard_evaluate(vmap(make_cost)) over the gains, one shared scenario.
    cost = jf.make_cost(ctrl, config.resolve(plant), jf.Objective("mse"))
    bare = jf.sharding.shard_evaluate(jax.vmap(cost, (0, None, None)))
    scen_k = scen._replace(key=jax.random.PRNGKey(0))
    base = ctrl.default_gains._asdict()

    def gains(i):
        k = (k_values * (1 + 1e-3 * i)).astype(np.float32)
        return ctrl.gains_type(**{f: np.full(n, v, np.float32) for f, v in base.items()})._replace(
            K=k
        )

    def run_bare(i):
        return bare(gains(i), plant, scen_k)

    default_chunk = jf.SweepRun().chunk_size  # 8192

    def run_sweep(i, chunk_size=default_chunk):
        res = jf.sweep({"gains.K": k_values * (1 + 1e-3 * i)}, ctrl, scenario=scen,
                       config=config, metrics=("mse",),
                       run=jf.SweepRun(chunk_size=chunk_size, progress=False))  # fmt: skip
        return res["mse"]

    t0 = time.perf_counter()
    first = jf.sweep(
        ["gains.K=log:5:500:100", "scenario.noise_std=lin:0:0.3:100"],
        ctrl,
        scenario=scen,
        config=config,
        metrics=("mse",),
        run=jf.SweepRun(progress=False),
    )
    first_s = time.perf_counter() - t0
    times = {"bare": [], "sweep": [], "sweep_chunk_1024": [], "map_K_x_noise": []}
    for _ in range(2):  # interleaved, so load changes hit every variant alike
        times["bare"] += _timed(run_bare, 2)
        times["sweep"] += _timed(run_sweep, 2)
        times["sweep_chunk_1024"] += _timed(lambda i: run_sweep(i, 1024), 2)
        times["map_K_x_noise"] += _timed(
            lambda i: jf.sweep(
                [f"gains.K=log:{5 + i}:500:100", "scenario.noise_std=lin:0:0.3:100"], ctrl,
                scenario=scen, config=config, metrics=("mse",), run=jf.SweepRun(progress=False),
            )["mse"],
            1,
        )  # fmt: skip
    best = {k: min(v) for k, v in times.items()}
    return {
        "rollouts": n,
        "t_final_s": 6.0,
        "substeps": 1,
        "controller": "ndo_nftsm",
        "scenario": "gaussian_noise",
        "devices": len(jax.devices()),
        "times_s": {k: [round(x, 3) for x in v] for k, v in times.items()},
        "bare_sharded_s": round(best["bare"], 3),
        "bare_note": "jf.sharding.shard_evaluate(jax.vmap(make_cost(ndo_nftsm, 6 s, mse))) "
        "over 10,000 gains, one shared scenario: the engine's own speed",
        "sweep_s": round(best["sweep"], 3),
        "sweep_over_bare": round(best["sweep"] / best["bare"], 3),
        "sweep_chunk_1024_over_bare": round(best["sweep_chunk_1024"] / best["bare"], 3),
        "sweep_chunk_size": jf.SweepRun().chunk_size,
        "goal_sweep_over_bare": 1.2,
        "map_100x100_K_x_noise_first_call_s": round(first_s, 3),
        "map_100x100_K_x_noise_after_compilation_s": round(best["map_K_x_noise"], 3),
        "goal_map_after_compilation_s": 2.0,
        "met": best["sweep"] / best["bare"] <= 1.2 and best["map_K_x_noise"] < 2.0,
        "diverged": int(np.sum(first["diverged"])),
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
    p.add_argument("--only-map", action="store_true", help="the sweep-vs-engine part alone")
    p.add_argument("--child", nargs=3, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        _child(args.child[0], args.child[1], int(args.child[2]))
        return 0
    from jaxfinger.io import provenance

    record = {"uptime_before": os.popen("uptime").read().strip()}
    record["sweep_vs_engine"] = bench_map()
    print(json.dumps(record["sweep_vs_engine"]), flush=True)
    if args.only_map:  # keep the other parts of the committed JSON
        if os.path.exists(args.out):
            with open(args.out) as f:
                old = json.load(f)
            record = {**old, **{k: v for k, v in record.items()}}
        record["uptime_after"] = os.popen("uptime").read().strip()
        record["environment"] = provenance.environment()
        record["command"] = [sys.executable, *sys.argv]
        record.pop("map_100x100", None)
        provenance.atomic_write_json(args.out, record)
        print(f"wrote {args.out}")
        return 0
    record["stream"] = bench_stream(args.stream_n)
    print(json.dumps(record["stream"]), flush=True)
    comp = _run_child("compile", "-", 0)
    record["compile_two_static_axes"] = {
        **comp,
        "goal_s": 15.0,
        "met": comp["wall_s"] < 15.0,
        "note": "fresh process, no compilation cache (JAXFINGER_NO_CACHE=1), "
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
