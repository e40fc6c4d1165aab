"""`jaxfinger tune`: tune a controller's gains by PSO (then optional gradient refinement).

    jaxfinger tune --controller ndo_nftsm [--plant finger] [--scenario gaussian_noise | --robust]
                   [--robust-from ident/identified.json [--robust-draws 8]]
                   [--noise-seeds 8 | --single-seed] [--holdout-seeds 16] [--finalists 4]
                   [--particles 20] [--iterations 30] [--refine-steps 0] [--seed 0]
                   [--out DIR] [--resume] [--t-final 6]

Robust by default: a noisy scenario is tuned over 8 noise seeds (common random numbers), and
the result is reported on 16 held-out seeds never used in tuning (training and held-out cost,
with its standard error, in the summary); `--single-seed` is the paper's one-realisation
tuning. `--robust-from` tunes over plants drawn from an identification's covariance
(`jf.identify.draw_plants`) instead of the inertia variants.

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
import os
import sys
import time
import warnings

import numpy as np

from .common import PROG, CLIError, plant_of
from .tune_options import add_parser as _add_options
from .tune_options import floats, validate

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the `tune` subcommand (options: `jaxfinger.cli.tune_options`); `func` is `run`."""
    p = _add_options(subparsers)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run `jaxfinger tune` for parsed arguments; returns the exit status (130 on Ctrl-C)."""
    from ..io import files, manifest

    validate(args)
    try:
        parts = _parts(args)  # every bad input fails here, before the folder is claimed
    except (ValueError, TypeError) as err:
        raise CLIError(err) from None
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
            rc = _run(args, out, parts, produced)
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


def _parts(args):
    """`(problem, stages, seeds, scenario description)` of the arguments (validated here, before
    any file is touched)."""
    from .. import controllers
    from ..optim import pso, refine, tuning
    from ..optim.aggregates import as_aggregate
    from ..optim.problem import Problem
    from ..optim.seeds import Seeds
    from ..optim.stages import GRADIENTS, PSO, Refine
    from ..sim import scenarios
    from ..sim.config import SimConfig

    plant, _ = plant_of(args)
    if args.robust:
        kinds = tuple(k.strip() for k in args.disturbances.split(",") if k.strip())
        inertia = floats(args.inertia, "inertia")
        drawn = _drawn_plants(args, plant)
        scenario = tuning.robust_batch(
            plant, args.noise_seeds, tuple(inertia), disturbances=kinds, seed=args.seed,
            plants=drawn,
        )  # fmt: skip
        desc = {
            "robust": True,
            "noise_seeds": args.noise_seeds,
            "inertia": inertia,
            "disturbances": list(kinds),
        }
        if drawn is not None:
            desc.update(robust_from=os.path.abspath(args.robust_from), robust_draws=len(drawn))
        train = None  # the batch is its own training set
    else:
        name = args.scenario or "gaussian_noise"
        kwargs = {"seed": args.seed} if name in ("gaussian_noise", "initial_error") else {}
        scenario = scenarios.get(name, **kwargs)
        desc = {"robust": False, "scenario": name, **kwargs}
        train = args.noise_seeds
    ctrl = controllers.get(args.controller)
    problem = Problem(
        args.plant if not args.plant_file else plant,  # a preset by its name (provenance)
        ctrl,
        scenario,
        config=SimConfig(t_final=args.t_final, dt=args.dt),
        objective=args.objective,
        aggregate=as_aggregate(args.aggregate, args.alpha),
        per_joint=True if args.per_joint else None,
        base_gains=None if args.phi is None else tuning.boundary_layer_gains(ctrl, args.phi),
    )
    problem.evaluator(scenario)  # the config and scenarios against the plant
    params = pso.PAPER_PARAMS if args.single_seed else None
    stages = [PSO(args.particles, args.iterations, params, finalists=args.finalists)]
    if args.refine_steps > 0:
        smoothing = None
        if args.smooth_phi is not None:
            smoothing = refine.Smoothing(gain="phi", start=args.smooth_phi)
        stages.append(
            Refine(
                optimizer=args.optimizer,
                n_steps=args.refine_steps,
                gradient=GRADIENTS[args.gradient](scale=args.smoothing_scale),
                box=args.parametrization,
                learning_rate=args.learning_rate,
                smoothing=smoothing,
                when=args.refine_when,
            )
        )
    validation = args.validation_seeds
    if validation is None and args.single_seed:
        validation = 0
    seeds = Seeds(train=train, validation=validation, holdout=args.holdout_seeds)
    return problem, tuple(stages), seeds, desc


def _drawn_plants(args, plant):
    """`--robust-from`: `--robust-draws` plants drawn from the identification's covariance (their
    free fields; every other field `plant`'s), or None."""
    if getattr(args, "robust_from", None) is None:
        return None
    import jax

    from ..identify import draws

    key = jax.random.fold_in(jax.random.PRNGKey(args.seed), 1)
    return draws.draw_plants(args.robust_from, key, args.robust_draws, plant=plant)


def _run(args, out: str, parts, written: list[str]) -> int:
    import jax

    from .. import paper
    from ..optim.result_files import cost_pm, faces
    from ..optim.run_control import RunControl
    from ..optim.tuning import tune

    t_start = time.perf_counter()
    problem, stages, seeds, scenario_desc = parts
    run = RunControl(
        checkpoint_dir=os.path.join(out, "checkpoints"),
        every=args.checkpoint_every,
        resume=args.resume,
        progress=False if args.quiet else (True if args.progress else None),  # None: a terminal
        sharded=args.sharded,
    )
    res = tune(problem, stages, seeds, key=jax.random.PRNGKey(args.seed), run=run)
    if not np.isfinite(res.cost.train):
        n_eval = res.pso_result.n_iterations_run * args.particles
        print(
            f"{PROG}: error: tuning failed: no finite cost in {n_eval} PSO evaluations nor for "
            f"the starting gains (every rollout diverged?); no best_gains.json written. Check "
            "--plant, --scenario, --t-final and --dt",
            file=sys.stderr,
        )
        return 1
    scenario_desc = {
        **scenario_desc,
        "training_scenarios": res.n_training,
        "holdout_scenarios": res.n_holdout,
    }
    written += res.save(
        out,
        provenance={
            "cli": {k: v for k, v in vars(args).items() if k not in ("func", "parts")},
            "scenario": scenario_desc,
            "seeds": {"noise_seed": args.seed},
        },
        t_start=t_start,
        reference=paper.PAPER_OPTIMUM if problem.controller.name == "ndo_nftsm" else None,
    )
    c = res.cost
    x64 = "" if not np.isfinite(c.train_x64) else f"; float64 alone {c.train_x64:.4g}"
    print(
        f"{problem.controller.name}: training cost ({res.n_training} scenario(s)) "
        f"{c.table1:.6g} (Table 1) -> {c.pso:.6g} (PSO)"
        + ("" if res.selected == "pso" else f" -> {c.train:.6g} ({res.selected})")
        + x64
    )
    if res.holdout:
        print(
            f"held-out cost ({res.n_holdout} scenario(s), seeds never used in tuning): "
            f"{cost_pm(res.holdout['table1'])} (Table 1) -> "
            f"{cost_pm(res.holdout['final'])} (result)"
        )
    if res.on_face:
        print(f"on a face of the search box: {faces(res)} (widen the range and tune again)")
    print(f"best gains: {os.path.join(out, 'best_gains.json')}; summary: {out}/summary.md")
    return 0
