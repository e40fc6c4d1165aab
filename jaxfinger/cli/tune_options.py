"""The options of `jaxfinger tune` and their checks (one line naming the option, exit 2)."""

from __future__ import annotations

import argparse
import math

from .common import CLIError, add_plant_file_option, plant_of, require_positive

__all__ = ["add_parser", "floats", "validate"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the `tune` subcommand on an `argparse` subparsers object.

    Args:
      subparsers: the object returned by `ArgumentParser.add_subparsers()`.

    Returns:
      The `tune` parser (`jaxfinger.cli.tune.add_parser` sets its `func`).
    """
    p = subparsers.add_parser(
        "tune",
        help="tune a controller's gains (PSO, then optional gradient refinement)",
        description=(
            "Tune the gains of one controller by particle swarm optimisation (paper Sec. 4: "
            "c1 0.8, c2 0.5, inertia 0.9 -> 0.4) on one scenario or a robust batch, then "
            "optionally refine them by gradient descent through the simulation. Robust by "
            "default: a noisy scenario is tuned over --noise-seeds noise realisations (common "
            "random numbers: every particle sees the same ones) and the result is reported on "
            "--holdout-seeds held-out realisations drawn from a separate key stream, never used "
            "in tuning (training cost, its float64 re-evaluation, held-out cost +- standard "
            "error). --single-seed tunes on the one realisation of --seed, as the paper does."
        ),
    )
    p.add_argument("--controller", required=True, help="ndo_nftsm, ndo_erlsmc, na_smc, ndo_pid")
    p.add_argument(
        "--plant",
        default="finger",
        help="plant preset (default: finger; tendon-level: finger_tendon, finger3_tendon)",
    )
    add_plant_file_option(p)
    p.add_argument(
        "--scenario",
        default=None,
        help="scenario preset (default: gaussian_noise, the paper's Table 3 scenario)",
    )
    p.add_argument(
        "--robust",
        action="store_true",
        help="tune over a robust batch (inertia x noise seeds [x disturbance kinds]) instead",
    )
    p.add_argument(
        "--robust-from",
        default=None,
        metavar="FILE",
        help="tune over plants drawn from the covariance of an identification (the "
        "identified.json `jaxfinger identify` writes); implies --robust, with --inertia 1.0 "
        "unless given",
    )
    p.add_argument(
        "--robust-draws",
        type=int,
        default=None,
        help="with --robust-from: plants drawn (key fold_in(PRNGKey(--seed), 1)), each with "
        "--noise-seeds noise seeds (default 8)",
    )
    p.add_argument(
        "--noise-seeds",
        type=int,
        default=None,
        help="training noise seeds, common random numbers (default 8; with --robust: per "
        "inertia and disturbance variant)",
    )
    p.add_argument(
        "--single-seed",
        action="store_true",
        help="tune on the one noise realisation of --seed with the paper's PSO "
        "(c1 = 0.8, c2 = 0.5, inertia 0.9 -> 0.4: jf.pso.PAPER_PARAMS) (the paper's setting; "
        "otherwise the same as --noise-seeds 1 --validation-seeds 0)",
    )
    p.add_argument(
        "--holdout-seeds",
        type=int,
        default=16,
        help="held-out noise seeds (separate key stream, never used in tuning) on which the "
        "result is reported; 0: none (default 16)",
    )
    p.add_argument(
        "--validation-seeds",
        type=int,
        default=None,
        help="refinement: seeds of a third stream on which refinement accepts its steps "
        "(default 8 when refining a noisy problem, 0 with --single-seed)",
    )
    p.add_argument(
        "--finalists",
        type=int,
        default=4,
        help="PSO candidates (best, next personal bests, the start) re-evaluated alone in "
        "float64 to choose the result; 0: PSO's own best (default 4)",
    )
    p.add_argument("--inertia", default=None, help="robust: inertia scales (default 0.8,1.0,1.2)")
    p.add_argument(
        "--disturbances",
        default=None,
        help="robust: kinds among noise,step,sine (default noise)",
    )
    p.add_argument(
        "--aggregate", default="mean", help="robust aggregate: mean, worst or cvar (default mean)"
    )
    p.add_argument("--alpha", type=float, default=0.2, help="CVaR tail fraction (default 0.2)")
    p.add_argument("--objective", default="paper", help="paper (eq. 38), mse, mae, iae, ise, itae")
    p.add_argument("--particles", type=int, default=20, help="swarm size (default 20)")
    p.add_argument("--iterations", type=int, default=30, help="PSO iterations (default 30)")
    p.add_argument(
        "--refine-steps", type=int, default=0, help="gradient steps after PSO (default 0)"
    )
    p.add_argument(
        "--learning-rate",
        type=float,
        default=5e-2,
        help="Adam learning rate in the normalised box (default 5e-2, measured on the four "
        "controllers; 1e-2 was the former default)",
    )
    p.add_argument(
        "--optimizer",
        default="adam",
        choices=("adam", "lbfgs"),
        help="refinement optimizer: adam (--learning-rate) or lbfgs (L-BFGS with a line "
        "search, for smooth costs: NA-SMC, NDO-PID, NDO-ERLSMC; falls back to Adam where "
        "--gradient auto finds the cost rough) (default adam)",
    )
    p.add_argument(
        "--gradient",
        default="auto",
        choices=("auto", "autodiff", "smoothed"),
        help="refinement gradient: autodiff through the rollout, a Gaussian-smoothed "
        "(zeroth-order, antithetic) estimate, or auto: autodiff where the two agree at the "
        "start (cosine >= 0.5), else smoothed; the choice is reported (default auto)",
    )
    p.add_argument(
        "--refine-when",
        default="auto",
        choices=("auto", "always"),
        help="refinement: auto skips it, saying why, when PSO's finalists already agree within "
        "the validation noise floor (docs/tuning.md, 'When refinement pays'); always refines "
        "(the behaviour before this option) (default auto)",
    )
    p.add_argument(
        "--parametrization",
        default="box",
        choices=("box", "logit"),
        help="refinement inside the search box: box (projected steps in log space, can move "
        "along a face) or logit (saturating; the former default) (default box)",
    )
    p.add_argument(
        "--smoothing-scale",
        type=float,
        default=0.03,
        help="smoothed gradient: Gaussian scale in decades of each log-scaled gain (default 0.03)",
    )
    p.add_argument(
        "--phi",
        type=float,
        default=None,
        help="fix the reaching boundary layer phi of NDO-NFTSM / NA-SMC at this value "
        "(sgn -> tanh(s/phi); 0.01 is the documented boundary-layer preset, less chattering; "
        "default: Table 1, phi = 0, the paper's law)",
    )
    p.add_argument(
        "--smooth-phi",
        type=float,
        default=None,
        help="refinement: anneal the reaching boundary layer phi from this width to its "
        "true value (NFTSM / NA-SMC only)",
    )
    p.add_argument(
        "--per-joint",
        action="store_true",
        help="tune each gain per joint on the plant's joints (finger3: beta[0..2], k1[0..2], "
        "... = 9 numbers; gains become one value per joint in best_gains.json); needs a plant "
        "with >= 2 joints",
    )
    p.add_argument("--seed", type=int, default=0, help="PSO key and noise seed (default 0)")
    p.add_argument("--t-final", type=float, default=6.0, help="horizon, s (default 6)")
    p.add_argument("--dt", type=float, default=1e-3, help="control period, s (default 1e-3)")
    p.add_argument("--out", default=None, help="output folder (default results/tune_<controller>)")
    p.add_argument("--resume", action="store_true", help="continue from --out/checkpoints")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace the result set already in --out (its own files, listed in its manifest)",
    )
    p.add_argument("--checkpoint-every", type=int, default=5, help="checkpoint period (default 5)")
    p.add_argument(
        "--sharded",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="split the swarm over all devices (default: yes when there are several; the "
        "result is bit-identical either way)",
    )
    shown = p.add_mutually_exclusive_group()
    shown.add_argument(
        "--quiet", action="store_true", help="no progress lines (default: on a terminal only)"
    )
    shown.add_argument(
        "--progress",
        action="store_true",
        help="progress lines even where stderr is no terminal (a log file, a batch job)",
    )
    return p


def floats(text: str, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise CLIError(
            f"--{what} must be a comma-separated list of numbers, got {text!r}"
        ) from None
    if not values:
        raise CLIError(f"--{what} must not be empty")
    return values


def _robust_from(args) -> None:
    """Check `--robust-from` / `--robust-draws` (the file itself is read by `tune._parts`)."""
    if args.robust_from is None:
        if args.robust_draws is not None:
            raise CLIError("--robust-draws needs --robust-from FILE (an identified.json)")
        return
    if args.scenario is not None:
        raise CLIError("--scenario and --robust-from are mutually exclusive")
    if args.robust_draws is None:
        args.robust_draws = 8
    if args.robust_draws < 1:
        raise CLIError(f"--robust-draws must be >= 1, got {args.robust_draws}")
    args.robust = True


def validate(args) -> None:
    from .. import controllers
    from ..dynamics import plants
    from ..optim import tuning
    from ..sim import scenarios
    from ..sim.objective import KINDS as objective_kinds

    if args.controller not in controllers.NAMES:
        raise CLIError(f"unknown controller {args.controller!r}; valid: {list(controllers.NAMES)}")
    valid_plants = sorted(plants.PRESETS) + list(plants.TENDON_PRESETS)
    if not args.plant_file and args.plant not in valid_plants:
        raise CLIError(f"unknown plant {args.plant!r}; valid: {valid_plants}")
    plant, plant_name = plant_of(args)  # a bad --plant-file: one line, before any file
    _robust_from(args)
    if args.robust and args.scenario is not None:
        raise CLIError("--scenario and --robust are mutually exclusive")
    if args.scenario is not None and args.scenario not in scenarios.PRESETS:
        raise CLIError(f"unknown scenario {args.scenario!r}; valid: {sorted(scenarios.PRESETS)}")
    if not args.robust and (args.inertia is not None or args.disturbances is not None):
        given = "--inertia" if args.inertia is not None else "--disturbances"
        raise CLIError(f"{given} shapes the --robust batch; add --robust (or leave it out)")
    if args.inertia is None:
        args.inertia = "1.0" if args.robust_from else "0.8,1.0,1.2"
    args.disturbances = "noise" if args.disturbances is None else args.disturbances
    if args.single_seed and args.validation_seeds not in (None, 0):
        raise CLIError(
            f"--single-seed (no validation stream) and --validation-seeds "
            f"{args.validation_seeds} exclude each other"
        )
    if args.single_seed and args.noise_seeds not in (None, 1):
        raise CLIError(f"--single-seed and --noise-seeds {args.noise_seeds} exclude each other")
    if args.noise_seeds is None:
        args.noise_seeds = 1 if args.single_seed else 8
    for name in ("particles", "iterations", "noise_seeds", "checkpoint_every"):
        if getattr(args, name) < 1:
            raise CLIError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    from ..optim.seeds import MAX_SEEDS

    for name in ("noise_seeds", "holdout_seeds", "validation_seeds"):
        if (getattr(args, name) or 0) > MAX_SEEDS:
            raise CLIError(
                f"--{name.replace('_', '-')} must be at most {MAX_SEEDS}, got {getattr(args, name)}"
            )
    for name in ("holdout_seeds", "finalists"):
        if getattr(args, name) < 0:
            raise CLIError(f"--{name.replace('_', '-')} must be >= 0, got {getattr(args, name)}")
    if args.validation_seeds is not None and args.validation_seeds < 0:
        raise CLIError(f"--validation-seeds must be >= 0, got {args.validation_seeds}")
    if args.refine_steps < 0:
        raise CLIError(f"--refine-steps must be >= 0, got {args.refine_steps}")
    if args.force and args.resume:
        raise CLIError("--force (start over) and --resume (continue) exclude each other")
    from ..io import numbers

    try:
        numbers.check_seeds(
            args.seed, args.noise_seeds if args.robust else 1, "--seed", "--noise-seeds"
        )
    except ValueError as err:
        raise CLIError(err) from None
    require_positive(args.t_final, "--t-final", "s")
    require_positive(args.dt, "--dt", "s")
    require_positive(args.learning_rate, "--learning-rate")
    require_positive(args.smoothing_scale, "--smoothing-scale")
    if args.dt > args.t_final:
        raise CLIError(f"--dt={args.dt} must not exceed --t-final={args.t_final}")
    if args.aggregate not in tuning.AGGREGATES:
        raise CLIError(f"unknown --aggregate {args.aggregate!r}; valid: {list(tuning.AGGREGATES)}")
    if not 0 < args.alpha <= 1:
        raise CLIError(f"--alpha must be in (0, 1], got {args.alpha}")
    if args.objective not in objective_kinds:
        raise CLIError(f"unknown --objective {args.objective!r}; valid: {list(objective_kinds)}")
    kinds = [k.strip() for k in args.disturbances.split(",") if k.strip()]
    bad = [k for k in kinds if k not in tuning.DISTURBANCE_KINDS]
    if bad or not kinds:
        raise CLIError(
            f"unknown --disturbances {bad or args.disturbances!r}; "
            f"valid: {list(tuning.DISTURBANCE_KINDS)}"
        )
    inertia = floats(args.inertia, "inertia")
    if any(not (v > 0 and math.isfinite(v)) for v in inertia):
        raise CLIError(f"--inertia scales must be > 0, got {args.inertia}")
    if args.phi is not None:
        if "phi" not in controllers.get(args.controller).default_gains._fields:
            raise CLIError(f"--phi: controller {args.controller} has no gain phi")
        if not (math.isfinite(args.phi) and args.phi >= 0):
            raise CLIError(f"--phi must be a finite number >= 0, got {args.phi}")
    if args.per_joint and plants.n_joints(plant) < 2:
        raise CLIError(
            f"--per-joint needs a plant with >= 2 joints; {plant_name} has 1 (its gains are "
            "already per joint): use --plant finger3"
        )
    if args.smooth_phi is not None:
        gains = controllers.get(args.controller).default_gains
        if "phi" not in gains._fields:
            raise CLIError(f"--smooth-phi: controller {args.controller} has no gain phi")
        require_positive(args.smooth_phi, "--smooth-phi")
