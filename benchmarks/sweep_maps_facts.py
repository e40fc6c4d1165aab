"""The figures docs/sweeps.md quotes about the maps, read from the CSVs `sweep_maps.py` wrote.

    python benchmarks/sweep_maps_facts.py [--maps docs/sweeps]   # writes docs/sweeps/facts.json

Each entry is one sentence of "What the maps say about the paper's claims", computed here so
the page quotes a file, not a hand copy: the count of rollouts and diverged ones, the worst MSE,
the inertia-robustness ranges at the paper's noise level, the ranking of the four laws at every
point, the observer-gain figures at the default tendon stiffness, the high-K oscillation band,
and the MSE over the control period.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from jaxfinger.io import provenance  # noqa: E402

RANKING = ("ndo_nftsm", "ndo_erlsmc", "ndo_pid", "na_smc")  # best first, as the paper says
OBSERVER = ("ndo_nftsm", "ndo_erlsmc", "ndo_pid")


def _read(path: str) -> dict:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = {}
    for key in rows[0]:
        col = [r[key] for r in rows]
        try:
            out[key] = np.asarray(col, float)
        except ValueError:
            out[key] = np.asarray(col)
    return out


def _nearest(values: np.ndarray, target: float) -> float:
    grid = np.unique(values)
    return float(grid[np.argmin(np.abs(grid - target))])


def _ranking_holds(t: dict, axes: tuple[str, str]) -> tuple[int, int]:
    """(points where the four MSEs are ordered as RANKING, points)."""
    by = {c: {} for c in RANKING}
    for i, c in enumerate(t["controller"]):
        if c in by:
            by[c][(t[axes[0]][i], t[axes[1]][i])] = t["mse"][i]
    points = sorted(by[RANKING[0]])
    pairs = list(zip(RANKING[:-1], RANKING[1:], strict=True))
    held = sum(all(by[a][p] < by[b][p] for a, b in pairs) for p in points)
    return int(held), len(points)


def facts(folder: str) -> dict:
    names = ("stiffness_x_K", "stiffness_x_gamma1_na_smc", "period_x_stiffness", "inertia_x_noise")
    maps = {n: _read(os.path.join(folder, f"{n}.csv")) for n in names}
    out: dict = {}
    out["rollouts"] = int(sum(len(t["mse"]) for t in maps.values()))
    out["diverged"] = int(sum((t["diverged"] == "true").sum() for t in maps.values()))
    out["max_mse"] = {n: float(np.nanmax(t["mse"])) for n, t in maps.items()}

    # Inertia robustness at the paper's noise level (std 0.1), inertia 0.8-1.2.
    t = maps["inertia_x_noise"]
    noise = _nearest(t["scenario.disturbance.noise_std"], 0.1)
    inside = (t["scenario.inertia_scale"] >= 0.8) & (t["scenario.inertia_scale"] <= 1.2)
    rows = (t["scenario.disturbance.noise_std"] == noise) & inside
    out["inertia"] = {"noise_std": noise}
    for c in RANKING:
        r = rows & (t["controller"] == c)
        lowest = t["scenario.inertia_scale"][r][np.argmin(t["mse"][r])]
        out["inertia"][c] = {
            "inertia_range": [
                float(t["scenario.inertia_scale"][r].min()),
                float(t["scenario.inertia_scale"][r].max()),
            ],  # fmt: skip
            "mse_range": [float(t["mse"][r].min()), float(t["mse"][r].max())],
            "lowest_at_inertia": float(lowest),
        }
    held, n = _ranking_holds(t, ("scenario.inertia_scale", "scenario.disturbance.noise_std"))
    out["ranking_inertia_x_noise"] = {"held": held, "points": n}
    held, n = _ranking_holds(maps["period_x_stiffness"], ("config.dt", "plant.tendon_stiffness"))
    out["ranking_period_x_stiffness"] = {"held": held, "points": n}

    # Observer gain K at the default stiffness (5 N m/rad): the Table 1 K (40.2) and the best K.
    t = maps["stiffness_x_K"]
    ks = _nearest(t["plant.tendon_stiffness"], 5.0)
    k_table = _nearest(t["gains.K"], 40.2)
    nftsm = t["controller"] == "ndo_nftsm"
    at_ks = nftsm & (t["plant.tendon_stiffness"] == ks)
    table = at_ks & (t["gains.K"] == k_table)
    best = np.argmin(np.where(at_ks, t["mse"], np.inf))
    out["observer_gain"] = {
        "stiffness": ks,
        "table1_K_grid": k_table,
        "nftsm_mse_table1_K": float(t["mse"][table][0]),
        "nftsm_max_mse_table1_K_all_stiffness": float(
            t["mse"][nftsm & (t["gains.K"] == k_table)].max()
        ),
        "nftsm_best_K": float(t["gains.K"][best]),
        "nftsm_best_mse": float(t["mse"][best]),
        "ratio_table1_over_best": float(t["mse"][table][0] / t["mse"][best]),
    }
    for c in ("ndo_erlsmc", "ndo_pid"):
        r = (t["controller"] == c) & (t["plant.tendon_stiffness"] == ks)
        out["observer_gain"][f"{c}_best_K"] = float(t["gains.K"][r][np.argmin(t["mse"][r])])
    # Where each observer-based law oscillates against the torque limit (MSE above 0.3 rad^2):
    # per controller, {K: [tendon stiffness values]} of the points above.
    high = t["mse"] > 0.3
    out["oscillation"] = {
        "threshold_mse": 0.3,
        "points_above": int(high.sum()),
        "points": len(t["mse"]),
        "mse_range_above": [float(t["mse"][high].min()), float(t["mse"][high].max())]
        if high.any()
        else None,
        "max_error_above": float(t["max_error"][high].max()) if high.any() else None,
    }
    for c in OBSERVER:
        r = high & (t["controller"] == c)
        out["oscillation"][c] = {
            f"{k:.4g}": [
                float(x) for x in np.sort(t["plant.tendon_stiffness"][r & (t["gains.K"] == k)])
            ]
            for k in np.unique(t["gains.K"][r])
        }

    # Control period at the default stiffness (nearest grid value).
    t = maps["period_x_stiffness"]
    ks = _nearest(t["plant.tendon_stiffness"], 5.0)
    out["period"] = {"stiffness": ks}
    for c in ("ndo_nftsm", "ndo_pid"):
        r = (t["controller"] == c) & (t["plant.tendon_stiffness"] == ks)
        order = np.argsort(t["config.dt"][r])
        out["period"][c] = {
            "dt": [float(x) for x in t["config.dt"][r][order]],
            "mse": [float(x) for x in t["mse"][r][order]],
        }
    out["period"]["unstable"] = int((t["status"] == "unstable").sum())
    out["period"]["substeps_range"] = [int(t["substeps"].min()), int(t["substeps"].max())]
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--maps", default=os.path.join(ROOT, "docs", "sweeps"))
    args = p.parse_args(argv)
    record = facts(args.maps)
    record["command"] = [sys.executable, *sys.argv]
    path = os.path.join(args.maps, "facts.json")
    provenance.atomic_write_json(path, record)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
