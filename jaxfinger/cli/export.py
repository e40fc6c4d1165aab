"""`jaxfinger export`: a plant preset as a MuJoCo model (MJCF).

jaxfinger export --plant finger3 --mjcf finger3.xml
jaxfinger export --plant finger_tendon --mjcf tendon.xml --timestep 1e-5

The preset is built in float64 whatever `--x64` says, so the file carries its exact numbers
(float32 would write g = 9.8100004...). Written atomically by `jf.plants.to_mjcf`; a bad
name, timestep or path is one line, exit 2, and nothing is written.
"""

from __future__ import annotations

import argparse
import os

from .common import CLIError, require_positive

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register `export` on an `add_subparsers()` object; its `func` default is `run`."""
    p = subparsers.add_parser(
        "export",
        help="write a plant preset as a MuJoCo MJCF model",
        description=(
            "Write a plant preset (joint plant or tendon plant) as a MuJoCo MJCF model: the "
            "same physics, for MuJoCo's viewer or a cross-check (jf.plants.to_mjcf)."
        ),
    )
    p.add_argument("--plant", default="finger", help="plant preset (default: finger)")
    p.add_argument("--mjcf", required=True, help="output .xml file")
    p.add_argument(
        "--timestep", type=float, default=1e-5, help="MuJoCo's RK4 step, s (default 1e-5)"
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing --mjcf file")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    import jax

    from ..dynamics import plants

    require_positive(args.timestep, "--timestep", " s")
    if not args.mjcf.endswith(".xml"):
        raise CLIError(f"--mjcf must name a .xml file, got {args.mjcf!r}")
    if os.path.isfile(args.mjcf) and not args.force:
        raise CLIError(f"--mjcf {args.mjcf} exists; pass --force to overwrite it")
    folder = os.path.dirname(os.path.abspath(args.mjcf))
    if not os.path.isdir(folder):
        raise CLIError(f"--mjcf: folder {folder} does not exist")
    try:
        with jax.enable_x64(True):
            plants.to_mjcf(plants.get(args.plant), args.mjcf, timestep=args.timestep)
    except (ValueError, OSError) as err:
        raise CLIError(err) from None
    print(f"wrote {args.mjcf} ({args.plant}, MuJoCo MJCF)")
    return 0
