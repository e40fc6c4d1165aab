"""The `jaxfinger` command line: `simulate`, `reproduce` (and `tune` when present).

    jaxfinger simulate --list
    jaxfinger simulate --controller ndo_nftsm --scenario gaussian_noise --out run.npz --plot run.png
    jaxfinger reproduce --out results/ [--quick] [--plant finger] [--seed 0] [--seeds 10]
    jaxfinger tune ...          (from `jaxfinger.tune_cli`, registered when that module exists)

Subcommands are registered by small functions (`_add_simulate`, `_add_reproduce`, then the
optional `tune_cli.add_parser`), each setting `func` (args -> exit status). Every error a user
can cause (bad name, malformed `--gains` JSON, unknown gain, gain out of range, unwritable path)
prints one line `jaxfinger: error: ...` on stderr and exits with status 2, never a traceback.

Precision: `--x64` (or the environment variable `JAX_ENABLE_X64=1`) runs in float64; the dtype
is recorded in every provenance record. `--x64` switches JAX's global flag for the rest of the
process (it must be set before arrays are created, which is why it is applied right after
parsing).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

PROG = "jaxfinger"

__all__ = ["PROG", "CLIError", "build_parser", "load_gains", "main"]


class CLIError(Exception):
    """An error the user caused: reported on one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """`ArgumentParser` whose usage errors become `CLIError` (one line, no usage dump)."""

    def error(self, message):
        raise CLIError(f"{message} (see '{self.prog} --help')")


def _one_line(message: Any) -> str:
    return " ".join(str(message).split())


def _fail(message: Any) -> int:
    print(f"{PROG}: error: {_one_line(message)}", file=sys.stderr)
    return 2


def _enable_x64(args) -> None:
    if getattr(args, "x64", False):
        import jax

        jax.config.update("jax_enable_x64", True)


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--x64",
        action="store_true",
        help="float64 simulation (also: environment variable JAX_ENABLE_X64=1)",
    )


# --- simulate ----------------------------------------------------------------------------------


def _add_simulate(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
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
    p.add_argument("--plot", default=None, help="also draw an overview figure to this PNG")
    _add_common(p)
    p.set_defaults(func=_run_simulate)
    return p


def _names_listing() -> str:
    from .. import controllers
    from ..dynamics import integrators, plants
    from ..sim import scenarios

    options = {"ndo_nftsm": "surface=sig|tanh", "na_smc": "adaptation=divide|multiply"}
    lines = [f"plants: {', '.join(plants.PRESETS)}", "controllers:"]
    for name in controllers.NAMES:
        ctrl = controllers.get(name)
        opt = f" [option {options[name]}]" if name in options else ""
        lines.append(f"  {name}{opt}: {ctrl.description}")
        for gain, value in ctrl.default_gains._asdict().items():
            lines.append(f"    {gain} = {value:g}  allowed {ctrl.bounds[gain].describe()}")
    lines.append(f"scenarios: {', '.join(scenarios.PRESETS)}")
    lines.append(f"integrators: {', '.join(integrators.INTEGRATORS)}")
    return "\n".join(lines)


def _parse_options(items: Sequence[str]) -> dict[str, str]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise CLIError(f"--option expects KEY=VALUE, got {item!r}")
        out[key.strip()] = value.strip()
    return out


def load_gains(spec: str, controller) -> Any:
    """Gains from `--gains`: a JSON object of overrides or a path to a JSON file.

    The file may hold a flat object `{gain: value}` (as `jaxfinger tune` writes
    `best_gains.json`) or an object with a `"gains"` object (and optionally `"controller"`,
    which must then match). Values are numbers (or lists of numbers, per joint).

    Raises:
      CLIError: malformed JSON, a missing file, a non-numeric value, an unknown gain name or a
        value outside the gain's allowed range.
    """
    text = spec.strip()
    if text.startswith("{"):
        source = "--gains"
    elif os.path.isfile(spec):
        source = spec
        try:
            with open(spec, encoding="utf-8") as fh:
                text = fh.read()
        except OSError as err:
            raise CLIError(f"cannot read --gains file {spec}: {err.strerror}") from None
    else:
        raise CLIError(f"--gains must be a JSON object or the path of a JSON file, got {spec!r}")
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as err:
        raise CLIError(f"malformed JSON in {source}: {err}") from None
    if not isinstance(obj, dict):
        raise CLIError(f"{source} must hold a JSON object of gains, got {type(obj).__name__}")
    if isinstance(obj.get("gains"), dict):
        owner = obj.get("controller")
        # A variant ("ndo_nftsm_tanh") accepts the gains of its base controller ("ndo_nftsm").
        if owner is not None and not controller.name.startswith(str(owner)):
            raise CLIError(f"{source} holds gains of {owner!r}, not of {controller.name!r}")
        obj = obj["gains"]

    def numeric(v):
        if isinstance(v, bool) or v is None:
            return False
        if isinstance(v, int | float):
            return True
        return isinstance(v, list) and len(v) > 0 and all(numeric(x) for x in v)

    for name, value in obj.items():
        if not numeric(value):
            raise CLIError(f"gain {name!r} in {source} must be a number, got {value!r}")
    try:
        return controller.gains(**obj)
    except (ValueError, TypeError) as err:
        raise CLIError(err) from None


def _build_scenario(name: str, seed: int):
    import jax

    from ..sim import scenarios

    scen = scenarios.get(name)
    return scen._replace(key=jax.random.PRNGKey(seed))


def _run_simulate(args) -> int:
    if args.list:
        print(_names_listing())
        return 0
    if args.out is None:
        raise CLIError("simulate needs --out FILE.npz (or --list)")
    if args.seed < 0:
        raise CLIError(f"--seed must be >= 0, got {args.seed}")
    if not (math.isfinite(args.t_final) and args.t_final > 0):
        raise CLIError(f"--t-final must be a finite number > 0 s, got {args.t_final}")
    from .. import controllers
    from ..controllers.base import gains_to_dict
    from ..dynamics import plants
    from ..io import files, provenance
    from ..sim import metrics, rollout

    try:
        plant = plants.get(args.plant)
        ctrl = controllers.get(args.controller, **_parse_options(args.option))
        scen = _build_scenario(args.scenario, args.seed)
        gains = ctrl.default_gains if args.gains is None else load_gains(args.gains, ctrl)
        ctrl.validate(gains)
        cfg = rollout.resolve_config(
            plant,
            t_final=args.t_final,
            dt=args.dt,
            substeps=args.substeps,
            integrator=args.integrator,
            model="auto",
        )
        out = files.check_writable_file(args.out)
        plot = None if args.plot is None else files.check_writable_file(args.plot)
    except (ValueError, OSError) as err:
        raise CLIError(err) from None

    model = "rigid" if cfg.rigid else "flexible"
    t0 = time.perf_counter()
    try:
        traj = rollout.simulate(
            plant,
            ctrl,
            gains,
            scen,
            t_final=args.t_final,
            dt=cfg.dt,
            substeps=cfg.substeps,
            integrator=cfg.integrator,
            model=model,
        )
        traj.q.block_until_ready()
    except ValueError as err:
        raise CLIError(err) from None
    wall = time.perf_counter() - t0
    summary = metrics.summary(traj)
    import jax.numpy as jnp

    dtype = str(jnp.result_type(plant.jbar))
    record = provenance.collect(
        {
            "plant_name": args.plant,
            "plant": plant,
            "controller": args.controller,
            "controller_options": _parse_options(args.option),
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
        from ..plotting import trajectories as plotting

        fig = plotting.trajectory_figure(
            traj,
            title=f"{ctrl.name} on {args.plant}, scenario {args.scenario} (seed {args.seed})",
            label=ctrl.name,
        )
        plotting.save_figure(fig, plot)
        print(f"wrote {plot}")
    width = max(map(len, summary))
    for key, value in summary.items():
        shown = value if isinstance(value, bool) else f"{value:.6g}"
        print(f"  {key:<{width}}  {shown}")
    return 0


# --- reproduce ---------------------------------------------------------------------------------


def _add_reproduce(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's figures, tables and claims",
        description=(
            "Run the experiments of Pei & Cheng (2025) Sec. 4 (Figs. 7-11, Tables 2-3, claims "
            "1-6) and write PNG figures, tables.md, one CSV per table, claims.md and "
            "provenance.json to --out."
        ),
    )
    p.add_argument("--out", default="results", help="output folder (default: results/)")
    p.add_argument("--quick", action="store_true", help="2 s horizon and 3 seeds (under a minute)")
    p.add_argument("--plant", default="finger", help="plant preset (default: finger)")
    p.add_argument("--seed", type=int, default=0, help="first noise seed (default 0)")
    p.add_argument(
        "--seeds", type=int, default=None, help="number of noise seeds (default 10, --quick 3)"
    )
    p.add_argument("--t-final", type=float, default=None, help="horizon, s (default 6, --quick 2)")
    pso = p.add_mutually_exclusive_group()
    pso.add_argument(
        "--pso",
        dest="pso",
        action="store_true",
        default=None,
        help="run the PSO experiment (Figs. 5-6; default: yes unless --quick)",
    )
    pso.add_argument("--no-pso", dest="pso", action="store_false", help="skip the PSO experiment")
    _add_common(p)
    p.set_defaults(func=_run_reproduce)
    return p


def _run_reproduce(args) -> int:
    from ..io import files
    from ..paper import experiments

    overrides: dict[str, Any] = {"plant": args.plant, "seed": args.seed}
    if args.seeds is not None:
        overrides["n_seeds"] = args.seeds
    if args.t_final is not None:
        if not (math.isfinite(args.t_final) and args.t_final > 0):
            raise CLIError(f"--t-final must be a finite number > 0 s, got {args.t_final}")
        overrides["t_final"] = args.t_final
    try:
        s = experiments.settings(quick=args.quick, **overrides)
        out = files.check_writable_dir(args.out)
    except (ValueError, OSError) as err:
        raise CLIError(err) from None
    command = [PROG, *(sys.argv[1:] if args.argv is None else args.argv)]
    rep = experiments.reproduce(out, s, command=command, pso=args.pso)
    print(f"wrote {len(rep.files)} files to {out}")
    for c in rep.claims:
        print(f"  claim {c.number:<4} {c.verdict:<15} {c.claim}")
    return 0


# --- entry point -------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The `jaxfinger` parser with every available subcommand."""
    from .. import __version__

    parser = _Parser(
        prog=PROG,
        description="Simulate, reproduce and tune controllers of tendon-driven robot fingers.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_simulate(sub)
    _add_reproduce(sub)
    from .tune import add_parser as _add_tune

    _add_tune(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (`jaxfinger = "jaxfinger.cli:main"`): returns the exit status.

    Args:
      argv: arguments without the program name (default `sys.argv[1:]`).
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        args.argv = None if argv is None else list(argv)
        _enable_x64(args)
        return int(args.func(args) or 0)
    except CLIError as err:
        return _fail(err)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
