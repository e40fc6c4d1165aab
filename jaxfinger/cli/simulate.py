"""`jaxfinger simulate`: one closed loop, every trajectory array and its provenance in a `.npz`.

jaxfinger simulate --list
jaxfinger simulate --controller ndo_nftsm --scenario gaussian_noise --out run.npz --plot run.png
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence

from .common import CLIError, add_plant_file_option, plant_of, require_positive
from .gains import load_gains

__all__ = ["add_parser", "run"]

_CONTROLLER_OPTIONS = {"ndo_nftsm": "surface=sig|tanh", "na_smc": "adaptation=divide|multiply"}


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register `simulate` on an `add_subparsers()` object; its `func` default is `run`."""
    p = subparsers.add_parser(
        "simulate",
        help="simulate one closed loop and save every trajectory array with its provenance",
        description=(
            "Simulate one controller on one plant and scenario; write all Trajectory arrays "
            "(including the disturbance per plant substep) and a provenance JSON string to an "
            ".npz file, enough for another simulator to replay the run exactly."
        ),
    )
    p.add_argument("--list", action="store_true", help="print the valid names and exit")
    p.add_argument("--plant", default="finger", help="plant preset (default: finger)")
    add_plant_file_option(p)
    p.add_argument("--controller", default="ndo_nftsm", help="controller (default: ndo_nftsm)")
    p.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="controller option, e.g. surface=tanh (ndo_nftsm), adaptation=multiply (na_smc)",
    )
    p.add_argument(
        "--scenario", default="gaussian_noise", help="scenario preset (default: gaussian_noise)"
    )
    p.add_argument(
        "--gains",
        default=None,
        help="gain overrides: a JSON object, e.g. '{\"k1\": 20}', or a path to a JSON file "
        '(a flat object, or one with a "gains" object, as `jaxfinger tune` writes)',
    )
    p.add_argument("--t-final", type=float, default=6.0, help="horizon, s (default 6)")
    p.add_argument("--dt", type=float, default=1e-3, help="control period, s (default 1e-3)")
    p.add_argument(
        "--substeps", type=int, default=None, help="plant substeps per period (default: auto)"
    )
    p.add_argument("--integrator", default="rk4", help="rk4 (default) or euler")
    p.add_argument("--seed", type=int, default=0, help="noise seed: key PRNGKey(seed) (default 0)")
    p.add_argument("--out", default=None, help="output .npz file (required unless --list)")
    p.add_argument(
        "--plot", default=None, help="also draw an overview figure to this .png, .pdf or .svg"
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing --out / --plot file")
    p.set_defaults(func=run)
    return p


def _names_listing() -> str:
    from .. import controllers
    from ..dynamics import integrators, plants
    from ..sim import scenarios

    lines = [f"plants: {', '.join(plants.PRESETS)}", "controllers:"]
    lines.insert(1, f"tendon plants: {', '.join(plants.TENDON_PRESETS)}")
    for name in controllers.NAMES:
        ctrl = controllers.get(name)
        opt = f" [option {_CONTROLLER_OPTIONS[name]}]" if name in _CONTROLLER_OPTIONS else ""
        lines.append(f"  {name}{opt}: {ctrl.description}")
        for gain, value in ctrl.default_gains._asdict().items():
            lines.append(f"    {gain} = {value:g}  allowed {ctrl.bounds[gain].describe()}")
    lines.append(f"scenarios: {', '.join(scenarios.PRESETS)}")
    lines.append(f"integrators: {', '.join(integrators.INTEGRATORS)}")
    return "\n".join(lines)


def _parse_options(items: Sequence[str]) -> dict[str, str]:
    """`--option KEY=VALUE` items as a dict."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise CLIError(f"--option expects KEY=VALUE, got {item!r}")
        out[key.strip()] = value.strip()
    return out


def _build_scenario(name: str, seed: int):
    import jax

    from ..sim import scenarios

    scen = scenarios.get(name)
    return scen._replace(key=jax.random.PRNGKey(seed))


#: Figure formats `--plot` accepts (by suffix).
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def _check_outputs(args) -> None:
    """Formats by suffix, and no silent overwrite, before any work."""
    if os.path.splitext(args.out)[1].lower() != ".npz":
        raise CLIError(f"--out must name a .npz file (the trajectory arrays), got {args.out!r}")
    if args.plot is not None and os.path.splitext(args.plot)[1].lower() not in PLOT_SUFFIXES:
        raise CLIError(f"--plot must name a {', '.join(PLOT_SUFFIXES)} file, got {args.plot!r}")
    if args.plot is not None and os.path.abspath(args.plot) == os.path.abspath(args.out):
        raise CLIError("--plot and --out must be different files")
    for option, path in (("--out", args.out), ("--plot", args.plot)):
        if path is not None and os.path.isfile(path) and not args.force:
            raise CLIError(f"{option} {path} exists; pass --force to overwrite it")


def _check_memory(cfg, n_joints: int) -> None:
    """Refuse a trajectory larger than `numbers.MAX_TRAJECTORY_BYTES` (it is kept in memory)."""
    import jax.numpy as jnp

    from ..io import numbers

    size = numbers.trajectory_bytes(cfg.n_steps, n_joints, cfg.substeps, jnp.result_type(float))
    if size > numbers.MAX_TRAJECTORY_BYTES:
        raise CLIError(
            f"--t-final: the trajectory of {cfg.n_steps} steps x {cfg.substeps} substeps would "
            f"take {size / 1e9:.3g} GB of memory, more than the "
            f"{numbers.MAX_TRAJECTORY_BYTES / 1e9:.3g} GB limit; shorten --t-final or "
            "lengthen --dt"
        )


def run(args) -> int:
    """Run `jaxfinger simulate` for parsed arguments; returns the exit status."""
    if args.list:
        print(_names_listing())
        return 0
    if args.out is None:
        raise CLIError("simulate needs --out FILE.npz (or --list)")
    from ..io import numbers

    try:
        numbers.check_seed(args.seed, "--seed")
    except ValueError as err:
        raise CLIError(err) from None
    require_positive(args.t_final, "--t-final", "s")
    _check_outputs(args)
    from .. import controllers
    from ..controllers.base import gains_to_dict
    from ..dynamics import models, plants
    from ..io import files, provenance
    from ..sim import metrics, rollout
    from ..sim.config import SimConfig

    try:
        plant, plant_name = plant_of(args)
        options = _parse_options(args.option)
        ctrl = controllers.get(args.controller, **options)
        scen = _build_scenario(args.scenario, args.seed)
        # Validated once: by `load_gains` (Table 1 defaults are valid by construction).
        n_joints = plants.n_joints(plant)
        gains = ctrl.default_gains if args.gains is None else load_gains(args.gains, ctrl, n_joints)
        cfg = SimConfig(
            t_final=args.t_final, dt=args.dt, substeps=args.substeps, integrator=args.integrator
        )
        if models.is_tendon(plant):  # a tendons.TendonPlant
            from ..dynamics import tendons

            cfg = tendons.resolve_config(cfg, plant)
        else:
            cfg = cfg.resolve(plant)
        _check_memory(cfg, n_joints)
        out = files.check_writable_file(args.out)
        plot = None if args.plot is None else files.check_writable_file(args.plot)
    except (ValueError, OSError) as err:
        raise CLIError(err) from None

    model = "rigid" if cfg.rigid else "flexible"
    if models.is_tendon(plant):
        model = "tendon"
    t0 = time.perf_counter()
    try:
        traj = rollout.simulate(plant, ctrl, gains, scen, cfg)
        traj.q.block_until_ready()
    except ValueError as err:
        raise CLIError(err) from None
    wall = time.perf_counter() - t0
    summary = metrics.summary(traj)
    import jax.numpy as jnp

    dtype = str(jnp.result_type(plant.jbar))
    record = provenance.collect(
        {
            "plant_name": plant_name,
            "plant": plant,
            "controller": args.controller,
            "controller_options": options,
            "controller_registry_name": ctrl.name,
            "gains": gains_to_dict(gains),
            "scenario_name": args.scenario,
            "scenario": scen,
            "seed": args.seed,
            "t_final": args.t_final,
            "dt": cfg.dt,
            "n_steps": cfg.n_steps,
            "substeps": cfg.substeps,
            "integrator": cfg.integrator,
            "model": model,
            "dtype": dtype,
            "conventions": {
                "time": "row k holds the state at t_k = k dt, before the step",
                "tau": "applied (clipped) torque, held over [t_k, t_k + dt)",
                "tau_d": "disturbance of substep j of step k, held over that substep; enters "
                "the link side of eq. (1) with a + sign next to J q''",
                "e": "q_ref - q",
                "d": "tau - Jbar q''(t_k+), the lumped disturbance of eq. (4)",
            },
        },
        seeds=[args.seed],
        wall_times={"simulate_incl_compile": wall},
        summary=summary,
    )
    arrays = {name: getattr(traj, name) for name in traj._fields}
    files.atomic_savez(out, **arrays, provenance=provenance.dumps(record))
    print(f"wrote {out}")
    if plot is not None:
        from .. import plotting

        fig = plotting.trajectory_figure(
            traj,
            title=f"{ctrl.name} on {plant_name}, scenario {args.scenario} (seed {args.seed})",
            label=ctrl.name,
        )
        plotting.save_figure(fig, plot)
        print(f"wrote {plot}")
    width = max(map(len, summary))
    for key, value in summary.items():
        shown = value if isinstance(value, bool) else f"{value:.6g}"
        print(f"  {key:<{width}}  {shown}")
    return 0
