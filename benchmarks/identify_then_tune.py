"""Identify, then tune: gains tuned on an identified plant against gains tuned on the nominal one.

The "true" finger is the preset with perturbed tendon and damping parameters (`--factors`). One
synthetic experiment: `jf.identify.excitation` designed on the nominal preset (what an
experimenter knows), applied open loop to the true finger, `q` and `theta` recorded at 1 kHz
with measurement noise 1e-4 rad (`PRNGKey(0)`). `jf.identify` fits the four fields from the
nominal start. Then `jf.tune` (PSO, the same swarm key and settings for every arm; Table 3's
noisy `sin(t)` scenario) tunes the controller's gains

- `nominal`: on the nominal preset (`--noise-seeds` training seeds);
- `identified`: on the identified plant (the same seeds);
- `robust`: over `--draws` plants drawn from the fit's covariance (`jf.identify.draw_plants`),
  each under `--noise-seeds / --draws` seeds (the same number of rollouts per evaluation);
- `oracle`: on the true plant itself (the best the tuning could do; a reference only);

and every arm's gains are evaluated on the true finger over `--holdout` held-out noise seeds
(the held-out key stream of `jf.optim.holdout`, never used in tuning): mean cost with its
standard error, and the paired difference to `nominal` (same seeds) with its standard error.
Repeated over `--swarms` PSO keys.

    python benchmarks/identify_then_tune.py [--plant finger] [--controller ndo_pid]
        [--t-final 2] [--record 1] [--particles 16] [--iterations 15] [--noise-seeds 8]
        [--draws 8] [--holdout 32] [--swarms 2] [--out docs/benchmarks/identify_then_tune.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxfinger as jf  # noqa: E402
from jaxfinger.identify import response  # noqa: E402
from jaxfinger.io import provenance  # noqa: E402
from jaxfinger.optim import holdout, tuning  # noqa: E402

FREE = ("tendon_stiffness", "tendon_damping", "link_damping", "motor_damping")
NOISE = 1e-4  # rad
FACTORS = "tendon_stiffness=0.6,tendon_damping=2.0,link_damping=1.5,motor_damping=0.7"


def true_plant(plant, factors: dict):
    return plant._replace(**{k: getattr(plant, k) * v for k, v in factors.items()})


def record(nominal, true, t_final: float) -> jf.Recording:
    """The synthetic experiment: excitation designed on `nominal`, run on `true`, noisy."""
    t, tau = jf.identify.excitation(nominal, t_final=t_final)
    sub = jf.stability.recommended_substeps(true, 1e-3, "rk4", False)
    center = 0.5 * (np.asarray(true.q_min) + np.asarray(true.q_max))
    st0 = response.initial_state(true, jnp.asarray(center), jnp.zeros_like(jnp.asarray(center)))
    q, theta = response.angles(true, st0, jnp.asarray(tau), 1e-3, sub)
    k1, k2 = jax.random.split(jax.random.PRNGKey(0))
    q = np.asarray(q) + NOISE * np.asarray(jax.random.normal(k1, q.shape))
    theta = np.asarray(theta) + NOISE * np.asarray(jax.random.normal(k2, theta.shape))
    return jf.Recording(t, tau, q, theta=theta)


def tune(plant, controller, scenario, config, args, key, train):
    problem = jf.Problem(plant, controller, scenario, config=config)
    stages = (jf.PSO(args.particles, args.iterations, finalists=4),)
    t0 = time.perf_counter()
    res = jf.tune(problem, stages, jf.Seeds(train=train, holdout=0), key=key)
    return res, time.perf_counter() - t0


def evaluate(true, controller, gains, batch, config) -> np.ndarray:
    problem = jf.Problem(true, controller, batch, config=config)
    return np.asarray(problem.evaluator(batch).evaluate_x64(gains), float)


def mean_se(c: np.ndarray) -> dict:
    c = np.asarray(c, float)
    se = float(np.std(c, ddof=1) / math.sqrt(c.size)) if c.size > 1 else float("nan")
    return {"mean": float(np.mean(c)), "se": se}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--plant", default="finger")
    p.add_argument("--controller", default="ndo_pid")
    p.add_argument("--factors", default=FACTORS, help="true / nominal, per field")
    p.add_argument("--t-final", type=float, default=2.0, help="tuning horizon, s")
    p.add_argument("--record", type=float, default=1.0, help="experiment length, s")
    p.add_argument("--particles", type=int, default=16)
    p.add_argument("--iterations", type=int, default=15)
    p.add_argument("--noise-seeds", type=int, default=8)
    p.add_argument("--draws", type=int, default=8)
    p.add_argument("--holdout", type=int, default=32)
    p.add_argument("--swarms", type=int, default=2)
    p.add_argument("--out", default="docs/benchmarks/identify_then_tune.json")
    args = p.parse_args(argv)
    if args.noise_seeds % args.draws:
        p.error("--noise-seeds must be a multiple of --draws (equal rollouts per evaluation)")
    factors = {k: float(v) for k, v in (kv.split("=") for kv in args.factors.split(","))}
    nominal = jf.plants.get(args.plant)
    true = true_plant(nominal, factors)
    config = jf.SimConfig(t_final=args.t_final)
    scenario = jf.scenarios.gaussian_noise()

    t0 = time.perf_counter()
    rec = record(nominal, true, args.record)
    ident = jf.identify(nominal, [rec], free=FREE)
    ident_s = time.perf_counter() - t0
    fit = {
        "free": list(FREE),
        "converged": ident.converged,
        "iterations": ident.iterations,
        "rms": ident.rms,
        "wall_s_with_compilation": ident_s,
        "not_identifiable": list(ident.not_identifiable),
        "parameters": {
            k: {
                "nominal": np.asarray(getattr(nominal, k)).tolist(),
                "true": np.asarray(getattr(true, k)).tolist(),
                "identified": ident.values[k].tolist(),
                "std": ident.std[k].tolist(),
                "error_in_std": (
                    (ident.values[k] - np.asarray(getattr(true, k))) / ident.std[k]
                ).tolist(),  # fmt: skip
            }
            for k in FREE
        },
    }
    print("identified", json.dumps({k: v["identified"] for k, v in fit["parameters"].items()}))
    draws = jf.identify.draw_plants(ident, jax.random.PRNGKey(1), args.draws)
    per_draw = args.noise_seeds // args.draws
    robust = tuning.robust_batch(ident.plant, per_draw, (1.0,), plants=draws)
    held = holdout.stream_batch(true, scenario, args.holdout, "holdout")

    arms = {
        "nominal": (nominal, scenario, args.noise_seeds),
        "identified": (ident.plant, scenario, args.noise_seeds),
        "robust": (ident.plant, robust, None),
        "oracle": (true, scenario, args.noise_seeds),
    }
    swarms = []
    for s in range(args.swarms):
        key = jax.random.PRNGKey(100 + s)
        costs, out = {}, {}
        for name, (plant, scen, train) in arms.items():
            res, wall = tune(plant, args.controller, scen, config, args, key, train)
            costs[name] = evaluate(true, args.controller, res.gains, held, config)
            out[name] = {
                "gains": {g: np.asarray(v).tolist() for g, v in res.gains._asdict().items()},
                "training_cost": float(res.cost.train),
                "tune_wall_s": wall,
                "true_holdout": mean_se(costs[name]),
            }
            print(f"swarm {s} {name}: true held-out {out[name]['true_holdout']}", flush=True)
        for name in ("identified", "robust", "oracle"):
            out[name]["minus_nominal"] = mean_se(costs[name] - costs["nominal"])
        swarms.append(out)

    summary = {}
    for name in arms:
        means = [sw[name]["true_holdout"]["mean"] for sw in swarms]
        summary[name] = {"true_holdout_mean_over_swarms": float(np.mean(means))}
        if name != "nominal":
            diffs = [sw[name]["minus_nominal"]["mean"] for sw in swarms]
            summary[name]["minus_nominal_per_swarm"] = diffs
            summary[name]["beats_nominal_in_every_swarm"] = bool(all(d < 0 for d in diffs))
    record_ = {
        "plant": args.plant,
        "controller": args.controller,
        "factors": factors,
        "noise_rad": NOISE,
        "record_s": args.record,
        "tuning": {
            "t_final_s": args.t_final,
            "particles": args.particles,
            "iterations": args.iterations,
            "noise_seeds": args.noise_seeds,
            "draws": args.draws,
            "seeds_per_draw": per_draw,
            "holdout_seeds": args.holdout,
            "swarm_keys": [100 + s for s in range(args.swarms)],
        },  # fmt: skip
        "identification": fit,
        "swarms": swarms,
        "summary": summary,
        "environment": provenance.environment(),
    }
    given = sys.argv[1:] if argv is None else list(argv)
    record_["command"] = ["python", "benchmarks/identify_then_tune.py", *given]
    provenance.atomic_write_json(args.out, record_)
    print("summary", json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
