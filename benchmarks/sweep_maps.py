"""The showcase stability and robustness maps of docs/sweeps.md (issue 10, item 4).

    python benchmarks/sweep_maps.py            # full size: docs/sweeps/*.png, *.csv, maps.json
    python benchmarks/sweep_maps.py --quick    # small grids, short horizon (a smoke test)

Maps, each for the paper's four controllers on `finger()` with their Table 1 gains, scenario
`gaussian_noise` (paper Table 3: sin(t) tracking, torque noise variance 0.01 held 0.1 s), MSE:

1. tendon stiffness x observer gain K (na_smc has no observer: tendon stiffness x its adaptation
   rate gamma1 instead);
2. control period x tendon stiffness (automatic substeps per period);
3. inertia scale x noise level (noise standard deviation; the paper's 0.01 variance is 0.1).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import numpy as np

import jaxfinger as jf
from jaxfinger.io import files, provenance
from jaxfinger.plotting import maps, save_figure

OBSERVER = ("ndo_nftsm", "ndo_erlsmc", "ndo_pid")
ALL = ("ndo_nftsm", "ndo_erlsmc", "na_smc", "ndo_pid")


def _summary(res, metric="mse") -> dict:
    out = {}
    for name in res.controllers:
        rows = res["controller"] == name
        values = res[metric][rows]
        best = int(np.nanargmin(np.where(np.isfinite(values), values, np.nan)))
        out[name] = {
            "points": int(rows.sum()),
            "diverged": int(res["diverged"][rows].sum()),
            "unstable": int((res["status"][rows] == "unstable").sum()),
            f"min_{metric}": float(values[best]),
            "argmin": {a.name: float(res[a.name][rows][best]) for a in res.axes},
            f"median_{metric}": float(np.median(values[np.isfinite(values)])),
            "substeps": sorted({int(s) for s in res["substeps"][rows]}),
        }
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="small grids, 0.5 s horizon")
    p.add_argument("--out", default="docs/sweeps", help="output folder (default docs/sweeps)")
    p.add_argument("--n", type=int, default=None, help="points per continuous axis")
    p.add_argument("--t-final", type=float, default=None, help="horizon, s (default 6)")
    args = p.parse_args(argv)
    n = args.n or (4 if args.quick else 16)
    t_final = args.t_final or (0.5 if args.quick else 6.0)
    out = files.check_writable_dir(args.out)
    config = jf.SimConfig(t_final=t_final)
    scen = jf.scenarios.gaussian_noise()
    common = dict(scenario=scen, config=config, metrics=("mse", "max_error"))
    dts = "0.0005,0.001,0.002,0.005,0.01" if not args.quick else "0.001,0.005"
    ks = f"plant.tendon_stiffness=log:1:1000:{n}"
    jobs = {
        "stiffness_x_K": (OBSERVER, [ks, f"gains.K=log:5:500:{n}"]),
        "stiffness_x_gamma1_na_smc": (("na_smc",), [ks, f"gains.gamma1=log:0.005:0.5:{n}"]),
        "period_x_stiffness": (ALL, [f"config.dt={dts}", ks]),
        "inertia_x_noise": (
            ALL,
            [f"scenario.inertia_scale=lin:0.6:1.4:{n}", f"scenario.noise_std=lin:0:0.3:{n}"],
        ),
    }
    record = {"t_final": t_final, "n": n, "scenario": "gaussian_noise", "maps": {}}
    for name, (ctrls, axes) in jobs.items():
        t0 = time.perf_counter()
        res = jf.sweep(axes, ctrls, run=jf.SweepRun(chunk_size=512, progress=True), **common)
        wall = time.perf_counter() - t0
        res.to_csv(os.path.join(out, f"{name}.csv"))
        fig = maps.sweep_figure(res, "mse", title=f"MSE, {name.replace('_', ' ')} ({t_final:g} s)")
        save_figure(fig, os.path.join(out, f"{name}.png"))
        record["maps"][name] = {
            "axes": [a.spec() for a in res.axes],
            "rollouts": len(res),
            "programs": res.n_programs,
            "wall_s": round(wall, 2),
            "controllers": _summary(res),
        }
        print(f"{name}: {len(res)} rollouts, {res.n_programs} programs, {wall:.1f} s", flush=True)
    for ctrl in ("ndo_pid", "ndo_nftsm"):
        t0 = time.perf_counter()
        with jax.enable_x64(True):  # central differences need float64
            rep = jf.sensitivity(ctrl, config=jf.SimConfig(t_final=min(t_final, 2.0)))
        save_figure(maps.tornado_figure(rep), os.path.join(out, f"tornado_{ctrl}.png"))
        files.atomic_write_text(os.path.join(out, f"sensitivity_{ctrl}.txt"), rep.table() + "\n")
        record[f"sensitivity_{ctrl}_wall_s"] = round(time.perf_counter() - t0, 2)
    record["environment"] = provenance.environment()
    record["uptime"] = os.popen("uptime").read().strip()
    record["command"] = [sys.executable, *sys.argv]
    provenance.atomic_write_json(os.path.join(out, "maps.json"), record)
    print(json.dumps({k: v for k, v in record.items() if k == "uptime"}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
