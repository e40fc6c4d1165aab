"""NDO-NFTSM on the tendon finger and a grasp (docs/studies/tendons.md).

    python benchmarks/tendon_study.py [--out docs/benchmarks/tendon_study.json] [--smoke]

float64, RK4 with the recommended substeps, 1 ms control period, seed 0, Table 1 gains. Rows:
`finger` / `finger_tendon` (with and without stops, with `f_internal = f_min`) over 6 s on the
paper's `gaussian_noise`, an in-range reference `0.65 + 0.6 sin t` with the same noise and the
literal -5 N m step; `finger3` / `finger3_tendon` over 2 s, in range and step. Per row:
`metrics.summary`, the joint range reached, and for tendon plants `tendon_rollout.limit_stats`
and the highest tension. Grasp (`grasp_setup(finger_tendon())`, 1.5 s, window 0.5-1.5 s, target
2 N): NDO-NFTSM (Table 1 and `phi = 0.01`), NDO-PID; and NDO-NFTSM at 40 substeps against the
recommended count. About 3 min on 2 cores; `--smoke` runs 0.2 s horizons (tests).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import jaxfinger as jf  # noqa: E402

TARGET_FORCE = 2.0  # N, grasp metric reference
GRASP_WINDOW = 0.5  # s, start of the grasp metric window
CHECK_SUBSTEPS = 40  # grasp run compared with the recommended substeps


def _plants() -> dict:
    tp, tp3 = jf.tendons.finger_tendon(), jf.tendons.finger3_tendon()

    def no_stops(p):
        return p._replace(stop_stiffness=0 * p.stop_stiffness, stop_damping=0 * p.stop_damping)

    return {
        "finger": jf.plants.finger(),
        "finger_tendon": tp,
        "finger_tendon_no_stops": no_stops(tp),
        "finger_tendon_f_internal_f_min": tp._replace(f_internal=tp.f_min[0]),
        "finger3": jf.plants.finger3(),
        "finger3_tendon": tp3,
    }


def _scenarios() -> dict:
    sc = jf.scenarios
    return {
        "gaussian_noise": sc.gaussian_noise(seed=0),
        "in_range": sc.gaussian_noise(seed=0)._replace(reference=sc.sine(0.6, offset=0.65)),
        "step": sc.step_disturbance(),
    }


ROWS = (  # (plant, scenario, horizon s)
    ("finger", "gaussian_noise", 6.0),
    ("finger_tendon", "gaussian_noise", 6.0),
    ("finger_tendon_no_stops", "gaussian_noise", 6.0),
    ("finger", "in_range", 6.0),
    ("finger_tendon", "in_range", 6.0),
    ("finger_tendon_f_internal_f_min", "in_range", 6.0),
    ("finger", "step", 6.0),
    ("finger_tendon", "step", 6.0),
    ("finger_tendon_no_stops", "step", 6.0),
    ("finger3", "in_range", 2.0),
    ("finger3_tendon", "in_range", 2.0),
    ("finger3", "step", 2.0),
    ("finger3_tendon", "step", 2.0),
)


def _list(x) -> list:
    return np.asarray(x, dtype=float).ravel().tolist()


def _row(plant, scen, t_final: float) -> dict:
    ctrl = jf.controllers.get("ndo_nftsm")
    traj = jf.simulate(plant, ctrl, scenario=scen, t_final=t_final)
    s = jf.metrics.summary(traj)
    q = np.asarray(traj.q)
    out = {
        "mse": s["mse"],
        "chattering_index": s["chattering_index"],
        "peak_torque": s["peak_torque"],
        "q_range": [float(q.min()), float(q.max())],
        "diverged": s["diverged"],
        "t_diverged": float(np.asarray(traj.t_diverged)),
    }
    if isinstance(traj, jf.tendon_rollout.TendonTrajectory):
        lim = jf.tendon_rollout.limit_stats(traj)
        out.update({k: _list(v) for k, v in lim.items()})
        out["max_tension"] = _list(np.max(np.asarray(traj.tension), axis=0))
        out["substeps"] = int(np.asarray(traj.tau_d).shape[1])
    return out


def _grasp(t_final: float) -> dict:
    tr = jf.tendon_rollout
    tpc, grasp = tr.grasp_setup(jf.tendons.finger_tendon())
    nftsm, pid = jf.controllers.get("ndo_nftsm"), jf.controllers.get("ndo_pid")
    runs = {
        "ndo_nftsm": (nftsm, nftsm.default_gains),
        "ndo_nftsm_phi_0.01": (nftsm, nftsm.gains(phi=0.01)),
        "ndo_pid": (pid, pid.default_gains),
    }
    out, trajs = {}, {}
    for name, (ctrl, gains) in runs.items():
        traj = jf.simulate(tpc, ctrl, gains, grasp, t_final=t_final)
        stats = tr.contact_stats(traj, target_force=TARGET_FORCE, t_start=GRASP_WINDOW)
        out[name] = {k: float(v) for k, v in stats.items()}
        out[name]["final_tau"] = float(np.asarray(traj.tau)[-1, 0])
        out[name]["final_q"] = float(np.asarray(traj.q)[-1, 0])
        out[name]["torque_limit"] = float(np.asarray(tpc.torque_limit)[0])
        out[name]["substeps"] = int(np.asarray(traj.tau_d).shape[1])
        trajs[name] = traj
    fine = jf.simulate(tpc, nftsm, scenario=grasp, t_final=t_final, substeps=CHECK_SUBSTEPS)
    ref = trajs["ndo_nftsm"]
    out["substep_check"] = {
        "substeps": [out["ndo_nftsm"]["substeps"], CHECK_SUBSTEPS],
        "max_q_diff": float(np.max(np.abs(np.asarray(fine.q) - np.asarray(ref.q)))),
        "max_force_diff": float(
            np.max(np.abs(np.asarray(fine.contact_force) - np.asarray(ref.contact_force))[:, 0])
        ),
    }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/benchmarks/tendon_study.json")
    parser.add_argument("--smoke", action="store_true", help="0.2 s horizons (tests)")
    args = parser.parse_args(argv)
    from jaxfinger.io.progress import phase
    from jaxfinger.io.provenance import atomic_write_json, environment

    argv = sys.argv[1:] if argv is None else argv
    uptime_before = os.getloadavg()
    start = time.perf_counter()
    plants, scens = _plants(), _scenarios()
    rows = []
    for i, (plant, scen, t_final) in enumerate(ROWS):
        phase(f"tendon study: row {i + 1}/{len(ROWS)}, {plant}, {scen}")
        horizon = 0.2 if args.smoke else t_final
        rows.append(
            {"plant": plant, "scenario": scen, "t_final": horizon}
            | _row(plants[plant], scens[scen], horizon)
        )
    phase("tendon study: grasp")
    grasp_t = 0.2 if args.smoke else 1.5
    grasp = {"t_final": grasp_t, "target_force": TARGET_FORCE, "window_start": GRASP_WINDOW}
    grasp |= _grasp(grasp_t)
    data = {
        "command": " ".join(["python benchmarks/tendon_study.py", *argv]).strip(),
        "environment": environment(),
        "load_average_at_start": list(uptime_before),
        "wall_s": time.perf_counter() - start,
        "rows": rows,
        "grasp": grasp,
    }
    atomic_write_json(args.out, data)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
