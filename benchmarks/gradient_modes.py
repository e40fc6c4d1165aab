"""Forward or reverse mode for a tuning cost: wall time against tuned numbers x batch size.

`jf.value_and_grad(mode="forward")` pushes one tangent per tuned number through the forward
scan, so its lanes are `k x B` (k tuned numbers, B scenarios of the robust batch); reverse mode
(`jax.value_and_grad`, the scan body checkpointed) costs a fixed multiple of the `B`-rollout
forward pass. This measures both, warm, on the robust tuning objective
(`tuning.make_objective`, eq. (38), `gaussian_noise` seeds), to set where `mode="auto"` switches
(`jaxfinger/sim/gradients.FORWARD_MAX_LANES`).

    python benchmarks/gradient_modes.py [--t-final 1] [--repeats 5] [--x64]
        [--out docs/benchmarks/gradient_modes.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

CASES = (  # (plant, controller, tuned gains, per joint)
    ("finger", "ndo_nftsm", ("beta", "k1", "K"), False),
    ("finger3", "ndo_nftsm", ("beta", "k1", "K"), False),
    ("finger3", "ndo_nftsm", ("beta", "k1", "K"), True),
    ("finger3", "ndo_pid", ("kp", "ki", "kd", "K"), True),
)
BATCHES = (1, 4, 8)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--t-final", type=float, default=1.0)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--x64", action="store_true")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)

    import jax
    import jax.numpy as jnp

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    import jaxfinger as jf
    from jaxfinger import tuning
    from jaxfinger.optim import holdout

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from workload import machine_info

    def timed(fn, *a):
        jax.block_until_ready(fn(*a))  # compile
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*a))
            times.append(time.perf_counter() - t0)
        return statistics.median(times)

    rows = []
    for plant_name, ctrl_name, names, per_joint in CASES:
        plant = getattr(jf.plants, plant_name)()
        ctrl = jf.controllers.get(ctrl_name)
        n = jf.plants.n_joints(plant)
        bounds = {"ki": (0.005, 50.0)} if "ki" in names else None
        space = tuning.search_space(
            ctrl,
            names=list(names),
            bounds=bounds,
            log={b: True for b in bounds or {}},
            per_joint=n if per_joint else None,
        )
        base = tuning.boundary_layer_gains(ctrl) if "phi" in ctrl.default_gains._fields else None
        x = jnp.asarray(tuning.from_gains(space, base if base is not None else ctrl.default_gains))
        x = jnp.clip(x, jnp.asarray(space.lower), jnp.asarray(space.upper))
        for b in BATCHES:
            batch = holdout.training_batch(plant, jf.scenarios.gaussian_noise(seed=0), b)
            prob = tuning.make_objective(
                plant, ctrl, batch, space, base_gains=base, t_final=args.t_final
            )
            fwd_pass = jax.jit(prob.fitness)
            forward = jax.jit(jf.value_and_grad(prob.fitness, mode="forward"))
            reverse = jax.jit(jf.value_and_grad(prob.fitness, mode="reverse"))
            t_pass = timed(fwd_pass, x, prob.data)
            t_f = timed(forward, x, prob.data)
            t_r = timed(reverse, x, prob.data)
            row = {
                "plant": plant_name,
                "controller": ctrl_name,
                "k": space.dim,
                "batch": b,
                "lanes": space.dim * b,
                "forward_pass_s": t_pass,
                "forward_mode_s": t_f,
                "reverse_mode_s": t_r,
                "forward_over_reverse": t_f / t_r,
                "load": os.getloadavg()[0],
            }
            rows.append(row)
            print(
                f"{plant_name:8s} {ctrl_name:9s} k={space.dim:2d} B={b}: "
                f"pass {t_pass * 1e3:7.1f} ms"
                f"  forward {t_f / t_pass:5.1f}x  reverse {t_r / t_pass:5.1f}x"
                f"  forward/reverse {t_f / t_r:4.2f}  (load {row['load']:.1f})",
                flush=True,
            )
    out = {
        "benchmark": "gradient_modes",
        "command": "python benchmarks/gradient_modes.py " + " ".join(argv or sys.argv[1:]),
        "settings": vars(args),
        "dtype": "float64" if args.x64 else "float32",
        "rows": rows,
        "machine": machine_info(),
    }
    if args.out:
        from jaxfinger.io.provenance import atomic_write_json

        atomic_write_json(args.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
