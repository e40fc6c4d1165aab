"""Independent data: recordings simulated by MuJoCo, identified by `jf.identify`.

The "true" finger is the preset with the perturbed parameters of
`benchmarks/identification.py` (tendon stiffness x1.3, tendon damping x0.7, link damping x1.2,
motor damping x0.8), exported by `jf.plants.to_mjcf` and simulated by MuJoCo
(`jf.identify.mujoco_recording`) under `jf.identify.excitation`'s multisine (designed on the
nominal preset), `q` and `theta` at 1 kHz with 1e-4 rad noise (`PRNGKey(0)`). `jf.identify`
fits the four fields from the nominal preset, with jaxfinger's own RK4 and substeps. Cases:
MuJoCo's RK4 at 1e-5 s (the exported model), and MuJoCo's `Euler`, `implicitfast` and
`implicit` at `--coarse` s (its usual integrators, damping implicit; a different
discretisation of the same equations). Per case: the largest |q| difference between MuJoCo's
noise-free record and jaxfinger's RK4 at MuJoCo's step; per parameter: the MJCF's value, the
identified one, its standard error, the error in standard errors and relative; the residual
RMS against the noise.

    python benchmarks/identify_mujoco.py [--plants finger,finger3] [--t-final 1] [--coarse 1e-4]
        [--out docs/benchmarks/identify_mujoco.json]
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
from identification import FACTORS  # noqa: E402  the same perturbed finger as its benchmark

import jaxfinger as jf  # noqa: E402
from jaxfinger.identify import response  # noqa: E402
from jaxfinger.io import provenance  # noqa: E402

FREE = tuple(FACTORS)
NOISE = 1e-4


def difference(true, t, tau, integrator: str, timestep: float) -> float:
    """Max |q_MuJoCo - q_jaxfinger| (rad) without noise, jaxfinger's RK4 at MuJoCo's step."""
    clean = jf.identify.mujoco_recording(true, t, tau, timestep=timestep, integrator=integrator)
    n = clean.q.shape[1]
    q0 = 0.5 * (np.asarray(true.q_min) + np.asarray(true.q_max))
    st = jf.plants.rest_state(true, jnp.asarray(q0), jnp.zeros(n), False)
    q, _ = response.angles(true, st, jnp.asarray(tau), 1e-3, round(1e-3 / timestep))
    return float(np.max(np.abs(np.asarray(q) - clean.q)))


def case(nominal, true, t, tau, integrator: str, timestep: float) -> dict:
    t0 = time.perf_counter()
    rec = jf.identify.mujoco_recording(
        true, t, tau, timestep=timestep, integrator=integrator, noise=NOISE,
        key=jax.random.PRNGKey(0),
    )  # fmt: skip
    sim_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    ident = jf.identify(nominal, [rec], free=FREE)
    fit_s = time.perf_counter() - t0
    params = {}
    for k in FREE:
        truth = np.asarray(getattr(true, k))
        params[k] = {
            "mjcf": truth.tolist(),
            "nominal_start": np.asarray(getattr(nominal, k)).tolist(),
            "identified": ident.values[k].tolist(),
            "std": ident.std[k].tolist(),
            "error_in_std": ((ident.values[k] - truth) / ident.std[k]).tolist(),
            "relative_error": (ident.values[k] / truth - 1).tolist(),
        }
    z = [abs(v) for p in params.values() for v in p["error_in_std"]]
    rel = [abs(v) for p in params.values() for v in p["relative_error"]]
    out = {
        "integrator": integrator,
        "timestep_s": timestep,
        "fit_substeps": ident.substeps,
        "converged": ident.converged,
        "iterations": ident.iterations,
        "rms": ident.rms,
        "noise": NOISE,
        "max_abs_error_in_std": float(max(z)),
        "max_relative_error": float(max(rel)),
        "within_3_std": bool(max(z) < 3),
        "noise_free_max_q_difference_to_jaxfinger_rk4_rad": difference(
            true, t, tau, integrator, timestep
        ),
        "mujoco_s": sim_s,
        "fit_s_with_compilation": fit_s,
        "parameters": params,
    }
    print(integrator, timestep, json.dumps({k: out[k] for k in (
        "max_abs_error_in_std", "max_relative_error", "rms")}), flush=True)  # fmt: skip
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--plants", default="finger,finger3", help="comma-separated presets")
    p.add_argument("--t-final", type=float, default=1.0, help="record length, s")
    p.add_argument("--coarse", type=float, default=1e-4, help="MuJoCo step of the coarse cases")
    p.add_argument("--out", default="docs/benchmarks/identify_mujoco.json")
    args = p.parse_args(argv)
    import mujoco

    record = {
        "factors": FACTORS,
        "t_final_s": args.t_final,
        "dt_s": 1e-3,
        "mujoco_version": mujoco.__version__,
        "plants": {},
    }
    for name in args.plants.split(","):
        nominal = jf.plants.get(name)
        true = nominal._replace(**{k: getattr(nominal, k) * v for k, v in FACTORS.items()})
        t, tau = jf.identify.excitation(nominal, t_final=args.t_final)
        print(name, flush=True)
        cases = [case(nominal, true, t, tau, "RK4", 1e-5)]
        for integrator in ("Euler", "implicitfast", "implicit"):
            cases.append(case(nominal, true, t, tau, integrator, args.coarse))
        record["plants"][name] = {"fit_substeps": cases[0]["fit_substeps"], "cases": cases}
    record["environment"] = provenance.environment()
    given = sys.argv[1:] if argv is None else list(argv)
    record["command"] = ["python", "benchmarks/identify_mujoco.py", *given]
    provenance.atomic_write_json(args.out, record)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
