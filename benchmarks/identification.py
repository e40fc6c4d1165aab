"""System identification: truth recovered, interval coverage, and wall time against FD Jacobians.

Synthetic experiments: the preset with known perturbed parameters (tendon stiffness x1.3,
tendon damping x0.7, link damping x1.2, motor damping x0.8) driven open loop by
`jf.identify.excitation` (multisine about the mid-range holding torque), 1 kHz, measurement
noise 1e-4 rad on `q` from `PRNGKey(seed)`; `jf.identify` starts from the nominal preset.

- `coverage`: over `--seeds` noise seeds, the share of 95 % intervals that hold the truth and
  the largest |error| / standard error (finger, `--coverage-t` s);
- `speed`: the free parameters of `--plant` (all four fields per joint: 12 for `finger3`) from
  `--t-final` s, with autodiff Jacobians (`jax.jacfwd`) and with forward-difference Jacobians
  (MuJoCo sysid's method), each timed after compilation (the second of two calls), with the
  iterations, the residual RMS and the largest |error| / standard error.

    python benchmarks/identification.py [--plant finger3] [--t-final 4] [--seeds 50]
        [--coverage-t 0.5] [--out docs/benchmarks/identification.json] [--no-fd]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxfinger as jf  # noqa: E402
from jaxfinger.identify import response  # noqa: E402
from jaxfinger.io import provenance  # noqa: E402

FACTORS = {
    "tendon_stiffness": 1.3,
    "tendon_damping": 0.7,
    "link_damping": 1.2,
    "motor_damping": 0.8,
}


def experiment(plant, t_final: float, free):
    """(true plant, t, tau, noise-free q) of one synthetic experiment."""
    true = plant._replace(**{k: getattr(plant, k) * FACTORS[k] for k in free})
    t, tau = jf.identify.excitation(true, t_final=t_final)
    sub = jf.stability.recommended_substeps(true, 1e-3, "rk4", False)
    center = 0.5 * (np.asarray(true.q_min) + np.asarray(true.q_max))
    st0 = response.initial_state(true, jnp.asarray(center), jnp.zeros_like(jnp.asarray(center)))
    q, _ = response.angles(true, st0, jnp.asarray(tau), 1e-3, sub)
    return true, t, tau, np.asarray(q)


def noisy(t, tau, q, seed: int):
    noise = 1e-4 * np.asarray(jax.random.normal(jax.random.PRNGKey(seed), q.shape))
    return jf.Recording(t, tau, q + noise)


def errors(ident, true, free) -> dict:
    z = {k: (ident.values[k] - np.asarray(getattr(true, k))) / ident.std[k] for k in free}
    rel = {k: ident.values[k] / np.asarray(getattr(true, k)) - 1 for k in free}
    return {
        "max_abs_z": float(max(np.max(np.abs(v)) for v in z.values())),
        "max_rel_error": float(max(np.max(np.abs(v)) for v in rel.values())),
        "z": {k: v.tolist() for k, v in z.items()},
        "identified": {k: ident.values[k].tolist() for k in free},
        "true": {k: np.asarray(getattr(true, k)).tolist() for k in free},
        "std": {k: ident.std[k].tolist() for k in free},
    }


def coverage(seeds: int, t_final: float) -> dict:
    plant = jf.plants.finger()
    free = ("tendon_stiffness", "tendon_damping", "link_damping")
    true, t, tau, q = experiment(plant, t_final, free)
    covered = total = 0
    worst = 0.0
    iterations = []
    for seed in range(seeds):
        ident = jf.identify(plant, [noisy(t, tau, q, seed)], free=free)
        iterations.append(ident.iterations)
        for k in free:
            lo, hi = ident.ci95[k]
            truth = np.asarray(getattr(true, k))
            covered += int(np.sum((lo <= truth) & (truth <= hi)))
            total += truth.size
        worst = max(worst, errors(ident, true, free)["max_abs_z"])
    return {
        "plant": "finger",
        "free": list(free),
        "t_final_s": t_final,
        "seeds": seeds,
        "coverage_95": covered / total,
        "max_abs_z": worst,
        "iterations_median": float(np.median(iterations)),
    }


def speed(plant_name: str, t_final: float, fd: bool) -> dict:
    plant = jf.plants.get(plant_name)
    free = tuple(FACTORS)
    true, t, tau, q = experiment(plant, t_final, free)
    rec = noisy(t, tau, q, 0)
    out = {"plant": plant_name, "free": list(free), "t_final_s": t_final}
    out["n_unknowns"] = int(sum(np.size(getattr(plant, k)) for k in free))
    for mode in ("autodiff", "finite_differences") if fd else ("autodiff",):
        t0 = time.perf_counter()
        jf.identify(plant, [rec], free=free, solver=jf.identify.Solver(jacobian=mode))
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        ident = jf.identify(plant, [rec], free=free, solver=jf.identify.Solver(jacobian=mode))
        wall = time.perf_counter() - t0
        out[mode] = {
            "first_call_s": first,
            "wall_s": wall,
            "iterations": ident.iterations,
            "converged": ident.converged,
            "rms_q": ident.rms["q"],
            "cost": ident.history[-1],
            **errors(ident, true, free),
        }
        print(mode, json.dumps({k: out[mode][k] for k in ("wall_s", "iterations", "rms_q")}))
    if fd:
        out["fd_over_autodiff"] = out["finite_differences"]["wall_s"] / out["autodiff"]["wall_s"]
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--plant", default="finger3", help="plant of the speed run (default finger3)")
    p.add_argument("--t-final", type=float, default=4.0, help="speed run length, s (default 4)")
    p.add_argument("--seeds", type=int, default=50, help="coverage noise seeds (default 50)")
    p.add_argument("--coverage-t", type=float, default=0.5, help="coverage run length, s")
    p.add_argument("--no-fd", action="store_true", help="skip the finite-difference run")
    p.add_argument("--out", default="docs/benchmarks/identification.json", help="JSON output")
    args = p.parse_args(argv)
    record = {"coverage": coverage(args.seeds, args.coverage_t)}
    print("coverage", json.dumps(record["coverage"]))
    record["speed"] = speed(args.plant, args.t_final, not args.no_fd)
    record["environment"] = provenance.environment()
    given = sys.argv[1:] if argv is None else list(argv)
    record["command"] = ["python", "benchmarks/identification.py", *given]
    provenance.atomic_write_json(args.out, record)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
