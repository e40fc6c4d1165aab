"""Where do robust-tuned optima sit: in the default search boxes and in much wider ones?

The measurement behind the widened default ranges of issue 14 (the `SEARCH_SPACE` comments of
`jaxfinger/controllers/*.py`). For each controller and seed 0, 1: `jf.tune` with its robust
defaults (8 training noise seeds of `gaussian_noise(seed)`, 16 held-out seeds), 20 particles x
20 iterations, 2 s, in `--box default` (the controller's `SEARCH_SPACE`) and in `WIDE`.
Prints the optimum, the training and held-out cost, and the gains on a face of the box.

    python benchmarks/search_boxes.py [--controllers ndo_pid,...] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

#: 10-100x wider than the ranges before issue 14 (beyond the physical ceilings on purpose).
WIDE = {
    "ndo_pid": {"kp": (1.0, 1e6), "kd": (0.1, 3e3), "K": (5.0, 5e3)},
    "ndo_erlsmc": {"c": (1.0, 1e4), "k": (1.0, 1e4), "K": (5.0, 5e3)},
    "na_smc": {"c": (1.0, 1e4), "gamma1": (1e-4, 1e3), "eta": (1e-3, 1e4)},
    "ndo_nftsm": {"beta": (1e-4, 1.0), "k1": (1.0, 1e4), "K": (5.0, 5e3)},
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--controllers", default=",".join(WIDE))
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    import jax

    import jaxfinger as jf
    from jaxfinger import tuning

    plant = jf.plants.finger()
    out = {"settings": {"particles": 20, "iterations": 20, "t_final": 2.0}, "load": os.getloadavg()}
    for name in args.controllers.split(","):
        ctrl = jf.controllers.get(name)
        for which in ("default", "wide"):
            bounds = WIDE[name] if which == "wide" else None
            space = tuning.search_space(ctrl, bounds=bounds)
            for seed in (0, 1):
                t = time.perf_counter()
                res = tuning.tune(
                    plant,
                    ctrl,
                    jf.scenarios.gaussian_noise(seed=seed),
                    key=jax.random.PRNGKey(seed),
                    space=space,
                    n_particles=20,
                    n_iterations=20,
                    t_final=2.0,
                )
                x = {n: float(getattr(res.gains, n)) for n in space.names}
                out[f"{name}/{which}/{seed}"] = row = {
                    "box": {n: [lo, hi] for n, lo, hi in zip(*space[:3], strict=True)},
                    "x": x,
                    "train": float(res.cost.train),
                    "holdout": float(res.cost_holdout),
                    "holdout_se": float(res.cost_holdout_se),
                    "on_face": res.on_face,
                    "wall_s": time.perf_counter() - t,
                }
                print(
                    name,
                    which,
                    seed,
                    {k: f"{v:.4g}" for k, v in x.items()},
                    f"train {row['train']:.5g} held-out {row['holdout']:.5g} "
                    f"± {row['holdout_se']:.2g}",
                    row["on_face"],
                    flush=True,
                )
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1, default=str)
    return 0


if __name__ == "__main__":
    sys.exit(main())
