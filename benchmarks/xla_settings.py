"""What each of jaxfinger's XLA:CPU settings does: speed, rounding, and a larger loop threshold.

`import jaxfinger` adds three things to `XLA_FLAGS` (`jaxfinger/runtime.py`): multi-output
fusion, a small-while-loop threshold of 20,000 bytes and one host device per core. XLA reads
them once per process, so every setting runs in fresh processes (`JAXFINGER_XLA_DEFAULTS=0`,
the flags given explicitly), interleaved over `--rounds` rounds (each timing the fastest
round's, the least disturbed on a shared machine):

- `off`: XLA's own settings, one device;
- `fusion`: multi-output fusion alone, one device;
- `fusion_threshold`: fusion and the 20,000-byte threshold, one device;
- `defaults`: jaxfinger's defaults (both, one host device per core);
- `large_threshold`: the defaults with a threshold of `--threshold` bytes.

A float32 process times the reference workload (`benchmarks/workload.py`: finger,
NDO-NFTSM, 6 s) as swarms of `--sizes` particles (`jax.jit(jax.vmap(cost))` on one device,
`shard_evaluate(jax.vmap(cost))` on several, minimum of the repeats), one rollout and one
rollout's reverse-mode `value_and_grad`, and returns the costs of `--gain-sets` perturbed
Table 1 gain sets over `--rounding-t` s. A float64 process (settings `off`, `defaults`,
`large_threshold`) returns the same costs in float64 and times the `finger3` NDO-PID fitness
(`tuning.make_objective`, 1 s) of one rollout and of a 4-seed robust batch
(`benchmarks/chain_dynamics.py`'s workload). The JSON holds every figure, the costs'
relative differences to the `off` process, and the load average before and after each process
(`loads`).

    python benchmarks/xla_settings.py [--rounds 3] [--repeats 5] [--threshold 10000000]
        [--out docs/benchmarks/xla_settings.json] [--smoke]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

FUSION = "xla_cpu_use_multi_output_fusion"
THRESHOLD = "xla_cpu_small_while_loop_byte_threshold={}"
SETTINGS = ("off", "fusion", "fusion_threshold", "defaults", "large_threshold")
FLOAT64_SETTINGS = ("off", "defaults", "large_threshold")


def flags(setting: str, threshold: int, cores: int) -> str:
    """`XLA_FLAGS` of one setting (see the module docstring)."""
    options = {
        "off": [],
        "fusion": [FUSION],
        "fusion_threshold": [FUSION, THRESHOLD.format(20000)],
        "defaults": [FUSION, THRESHOLD.format(20000)],
        "large_threshold": [FUSION, THRESHOLD.format(threshold)],
    }[setting]
    devices = cores if setting in ("defaults", "large_threshold") else 1
    out = f"--xla_force_host_platform_device_count={devices}"
    if options:
        out += " --xla_backend_extra_options=" + ",".join(options)
    return out


def _float32_child(args) -> dict:
    """Speed of the reference workload and float32 costs of perturbed gain sets."""
    import jax
    import workload as W

    out: dict = {"swarm": {}}
    wl = W.make(args.t_final)
    evaluate = W.swarm_evaluator(wl.cost)
    if len(jax.devices()) == 1:
        evaluate = jax.jit(evaluate)
    for n in args.sizes:
        gains = W.swarm(wl, n)
        start = time.perf_counter()
        W.block(evaluate(gains))
        first = time.perf_counter() - start
        t = W.time_call(evaluate, gains, repeats=args.repeats)
        out["swarm"][str(n)] = {"rollouts_per_s": n / t["min_s"], "first_call_s": first, **t}
    gains = wl.controller.default_gains
    single = jax.jit(wl.cost)
    W.block(single(gains))
    t = W.time_call(single, gains, repeats=args.repeats)
    out["single"] = {"rollouts_per_s": 1 / t["min_s"], **t}
    grad = jax.jit(jax.value_and_grad(wl.cost))
    W.block(grad(gains))
    out["single_value_and_grad"] = W.time_call(grad, gains, repeats=args.repeats)
    out["costs"] = _costs(W, args)
    return out


def _costs(W, args) -> list[float]:
    """Costs of `args.gain_sets` perturbed Table 1 gain sets over `args.rounding_t` s."""
    import jax

    dtype = "float64" if args.x64 else "float32"
    wl = W.make(args.rounding_t, dtype)
    return [float(c) for c in jax.jit(jax.vmap(wl.cost))(W.swarm(wl, args.gain_sets, seed=1))]


def _float64_child(args) -> dict:
    """float64 costs of perturbed gain sets and the finger3 NDO-PID fitness times."""
    import jax
    import jax.numpy as jnp
    import workload as W

    import jaxfinger as jf
    from jaxfinger import tuning
    from jaxfinger.optim import holdout

    out: dict = {"costs": _costs(W, args), "finger3": {}}
    plant, ctrl = jf.plants.finger3(), jf.controllers.get("ndo_pid")
    space = tuning.search_space(ctrl, names=["kp", "K"])
    x = jnp.asarray(tuning.from_gains(space, ctrl.default_gains))
    for b in (1, 4):
        batch = holdout.training_batch(plant, jf.scenarios.gaussian_noise(seed=0), b)
        prob = tuning.make_objective(plant, ctrl, batch, space, t_final=args.finger3_t)
        f = jax.jit(prob.fitness)
        W.block(f(x, prob.data))
        out["finger3"][f"batch{b}"] = W.time_call(f, x, prob.data, repeats=args.repeats)
    return out


def child(args) -> None:
    """Run in a fresh process: print this setting's figures as one JSON line."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import jax

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    out = _float64_child(args) if args.x64 else _float32_child(args)
    out["devices"] = len(jax.devices())
    print("RESULT " + json.dumps(out))


def _rel(a: list[float], b: list[float]) -> list[float]:
    return [abs(x - y) / abs(y) for x, y in zip(a, b, strict=True)]


def _median(xs: list[float]) -> float:
    s = sorted(xs)
    return s[len(s) // 2] if len(s) % 2 else (s[len(s) // 2 - 1] + s[len(s) // 2]) / 2


def _run_child(setting: str, x64: bool, args, argv_child: list[str]) -> dict:
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    env = dict(
        os.environ, JAXFINGER_XLA_DEFAULTS="0", XLA_FLAGS=flags(setting, args.threshold, cores)
    )
    env.pop("JAXFINGER_HOST_DEVICES", None)
    cmd = [sys.executable, os.path.abspath(__file__), "--child", *argv_child]
    if x64:
        cmd.append("--x64")
    load, start = os.getloadavg(), time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{setting} (x64={x64}) failed:\n{done.stderr[-3000:]}")
    line = [s for s in done.stdout.splitlines() if s.startswith("RESULT ")][-1]
    run = json.loads(line[len("RESULT ") :])
    run["xla_flags"] = env["XLA_FLAGS"]
    run["load_before"] = [round(x, 2) for x in load]
    run["load_after"] = [round(x, 2) for x in os.getloadavg()]
    run["wall_s"] = time.perf_counter() - start
    return run


def _best(kept: dict | None, run: dict) -> dict:
    """`kept` merged with a new round: each timing the round's fastest (least disturbed), the
    costs checked equal (the same program gives the same bits), the loads of every round."""
    run["loads"] = [[run.pop("load_before"), run.pop("load_after")]]
    run["rounds"] = 1
    if kept is None:
        return run
    if kept["costs"] != run["costs"]:
        raise RuntimeError("the costs differ between rounds of one setting")
    for group in ("swarm", "finger3"):
        for k, v in run.get(group, {}).items():
            if v["min_s"] < kept[group][k]["min_s"]:
                kept[group][k] = v
    for k in ("single", "single_value_and_grad"):
        if k in run and run[k]["min_s"] < kept[k]["min_s"]:
            kept[k] = run[k]
    kept["loads"] += run["loads"]
    kept["rounds"] += 1
    return kept


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes", default="20,256,4096", help="swarm sizes, comma-separated")
    p.add_argument("--t-final", type=float, default=6.0, help="reference horizon, s")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--gain-sets", type=int, default=64)
    p.add_argument("--rounding-t", type=float, default=2.0, help="horizon of the costs, s")
    p.add_argument("--finger3-t", type=float, default=1.0, help="finger3 horizon, s")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds, best of them")
    p.add_argument("--threshold", type=int, default=10_000_000, help="large threshold, bytes")
    p.add_argument("--out", default="docs/benchmarks/xla_settings.json")
    p.add_argument("--smoke", action="store_true", help="tiny sizes, two float32 settings")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--x64", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.smoke:
        args.sizes, args.t_final, args.repeats, args.gain_sets = "4,8", 0.05, 1, 4
        args.rounding_t, args.finger3_t, args.rounds = 0.05, 0.05, 2
    args.sizes = [int(s) for s in str(args.sizes).split(",")]
    if args.child:
        child(args)
        return {}
    from jaxfinger.io import progress, provenance

    argv_child = [
        f"--sizes={','.join(map(str, args.sizes))}",
        f"--t-final={args.t_final}",
        f"--repeats={args.repeats}",
        f"--gain-sets={args.gain_sets}",
        f"--rounding-t={args.rounding_t}",
        f"--finger3-t={args.finger3_t}",
    ]
    settings = ("off", "defaults") if args.smoke else SETTINGS
    settings64 = () if args.smoke else FLOAT64_SETTINGS  # finger3 compiles for a minute
    record: dict = {
        "benchmark": "xla_settings",
        "command": " ".join(["python", "benchmarks/xla_settings.py", *(argv or sys.argv[1:])]),
        "load_average_at_start": [round(x, 2) for x in os.getloadavg()],
        "rounds": args.rounds,
        "threshold_large": args.threshold,
        "sizes": args.sizes,
        "t_final_s": args.t_final,
        "rounding_t_s": args.rounding_t,
        "gain_sets": args.gain_sets,
        "finger3_t_s": args.finger3_t,
        "float32": {},
        "float64": {},
    }
    jobs = [(s, False) for s in settings] + [(s, True) for s in settings64]
    done = 0
    for r in range(args.rounds):  # interleaved, so a burst of load hits every setting alike
        for setting, x64 in jobs:
            dtype = "float64" if x64 else "float32"
            done += 1
            progress.phase(
                f"xla_settings: {done}/{len(jobs) * args.rounds} {setting} ({dtype}, round "
                f"{r + 1}), a fresh process"
            )
            run = _run_child(setting, x64, args, argv_child)
            record[dtype][setting] = _best(record[dtype].get(setting), run)
            progress.phase(f"xla_settings: {setting} ({dtype}) took {run['wall_s']:.0f} s")
    for runs in (record["float32"], record["float64"]):
        for run in runs.values():
            rel = _rel(run["costs"], runs["off"]["costs"])
            run["costs_rel_to_off"] = {"median": _median(rel), "max": max(rel)}
    record["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    record["environment"] = provenance.environment()
    provenance.atomic_write_json(args.out, record)
    return record


if __name__ == "__main__":
    main()
