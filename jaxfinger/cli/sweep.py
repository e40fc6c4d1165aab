"""`jaxfinger sweep`: a grid or sample over named parameters; table, figure, resumable.

jaxfinger sweep --controller ndo_pid --axis plant.tendon_stiffness=log:1:1000:40 \
    --axis gains.K=log:5:500:40 --metric mse --t-final 6 --out sweep_out
jaxfinger sweep ... --out sweep_out --resume        # after Ctrl-C or a kill
"""

from __future__ import annotations

import argparse
import os

from .common import CLIError, require_positive

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register `sweep` on an `add_subparsers()` object; its `func` default is `run`."""
    p = subparsers.add_parser(
        "sweep",
        help="sweep named plant, scenario, gain and config parameters; write a table and a map",
        description=(
            "Evaluate metrics over a grid (or a random / Sobol sample) of named parameters: "
            "plant.<field>, scenario.<field> (e.g. scenario.disturbance.noise_std), "
            "gains.<gain> (data: one compiled program) and config.dt|substeps|integrator|model "
            "(static: one program per value). Writes OUT/sweep.csv, OUT/sweep.npz (with "
            "provenance) and OUT/sweep.png; chunks are saved as they finish, so --resume "
            "continues an interrupted sweep."
        ),
    )
    p.add_argument(
        "--controller",
        action="append",
        default=None,
        help="controller (repeatable; default ndo_nftsm)",
    )
    p.add_argument("--plant", default="finger", help="plant preset (default: finger)")
    p.add_argument("--scenario", default="nominal", help="scenario preset (default: nominal)")
    p.add_argument(
        "--axis",
        action="append",
        default=[],
        metavar="NAME=SPEC",
        help="an axis: NAME=lin:A:B:N, NAME=log:A:B:N or NAME=V1,V2,... (repeatable), e.g. "
        "plant.tendon_stiffness=log:1:1000:40, config.dt=0.001,0.002",
    )
    p.add_argument(
        "--metric",
        action="append",
        default=None,
        help="metric (repeatable; default paper): paper, mse, mae, iae, ise, itae, effort, "
        "peak_torque, max_error",
    )
    p.add_argument("--t-final", type=float, default=6.0, help="horizon, s (default 6)")
    p.add_argument("--dt", type=float, default=1e-3, help="control period, s (default 1e-3)")
    p.add_argument("--chunk-size", type=int, default=8192, help="rollouts per chunk (8192)")
    p.add_argument("--out", default=None, help="output folder (required)")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out")
    p.add_argument(
        "--sample",
        default="grid",
        choices=("grid", "random", "sobol"),
        help="grid (default), random or sobol",
    )
    p.add_argument("--n", type=int, default=None, help="points of a random / sobol sample")
    p.add_argument("--seed", type=int, default=0, help="seed of a random sample (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run `jaxfinger sweep` for parsed arguments; returns the exit status."""
    if args.out is None:
        raise CLIError("sweep needs --out DIR")
    if not args.out.strip():
        raise CLIError(f"--out must be a folder path (not empty), got {args.out!r}")
    if not args.axis:
        raise CLIError("sweep needs at least one --axis NAME=SPEC")
    require_positive(args.t_final, "--t-final", "s")
    require_positive(args.dt, "--dt", "s")
    if args.chunk_size < 1:
        raise CLIError(f"--chunk-size must be an integer >= 1, got {args.chunk_size}")
    if args.sample == "grid" and args.n is not None:
        raise CLIError("--n is only for --sample random or sobol")
    if args.sample != "grid" and (args.n is None or args.n < 1):
        raise CLIError(f"--sample {args.sample} needs --n N >= 1")
    if args.seed < 0:
        raise CLIError(f"--seed must be >= 0, got {args.seed}")
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise CLIError(f"--out {args.out} exists and is not a directory")
    from ..dynamics import plants
    from ..scale.axes import as_axes
    from ..scale.sweep import Sample, SweepRun, sweep
    from ..sim import scenarios
    from ..sim.config import SimConfig

    try:
        axes = as_axes(args.axis)
        plant = plants.get(args.plant)
        scenario = scenarios.get(args.scenario)
        config = SimConfig(t_final=args.t_final, dt=args.dt)
        kwargs = dict(
            controllers=args.controller or ["ndo_nftsm"],
            plant=plant,
            scenario=scenario,
            config=config,
            metrics=tuple(args.metric or ["paper"]),
            sample=Sample(args.sample, n=args.n, seed=args.seed),
        )
        run = SweepRun(
            out=args.out,
            resume=args.resume,
            chunk_size=args.chunk_size,
            progress=False if args.quiet else None,
        )
        result = sweep(axes, run=run, **kwargs)
    except (ValueError, OSError) as err:
        raise CLIError(err) from None
    out = result.out
    print(f"wrote {os.path.join(out, 'sweep.csv')} ({len(result)} rows)")
    print(f"wrote {os.path.join(out, 'sweep.npz')}")
    if len(axes) in (1, 2):
        from ..plotting.maps import plot_sweep

        metric = result.metrics[0]
        path = plot_sweep(
            result,
            metric,
            os.path.join(out, "sweep.png"),
            title=f"{metric} on {args.plant}, scenario {args.scenario}",
        )
        print(f"wrote {path}")
    status = result["status"]
    counts = {s: int((status == s).sum()) for s in ("ok", "diverged", "unstable")}
    print("  " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    for row in [i for i in range(len(result)) if status[i] == "unstable"][:5]:
        values = ", ".join(f"{a.name}={result[a.name][row]}" for a in axes)
        print(f"  unstable: {values}: needs substeps >= {result['stable_substeps'][row]}")
    return 0
