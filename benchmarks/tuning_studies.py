"""The tuning studies of docs/studies/tuning.md, measured with the current `jf.tune` API.

Four parts, on the default finger, NDO-NFTSM unless said, scenario `gaussian_noise(seed=0)`,
eq. (38) cost, PSO key `PRNGKey(0)`:

- `defaults` (float32): what the robust default costs in time, and the NFTSM boundary layer.
  `jf.tune` with a 20 x 30 PSO and no refinement, trained on one seed (`jf.Seeds.single()`),
  on the default 8 seeds, and on 8 seeds from `boundary_layer_gains()` (`phi = 0.01`); each
  run twice in one process (the second pass has every program compiled). Held-out cost on 16
  seeds; also the PSO's batched float32 fitness of its best against the same gains evaluated
  alone (float32 and float64).
- `pso_wall` (float32 and float64): the paper's PSO (20 x 30 on one seed, no finalists, no
  held-out seeds), three runs in one process: compile and run time of each.
- `controllers` (float64): the four controllers, each `jf.tune` with the same stages, seeds
  and key (PSO 20 x 30, then `Refine(when="always")`): training and held-out costs of Table 1
  and of the result, MSE, MAE and chattering on the scenario itself, tuned gains, gains on a
  face of the box, and what refinement changed.
- `memory` (float32 and float64): XLA's temporary bytes (`memory_analysis()`) and the wall
  time of `jax.jit(jax.value_and_grad(cost))` at the Table 1 gains, 6 s and 30 s, with and
  without `jax.checkpoint` on the scan body.

Compile and first-call times are of processes without JAX's persistent compilation cache
(`JAXFINGER_NO_CACHE=1`, set for this script and its children unless `--cache`): what a first
run ever compiles. The float64 parts run in a child process of this script (`--child`),
started with `jax_enable_x64`, and the float32 PSO timing in another (so each first PSO run
compiles); the parent merges their JSON into one file, written atomically.

    python benchmarks/tuning_studies.py [--t-final 6] [--particles 20] [--iterations 30]
        [--refine-steps 30] [--controllers ndo_nftsm,ndo_erlsmc,na_smc,ndo_pid]
        [--out docs/benchmarks/tuning_studies.json] [--smoke]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ("ndo_nftsm", "ndo_erlsmc", "na_smc", "ndo_pid")
#: --smoke: tiny sizes, one controller, one horizon for `memory`, every part in this process
#: in its dtype (no child processes): a test that the parts run, not a result
SMOKE = {
    "t_final": 0.2,
    "particles": 4,
    "iterations": 2,
    "refine_steps": 2,
    "long": 0.0,
    "controllers": "ndo_erlsmc",
}


_T0 = time.perf_counter()


def _phase(text: str) -> None:
    from jaxfinger.io import progress

    progress.phase(f"tuning_studies [{time.perf_counter() - _T0:5.0f} s]: {text}")


def _gains(gains) -> dict:
    import numpy as np

    return {k: np.asarray(v).tolist() for k, v in gains._asdict().items()}


def _tuned(res) -> dict:
    """The tuned gains of a result, by name."""
    g = res.gains._asdict()
    return {name: float(g[name]) for name in res.space.names}


def _metrics(problem, gains) -> dict:
    """MSE, MAE and chattering of `gains` on the problem's scenario itself (Table 3 style)."""
    import jaxfinger as jf
    from jaxfinger.optim.space import as_float_gains

    traj = jf.simulate(
        problem.plant, problem.controller, as_float_gains(gains), problem.scenario, problem.config
    )
    return {
        "mse": float(jf.metrics.mse(traj)),
        "mae": float(jf.metrics.mae(traj)),
        "chattering_index": float(jf.metrics.chattering_index(traj)),
        "diverged": bool(traj.diverged),
    }


def part_defaults(a) -> dict:
    """Robust default vs single seed vs the phi = 0.01 preset (float32), two passes."""
    import jax

    import jaxfinger as jf

    scen, config = jf.scenarios.gaussian_noise(seed=0), jf.SimConfig(t_final=a.t_final)
    runs = {
        "single_seed": (None, jf.Seeds.single()),
        "default_seeds": (None, jf.Seeds()),
        "phi_0.01": (jf.tuning.boundary_layer_gains(), jf.Seeds()),
    }
    out = {label: {} for label in runs}
    for rep in ("first_call", "compiled"):
        for label, (base, seeds) in runs.items():
            _phase(f"defaults: {label}, {rep.replace('_', ' ')}")
            problem = jf.Problem("finger", "ndo_nftsm", scen, config, base_gains=base)
            t0 = time.perf_counter()
            res = jf.tune(
                problem,
                (jf.PSO(a.particles, a.iterations),),
                seeds,
                key=jax.random.PRNGKey(0),
                run=jf.RunControl(progress=False),
            )
            wall = time.perf_counter() - t0
            entry = out[label]
            entry[f"tune_wall_s_{rep}"] = wall
            entry[f"pso_run_s_{rep}"] = res.pso_result.run_time_s
            entry[f"pso_compile_s_{rep}"] = res.pso_result.compile_time_s
            if rep == "compiled":  # the same numbers both passes: record them once
                pso_gains = res.stages["pso"].details["gains_pso"]
                entry.update(
                    n_training=res.n_training,
                    n_holdout=res.n_holdout,
                    selected=res.selected,
                    train=res.cost.train,
                    train_x64=res.cost.train_x64,
                    holdout=res.holdout,
                    gains=_tuned(res),
                    on_face=res.on_face or {},
                    pso_best_batched=float(res.pso_result.best_fitness),
                    pso_best_alone=float(res.training.cost_of(pso_gains)),
                    pso_best_alone_x64=float(res.training.cost_of_x64(pso_gains)),
                    finalists=[
                        {"label": f["label"], "cost_x64": float(f["cost_x64"])}
                        for f in res.finalists
                    ],
                )
            print(
                f"  {label:14s} {rep:10s} tune {wall:6.1f} s, PSO {res.pso_result.run_time_s:5.2f}"
                f" s, held-out {res.cost.holdout:.5f} ± {res.cost.holdout_se:.5f}",
                flush=True,
            )
    return out


def part_pso_wall(a, repeats: int = 3) -> dict:
    """The paper's PSO (one seed, no finalists, no held-out batch): compile and run times."""
    import jax

    import jaxfinger as jf

    problem = jf.Problem(
        "finger", "ndo_nftsm", jf.scenarios.gaussian_noise(seed=0), jf.SimConfig(t_final=a.t_final)
    )
    rows = []
    for i in range(repeats):
        _phase(f"paper's PSO, run {i + 1} of {repeats}")
        res = jf.tune(
            problem,
            (jf.PSO(a.particles, a.iterations, finalists=0),),
            jf.Seeds.single(holdout=0),
            key=jax.random.PRNGKey(0),
            run=jf.RunControl(progress=False),
        )
        r = res.pso_result
        rows.append(
            {
                "compile_s": r.compile_time_s,
                "run_s": r.run_time_s,
                "best_fitness": float(r.best_fitness),
            }
        )
        print(f"  compile {r.compile_time_s:.2f} s, run {r.run_time_s:.2f} s", flush=True)
    return {"rollouts": a.particles * a.iterations, "runs": rows}


def part_controllers(a) -> dict:
    """The four controllers under the same stages, seeds and key (float64)."""
    import jax

    import jaxfinger as jf

    scen, config = jf.scenarios.gaussian_noise(seed=0), jf.SimConfig(t_final=a.t_final)
    stages = (jf.PSO(a.particles, a.iterations), jf.Refine(n_steps=a.refine_steps, when="always"))
    out = {}
    for name in a.controllers.split(","):
        _phase(f"controllers: {name}")
        problem = jf.Problem("finger", name, scen, config)
        t0 = time.perf_counter()
        res = jf.tune(problem, stages, key=jax.random.PRNGKey(0), run=jf.RunControl(progress=False))
        wall = time.perf_counter() - t0
        rr = res.refine_result
        ctrl = problem.controller
        out[name] = {
            "wall_s": wall,
            "selected": res.selected,
            "table1": {
                "train": res.cost.table1,
                "holdout": res.holdout["table1"],
                **_metrics(problem, ctrl.default_gains),
                "gains": {k: float(getattr(ctrl.default_gains, k)) for k in res.space.names},
            },
            "tuned": {
                "train": res.cost.train,
                "holdout": res.holdout["final"],
                **_metrics(problem, res.gains),
                "gains": _tuned(res),
            },
            "pso": {"train": res.cost.pso, "holdout": res.holdout.get("pso")},
            "finalist_holdout": res.holdout.get("finalist"),
            "on_face": res.on_face or {},
            "box": {
                n: [lo, hi]
                for n, lo, hi in zip(res.space.names, res.space.lower, res.space.upper, strict=True)
            },
            "refine": {
                "improved": bool(rr.improved),
                "gradient": rr.gradient,
                "cost_before": float(rr.true_cost_before),
                "cost_after": float(rr.true_cost_after),
                "change": float(rr.true_cost_after) / float(rr.true_cost_before) - 1.0,
                "message": rr.message,
                "seconds": rr.compile_time_s + rr.run_time_s,
            },
            "n_training": res.n_training,
            "n_holdout": res.n_holdout,
        }
        t1 = out[name]
        print(
            f"  {name}: held-out {t1['table1']['holdout']['cost']:.4g} -> "
            f"{t1['tuned']['holdout']['cost']:.4g}, refine {t1['refine']['change']:+.2%}, "
            f"{wall:.0f} s",
            flush=True,
        )
    return out


def part_memory(a, repeats: int = 3) -> list:
    """Temporary bytes and time of jit(value_and_grad(cost)) on two horizons, +- checkpoint."""
    import jax

    import jaxfinger as jf
    from jaxfinger.optim.space import as_float_gains

    ctrl = jf.controllers.get("ndo_nftsm")
    g = as_float_gains(ctrl.default_gains)
    rows = []
    for t_final in (a.t_final, a.long) if a.long > 0 else (a.t_final,):
        for flag in (True, False):
            _phase(f"memory: {t_final:g} s, checkpoint={flag}")
            cost = jf.make_cost(
                "finger", ctrl, jf.scenarios.gaussian_noise(seed=0), t_final=t_final,
                checkpoint=flag,
            )  # fmt: skip
            t0 = time.perf_counter()
            comp = jax.jit(jax.value_and_grad(cost)).lower(g).compile()
            compile_s = time.perf_counter() - t0
            times, value = [], None
            for _ in range(repeats):
                t0 = time.perf_counter()
                value, grad = jax.block_until_ready(comp(g))
                times.append(time.perf_counter() - t0)
            finite = bool(jax.numpy.isfinite(value)) and all(
                bool(jax.numpy.all(jax.numpy.isfinite(x))) for x in jax.tree.leaves(grad)
            )
            rows.append(
                {
                    "t_final": t_final,
                    "checkpoint": flag,
                    "steps": round(t_final / 1e-3),
                    "temp_bytes": int(comp.memory_analysis().temp_size_in_bytes),
                    "compile_s": compile_s,
                    "run_s": times,
                    "finite": finite,
                }
            )
            print(
                f"  {t_final:g} s checkpoint={flag}: {rows[-1]['temp_bytes'] / 1e6:.2f} MB, "
                f"{min(times):.3f} s",
                flush=True,
            )
    return rows


PARTS = {
    "defaults": part_defaults,
    "pso_wall": part_pso_wall,
    "controllers": part_controllers,
    "memory": part_memory,
}


def _run_child(argv: list[str], parts: str, x64: bool) -> dict:
    """`parts` in a fresh process (this script, `--child`), with `jax_enable_x64` or not."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "child.json"
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT),
               os.environ.get("PYTHONPATH")]))}  # fmt: skip
        cmd = [sys.executable, str(Path(__file__).resolve()), *argv, "--child", str(out)]
        cmd += ["--parts", parts] + (["--x64"] if x64 else [])
        subprocess.run(cmd, check=True, env=env)
        return json.loads(out.read_text())


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--t-final", type=float, default=6.0, help="horizon, s (default 6)")
    p.add_argument("--long", type=float, default=30.0, help="long horizon of `memory`, s")
    p.add_argument("--particles", type=int, default=20)
    p.add_argument("--iterations", type=int, default=30)
    p.add_argument("--refine-steps", type=int, default=30, help="Refine steps in `controllers`")
    p.add_argument("--controllers", default=",".join(CONTROLLERS), help="of `controllers`")
    p.add_argument("--out", default=str(ROOT / "docs" / "benchmarks" / "tuning_studies.json"))
    p.add_argument("--smoke", action="store_true", help="tiny sizes (a test, not a result)")
    p.add_argument("--cache", action="store_true", help="keep the persistent compile cache")
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    p.add_argument("--parts", default=None, help=argparse.SUPPRESS)
    p.add_argument("--x64", action="store_true", help=argparse.SUPPRESS)
    raw = list(sys.argv[1:] if argv is None else argv)
    a = p.parse_args(raw)
    if a.smoke:
        for k, v in SMOKE.items():
            setattr(a, k, v)
    if not a.cache:  # before jaxfinger is imported (in-process after an import: no effect)
        os.environ.setdefault("JAXFINGER_NO_CACHE", "1")
    if a.child:  # a child process: the parts asked for, in one dtype
        import jax

        jax.config.update("jax_enable_x64", a.x64)
        from jaxfinger.io import compile_cache, provenance

        record = {name: PARTS[name](a) for name in a.parts.split(",")}
        record["environment"] = provenance.environment()
        record["compile_cache"] = compile_cache.status()
        provenance.atomic_write_json(a.child, record)
        return record
    from jaxfinger.io import compile_cache, provenance

    load = os.getloadavg()
    t0 = time.perf_counter()
    child_argv = list(raw)
    if "--out" in raw:  # the children write their own files
        i = raw.index("--out")
        child_argv = raw[:i] + raw[i + 2 :]
    if a.smoke:
        _phase("smoke: every part in this process, in its dtype (no child processes)")
        f32, f64 = {name: part(a) for name, part in PARTS.items()}, None
    else:  # each PSO timing in a fresh process, so that its first run compiles
        _phase("float32: robust default and boundary layer, gradient memory")
        f32 = {"defaults": part_defaults(a), "memory": part_memory(a)}
        _phase("float32: the paper's PSO (child process)")
        f32.update(_run_child(child_argv, "pso_wall", x64=False))
        _phase("float64: the paper's PSO, the four controllers, gradient memory (child process)")
        f64 = _run_child(child_argv, "pso_wall,controllers,memory", x64=True)
    extra, caches = {}, {"float32": compile_cache.status()}  # the children's, by dtype
    for name, part in (("float32_pso", f32), ("float64", f64)):
        if part is not None and "environment" in part:
            extra[f"environment_{name}"] = part.pop("environment")
            caches[name] = part.pop("compile_cache")
    record = {
        "benchmark": "tuning_studies",
        "command": [sys.executable, "benchmarks/tuning_studies.py", *raw],
        "load_average_at_start": list(load),
        "load_average_at_end": list(os.getloadavg()),
        "total_s": time.perf_counter() - t0,
        "settings": {
            "plant": "finger",
            "scenario": "gaussian_noise(seed=0)",
            "key": "PRNGKey(0)",
            "t_final": a.t_final,
            "long": a.long,
            "particles": a.particles,
            "iterations": a.iterations,
            "refine_steps": a.refine_steps,
            "controllers": a.controllers.split(","),
            "smoke": a.smoke,
        },
        "float32": f32,
        "float64": f64,
        "environment": provenance.environment(),
        **extra,
        "compile_cache": caches,
    }
    provenance.atomic_write_json(a.out, record)
    _phase(f"wrote {a.out} in {record['total_s']:.0f} s")
    return record


if __name__ == "__main__":
    main()
