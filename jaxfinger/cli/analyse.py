"""`jaxfinger analyse`: poles and margins of a controller's sampled closed loop at a posture.

jaxfinger analyse --controller ndo_pid --at 0.3
jaxfinger analyse --controller ndo_erlsmc --gains out/best_gains.json --out margins.json

Runs in float64 (`jaxfinger.sim.margins.analyse`): closed-loop poles with `wn` and `zeta`,
gain and phase margins of the loop broken at the actuator, the sensitivity peak. A switching
law (NDO-NFTSM; NA-SMC with `phi = 0`) is refused in one line; `--phi W` analyses the
boundary-layer law of NA-SMC instead.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from .common import CLIError, add_plant_file_option, plant_of
from .gains import load_gains

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register `analyse` on an `add_subparsers()` object; its `func` default is `run`."""
    p = subparsers.add_parser(
        "analyse",
        help="closed-loop poles, gain and phase margins and Ms of a controller at a posture",
        description=(
            "Linearise the sampled closed loop (plant + observer + controller, by autodiff) "
            "about a posture and report its poles, the gain and phase margins of the loop "
            "broken at the actuator and the sensitivity peak."
        ),
    )
    p.add_argument(
        "--plant", default="finger", help="plant preset, joint or tendon (default: finger)"
    )
    add_plant_file_option(p)
    p.add_argument("--controller", default="ndo_pid", help="controller (default: ndo_pid)")
    p.add_argument("--gains", default=None, help="gain overrides: JSON object or a JSON file")
    p.add_argument("--phi", type=float, default=None, help="boundary layer of a sign term")
    p.add_argument("--at", type=float, default=0.3, help="posture, rad (default 0.3)")
    p.add_argument("--out", default=None, help="also write the results to this .json file")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    import jax

    from .. import controllers
    from ..dynamics import plants
    from ..io import provenance
    from ..sim import margins

    if args.out is not None:
        if not args.out.endswith(".json"):
            raise CLIError(f"--out must name a .json file, got {args.out!r}")
        if os.path.isfile(args.out) and not args.force:
            raise CLIError(f"--out {args.out} exists; pass --force to overwrite it")
    if not np.isfinite(args.at):
        raise CLIError(f"--at must be a finite angle in rad, got {args.at}")
    with jax.enable_x64(True):
        plant, plant_name = plant_of(args)
        try:
            ctrl = controllers.get(args.controller)
        except ValueError as err:
            raise CLIError(err) from None
        n = plants.n_joints(plant)
        gains = ctrl.default_gains if args.gains is None else load_gains(args.gains, ctrl, n)
        if args.phi is not None:
            if "phi" not in gains._fields:
                raise CLIError(f"--phi: {ctrl.name} has no boundary-layer gain phi")
            gains = gains._replace(phi=args.phi)
        try:
            res = margins.analyse(plant, ctrl, gains, at=args.at)
        except (ValueError, NotImplementedError) as err:
            raise CLIError(err) from None
    print(f"{ctrl.name} on {plant_name} at q = {args.at:g} rad (dt = {res.dt:g} s, float64)")
    print(f"  max |z| = {res.spectral_radius:.6f} ({'stable' if res.stable else 'not stable'})")
    for i in range(len(res.gain_margin)):
        gm, low = res.gain_margin[i], res.gain_margin_lower[i]
        print(
            f"  joint {i}: GM {20 * np.log10(gm):.2f} dB at {res.gain_margin_freq[i]:.1f} rad/s, "
            f"lower GM {20 * np.log10(low) if low > 0 else -np.inf:.2f} dB, PM "
            f"{res.phase_margin[i]:.1f} deg at {res.phase_margin_freq[i]:.1f} rad/s"
        )
    print(f"  Ms = {res.ms:.3f} at {res.ms_freq:.1f} rad/s")
    for z, wn, zeta in list(zip(res.poles, res.wn, res.damping, strict=True))[:4]:
        print(f"  pole |z| {abs(z):.6f}  wn {wn:.3g} rad/s  zeta {zeta:.3f}")
    if args.out is not None:
        result = {
            k: getattr(res, k) for k in res._fields if k not in ("freq", "loop_gain", "poles")
        }
        result["poles_real"], result["poles_imag"] = res.poles.real, res.poles.imag
        record = provenance.collect(
            {"plant": plant_name, "controller": ctrl.name, "gains": gains._asdict(), "at": args.at},
            result=result,
        )
        try:
            provenance.atomic_write_json(args.out, record)
        except OSError as err:
            raise CLIError(f"cannot write --out {args.out}: {err.strerror}") from None
        print(f"wrote {args.out}")
    return 0
