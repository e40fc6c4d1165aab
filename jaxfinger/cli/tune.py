"""`jaxfinger tune`: tune a controller's gains by PSO (then optional gradient refinement).

    jaxfinger tune --controller ndo_nftsm [--plant finger] [--scenario gaussian_noise | --robust]
                   [--particles 20] [--iterations 30] [--refine-steps 0] [--seed 0]
                   [--out DIR] [--resume] [--t-final 6]

Writes into `--out`:

- `best_gains.json`: a flat JSON object `{gain name: number}` with every gain of the controller
  (loadable by `jaxfinger simulate --gains FILE`, or `jf.controllers.gains_from_dict`);
- `tune_provenance.json`: all parameters, seeds, costs, versions and wall times;
- `history.csv` / `history.npz`: per-iteration PSO history (best and mean fitness, best
  position; the npz also holds every particle's position and the refinement history);
- `fig05_pso_fitness.png`, `fig06_pso_parameters.png` (paper Figs. 5-6);
- `refinement.png` and `summary.md` (costs before/after refinement, Table 3 metrics);
- `checkpoints/` (`pso.npz`, `refine.npz`): `--resume` continues an interrupted run exactly;
  the checkpoints hold a fingerprint of the problem, so resuming another problem is an error
  naming what differs;
- `manifest.json`: the files above with sizes and sha256, and the run's status (`complete`,
  `partial` when interrupted, `failed` when no finite cost was found: exit status 1, no
  `best_gains.json`). A folder holding a result set needs `--force` (its own files are removed
  first) or `--resume`.

Bad input raises `CLIError` (one line on stderr, exit status 2); Ctrl-C checkpoints, then exits
130.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import os
import sys
import time
import warnings

import numpy as np

from .common import PROG, CLIError, require_positive

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the `tune` subcommand on an `argparse` subparsers object.

    Args:
      subparsers: the object returned by `ArgumentParser.add_subparsers()`.

    Returns:
      The `tune` parser (its `func` default is `run`, returning the exit status).
    """
    p = subparsers.add_parser(
        "tune",
        help="tune a controller's gains (PSO, then optional gradient refinement)",
        description=(
            "Tune the gains of one controller by particle swarm optimisation (paper Sec. 4: "
            "c1 0.8, c2 0.5, inertia 0.9 -> 0.4) on one scenario or a robust batch, then "
            "optionally refine them by gradient descent through the simulation."
        ),
    )
    p.add_argument("--controller", required=True, help="ndo_nftsm, ndo_erlsmc, na_smc, ndo_pid")
    p.add_argument("--plant", default="finger", help="plant preset (default: finger)")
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
    p.add_argument("--noise-seeds", type=int, default=4, help="robust: noise seeds (default 4)")
    p.add_argument(
        "--inertia", default="0.8,1.0,1.2", help="robust: inertia scales (default 0.8,1.0,1.2)"
    )
    p.add_argument(
        "--disturbances",
        default="noise",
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
        "--learning-rate", type=float, default=1e-2, help="Adam learning rate (default 1e-2)"
    )
    p.add_argument(
        "--smooth-phi",
        type=float,
        default=None,
        help="refinement: anneal the reaching boundary layer phi from this width to its "
        "true value (NFTSM / NA-SMC only)",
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
    p.add_argument("--sharded", action="store_true", help="spread particles over all devices")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)
    return p


def _floats(text: str, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise CLIError(
            f"--{what} must be a comma-separated list of numbers, got {text!r}"
        ) from None
    if not values:
        raise CLIError(f"--{what} must not be empty")
    return values


def _validate(args) -> None:
    from .. import controllers
    from ..dynamics import plants
    from ..optim import tuning
    from ..sim import scenarios
    from ..sim.objective import KINDS as objective_kinds

    if args.controller not in controllers.NAMES:
        raise CLIError(f"unknown controller {args.controller!r}; valid: {list(controllers.NAMES)}")
    if args.plant not in plants.PRESETS:
        raise CLIError(f"unknown plant {args.plant!r}; valid: {sorted(plants.PRESETS)}")
    if args.robust and args.scenario is not None:
        raise CLIError("--scenario and --robust are mutually exclusive")
    if args.scenario is not None and args.scenario not in scenarios.PRESETS:
        raise CLIError(f"unknown scenario {args.scenario!r}; valid: {sorted(scenarios.PRESETS)}")
    for name in ("particles", "iterations", "noise_seeds", "checkpoint_every"):
        if getattr(args, name) < 1:
            raise CLIError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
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
    inertia = _floats(args.inertia, "inertia")
    if any(not (v > 0 and math.isfinite(v)) for v in inertia):
        raise CLIError(f"--inertia scales must be > 0, got {args.inertia}")
    if args.smooth_phi is not None:
        gains = controllers.get(args.controller).default_gains
        if "phi" not in gains._fields:
            raise CLIError(f"--smooth-phi: controller {args.controller} has no gain phi")
        require_positive(args.smooth_phi, "--smooth-phi")


def _history_csv(names, hist) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["iteration", "best_fitness", "mean_fitness", *[f"best_{n}" for n in names]])
    best = np.asarray(hist.best_fitness, dtype=float)
    mean = np.asarray(hist.mean_fitness, dtype=float)
    pos = np.asarray(hist.best_position, dtype=float)
    for i in range(best.shape[0]):
        row = [best[i], mean[i], *pos[i]]
        writer.writerow([i + 1, *[repr(float(v)) for v in row]])
    return buf.getvalue()


def _refine_csv(history) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["step", "cost", "true_cost", "grad_norm", "smoothing"])
    for k in range(np.asarray(history.cost).shape[0]):
        writer.writerow(
            [k, *[repr(float(np.asarray(getattr(history, f))[k])) for f in history._fields]]
        )
    return buf.getvalue()


def run(args) -> int:
    """Run `jaxfinger tune` for parsed arguments; returns the exit status (130 on Ctrl-C)."""
    from ..io import files, manifest

    _validate(args)
    out = os.path.abspath(args.out or os.path.join("results", f"tune_{args.controller}"))
    try:
        previous = manifest.claim(
            out, "tune", force=args.force, resume=args.resume, markers=_MARKERS
        )
        files.check_writable_dir(out)
    except ValueError as err:
        raise CLIError(err) from None
    except OSError as err:
        raise CLIError(f"cannot write to the output folder: {err}") from None
    argv = [PROG, *(sys.argv[1:] if getattr(args, "argv", None) is None else args.argv)]
    produced: list[str] = []
    try:
        manifest.begin(
            out,
            "tune",
            previous,
            argv=argv,
            keep=_CHECKPOINTS if args.resume else (),
            provenance_names=("tune_provenance.json",),
        )
    except OSError as err:
        raise CLIError(f"cannot write to the output folder: {err}") from None
    status = "partial"
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            rc = _run(args, out, produced)
        for w in caught if rc == 0 else ():  # one line each, no file/line noise
            print(f"{PROG} tune: warning: {' '.join(str(w.message).split())}", file=sys.stderr)
        status = "complete" if rc == 0 else "failed"
        return rc
    except KeyboardInterrupt:
        print(
            f"{PROG} tune: interrupted; checkpoints are in {os.path.join(out, 'checkpoints')}, "
            "rerun with --resume to continue",
            file=sys.stderr,
        )
        return 130
    except (ValueError, TypeError) as err:
        raise CLIError(err) from None
    finally:
        manifest.finish(out, "tune", [*_CHECKPOINTS, *produced], status=status, argv=argv)


#: Files that show a result set of `tune` written before manifests existed.
_MARKERS = ("best_gains.json", "tune_provenance.json")
#: The checkpoints a resumed run continues from (relative to --out).
_CHECKPOINTS = (os.path.join("checkpoints", "pso.npz"), os.path.join("checkpoints", "refine.npz"))


def _run(args, out: str, written: list[str]) -> int:
    import jax

    from .. import controllers, paper
    from ..dynamics import plants
    from ..io import files, provenance
    from ..optim import refine, tuning
    from ..plotting import tuning as tuning_plots
    from ..sim import metrics, rollout, scenarios
    from ..sim.batch import as_batch
    from ..sim.config import SimConfig

    t_start = time.perf_counter()
    plant = plants.get(args.plant)
    ctrl = controllers.get(args.controller)
    if args.robust:
        kinds = tuple(k.strip() for k in args.disturbances.split(",") if k.strip())
        batch = tuning.robust_batch(
            plant,
            args.noise_seeds,
            tuple(_floats(args.inertia, "inertia")),
            disturbances=kinds,
            seed=args.seed,
        )
        scenario_desc = {
            "robust": True,
            "noise_seeds": args.noise_seeds,
            "inertia": _floats(args.inertia, "inertia"),
            "disturbances": list(kinds),
        }
    else:
        name = args.scenario or "gaussian_noise"
        kwargs = {"seed": args.seed} if name in ("gaussian_noise", "initial_error") else {}
        batch = as_batch(plant, scenarios.get(name, **kwargs))
        scenario_desc = {"robust": False, "scenario": name, **kwargs}
    labels = tuning.describe_batch(plant, batch)
    smoothing = None
    if args.smooth_phi is not None:
        smoothing = refine.Smoothing(gain="phi", start=args.smooth_phi)
    res = tuning.tune(
        plant,
        ctrl,
        batch,
        key=jax.random.PRNGKey(args.seed),
        n_particles=args.particles,
        n_iterations=args.iterations,
        refine_steps=args.refine_steps,
        progress=not args.quiet,
        checkpoint_dir=os.path.join(out, "checkpoints"),
        checkpoint_every=args.checkpoint_every,
        resume=args.resume,
        sharded=args.sharded,
        aggregate=args.aggregate,
        alpha=args.alpha,
        objective=args.objective,
        config=SimConfig(t_final=args.t_final, dt=args.dt),
        learning_rate=args.learning_rate,
        smoothing=smoothing,
    )
    t_tune = time.perf_counter() - t_start
    space = res.space
    names = list(space.names)
    pso_gains = tuning.to_gains(space, res.pso_result.best_position, res.problem.base_gains)
    if not np.isfinite(res.cost):
        n_eval = res.pso_result.n_iterations_run * args.particles
        print(
            f"{PROG}: error: tuning failed: no finite cost in {n_eval} PSO evaluations nor for "
            f"the starting gains (every rollout diverged?); no best_gains.json written. Check "
            "--plant, --scenario, --t-final and --dt",
            file=sys.stderr,
        )
        return 1

    def path(name):
        written.append(name)
        return os.path.join(out, name)

    # Metrics of each gain set on the first scenario (its true plant), Table 3 style.
    cfg = res.problem.config
    first_plant = jax.tree.map(lambda x: x[0], batch.plant)._replace(jbar=plant.jbar)
    first_scen = jax.tree.map(lambda x: x[0], batch.scenario)
    candidates = {"table1": ctrl.default_gains, "pso": pso_gains}
    if res.refine_result is not None:
        candidates["refined"] = res.gains
    trajs, table = {}, {}
    for label, gains in candidates.items():
        gains = tuning.as_float_gains(gains)  # one compiled rollout for the three
        traj = rollout.simulate(first_plant, ctrl, gains, first_scen, cfg)
        trajs[label] = traj
        table[label] = {
            "cost": res.problem.cost_of(gains),
            "mse": float(metrics.mse(traj)),
            "mae": float(metrics.mae(traj)),
            "chattering_index": float(metrics.chattering_index(traj)),
            "diverged": bool(traj.diverged),
        }

    best = controllers.gains_to_dict(res.gains)
    provenance.atomic_write_json(path("best_gains.json"), {k: float(v) for k, v in best.items()})
    hist = res.pso_result.history
    files.atomic_write_text(path("history.csv"), _history_csv(names, hist))
    arrays = {
        "names": np.asarray(names),
        "best_fitness": np.asarray(hist.best_fitness),
        "mean_fitness": np.asarray(hist.mean_fitness),
        "best_position": np.asarray(hist.best_position),
        "positions": np.asarray(hist.positions),
    }
    rr = res.refine_result
    if rr is not None:
        arrays.update(
            {f"refine_{f}": np.asarray(getattr(rr.history, f)) for f in rr.history._fields}
        )
        files.atomic_write_text(path("refine_history.csv"), _refine_csv(rr.history))
    files.atomic_savez(path("history.npz"), **arrays)
    tuning_plots.plot_fitness(hist.best_fitness, hist.mean_fitness, path("fig05_pso_fitness.png"))
    reference = paper.PAPER_OPTIMUM if ctrl.name == "ndo_nftsm" else None
    tuning_plots.plot_parameters(
        names, hist.best_position, path("fig06_pso_parameters.png"), reference=reference
    )
    if rr is not None:
        tuning_plots.plot_refinement(
            rr.history,
            rr.true_cost_before,
            rr.true_cost_after,
            path("refinement.png"),
            t=np.asarray(trajs["pso"].t),
            error_before=np.asarray(trajs["pso"].e[:, 0]),
            error_after=np.asarray(trajs["refined"].e[:, 0]),
        )
    wall = {
        "total": time.perf_counter() - t_start,
        "tune": t_tune,
        "pso_compile": res.pso_result.compile_time_s,
        "pso_run": res.pso_result.run_time_s,
        "refine_compile": None if rr is None else rr.compile_time_s,
        "refine_run": None if rr is None else rr.run_time_s,
    }
    summary = _summary(args, res, table, labels, wall, scenario_desc)
    files.atomic_write_text(path("summary.md"), summary)
    record = provenance.collect(
        {
            "cli": {k: v for k, v in vars(args).items() if k != "func"},
            "plant": args.plant,
            "plant_parameters": plant,
            "scenario": scenario_desc,
            "scenario_labels": labels,
            "tuning": res.settings,
        },
        seeds={"pso_key": res.settings["key"], "noise_seed": args.seed},
        wall_times=wall,
        results={
            "best_gains": best,
            "pso_gains": controllers.gains_to_dict(pso_gains),
            "cost": res.cost,
            "cost_pso": res.cost_pso,
            "cost_default_gains": res.cost_default_gains,
            "per_scenario_cost": res.per_scenario_cost,
            "metrics_first_scenario": table,
            "refine_message": None if rr is None else rr.message,
            "files": sorted([*written, "tune_provenance.json"]),
        },
    )
    provenance.atomic_write_json(path("tune_provenance.json"), record)
    print(
        f"{ctrl.name}: cost {res.cost_default_gains:.6g} (Table 1) -> {res.cost_pso:.6g} (PSO)"
        + ("" if rr is None else f" -> {res.cost:.6g} (refined)")
    )
    print(f"best gains: {os.path.join(out, 'best_gains.json')}; summary: {out}/summary.md")
    return 0


def _fmt(x) -> str:
    return "diverged" if x is None or not np.isfinite(x) else f"{x:.4g}"


def _summary(args, res, table, labels, wall, scenario_desc) -> str:
    rr = res.refine_result
    lines = [
        f"# Tuning {res.settings['controller']} on {args.plant}",
        "",
        f"Scenario: {scenario_desc}; {len(labels)} scenario(s), aggregate "
        f"`{res.settings['aggregate']}`; objective `{res.settings['objective']}` over "
        f"{res.settings['t_final']:g} s at dt = {res.settings['dt']:g} s. PSO {args.particles} "
        f"particles x {args.iterations} iterations (seed {args.seed}), then "
        f"{args.refine_steps} gradient steps.",
        "",
        "| gains | cost (aggregate) | MSE (rad^2) | MAE (rad) | chattering (N m) |",
        "|---|---|---|---|---|",
    ]
    for label, row in table.items():
        lines.append(
            f"| {label} | {_fmt(row['cost'])} | {_fmt(row['mse'])} | {_fmt(row['mae'])} | "
            f"{_fmt(row['chattering_index'])} |"
        )
    lines += ["", "MSE, MAE and chattering on the first scenario: " + labels[0] + ".", ""]
    names = list(res.space.names)
    pso_x = np.asarray(res.pso_result.best_position, dtype=float)
    lines += ["| gain | range | PSO | final |", "|---|---|---|---|"]
    for i, n in enumerate(names):
        lo, hi = res.space.lower[i], res.space.upper[i]
        final = float(np.asarray(getattr(res.gains, n)))
        scale = " (log)" if res.space.log[i] else ""
        lines.append(f"| {n} | [{lo:g}, {hi:g}]{scale} | {pso_x[i]:.6g} | {final:.6g} |")
    lines += ["", "Refinement: " + ("not run (--refine-steps 0)" if rr is None else rr.message)]
    lines += [
        "",
        f"Wall times (s): PSO compile {wall['pso_compile']:.3g}, run {wall['pso_run']:.3g}"
        + (
            ""
            if rr is None
            else f"; refinement compile {wall['refine_compile']:.3g}, run {wall['refine_run']:.3g}"
        )
        + f"; total {wall['total']:.3g}.",
        "",
    ]
    return "\n".join(lines)
