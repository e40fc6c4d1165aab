"""`jaxfinger export`: a plant preset as a MuJoCo model (MJCF).

jaxfinger export --plant finger3 --mjcf finger3.xml
jaxfinger export --plant finger_tendon --mjcf tendon.xml --timestep 1e-5
jaxfinger export --plant finger_tendon --contact-at 0.6 --mjcf grasp.xml

The preset is built in float64 whatever `--x64` says, so the file carries its exact numbers
(float32 would write g = 9.8100004...). `--contact-at Q` (tendon plants) adds the fingertip
contact object of `tendon_rollout.grasp_setup`: `contact.above(lengths, Q)`, a surface the tip
touches at joint angles `Q` rad, its default stiffness, damping and friction. Written
atomically by `jf.plants.to_mjcf`; a bad name, timestep, angle or path is one line, exit 2, and
nothing is written.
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
    p.add_argument(
        "--contact-at",
        type=float,
        default=None,
        metavar="Q",
        help="tendon plants: add a contact object the fingertip touches at joint angles Q rad",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing --mjcf file")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    import jax
    import numpy as np

    from ..dynamics import contact, models, plants

    require_positive(args.timestep, "--timestep", " s")
    if args.contact_at is not None and not np.isfinite(args.contact_at):
        raise CLIError(f"--contact-at must be a finite angle in rad, got {args.contact_at}")
    if not args.mjcf.endswith(".xml"):
        raise CLIError(f"--mjcf must name a .xml file, got {args.mjcf!r}")
    if os.path.isfile(args.mjcf) and not args.force:
        raise CLIError(f"--mjcf {args.mjcf} exists; pass --force to overwrite it")
    folder = os.path.dirname(os.path.abspath(args.mjcf))
    if not os.path.isdir(folder):
        raise CLIError(f"--mjcf: folder {folder} does not exist")
    try:
        with jax.enable_x64(True):
            plant = plants.get(args.plant)
            if args.contact_at is not None:
                if not models.is_tendon(plant):
                    raise CLIError(
                        f"--contact-at: {args.plant} is a joint plant; only tendon plants "
                        f"({', '.join(sorted(models.TENDON_PRESETS))}) have a contact object"
                    )
                obj = contact.above(plant.link.length, args.contact_at)
                plant = models.check(plant._replace(contact=obj))
            plants.to_mjcf(plant, args.mjcf, timestep=args.timestep)
    except (ValueError, OSError) as err:
        raise CLIError(err) from None
    print(f"wrote {args.mjcf} ({args.plant}, MuJoCo MJCF)")
    return 0
