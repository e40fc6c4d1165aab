"""`jaxfinger identify`: fit a plant's parameters to recorded experiments, with uncertainty.

    jaxfinger identify --plant finger3 --data run.csv [--data run2.csv]
                       --free tendon_stiffness,tendon_damping,link_damping,motor_damping
                       [--shared NAMES] [--validation held.csv] [--plant-file FILE]
                       [--substeps N] [--max-iterations 50] [--out ident/] [--force]

Recordings are CSV or `.npz` files (`jaxfinger.identify.recording`: header `t, tau_0.., q_0..`,
optionally `theta_0..`, `qd_0..`). Writes into `--out` (default `ident/`):

- `identified.json`: the free parameters (value, standard error, 95 % interval, start, one per
  joint), the fit (residual RMS per signal, the noise level estimated from the data, the RMS on
  `--validation` recordings, condition and rank), the correlation and covariance matrices
  (`tune --robust-from` draws plants from the covariance), convergence and the provenance;
- `plant.json`: the whole identified plant (`jf.plants.load`, `--plant-file` here);
- `summary.md`: the table of the parameters and the fit, in words;
- `fit.png`: measured against identified angles, with the residuals;
- `manifest.json` (as `tune`'s): a folder holding a result set needs `--force`.

Bad input (a missing column, non-uniform `t`, a NaN, the wrong joint count, an unknown
parameter) is one line on stderr, exit status 2, and nothing is written. Every file is written
atomically, so Ctrl-C (exit 130) leaves no half file.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

from .common import PROG, CLIError

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the `identify` subcommand; `func` is `run`."""
    p = subparsers.add_parser(
        "identify",
        help="fit a plant's parameters to recordings (Levenberg-Marquardt, with uncertainty)",
        description="Fit the named plant parameters to recorded experiments by output error.",
    )
    p.add_argument("--plant", default="finger", help="plant preset to start from (default finger)")
    p.add_argument("--plant-file", help="start from a plant file (plant.json) instead of --plant")
    p.add_argument(
        "--data", action="append", required=True, help="a recording (.csv or .npz); repeatable"
    )
    p.add_argument(
        "--free",
        default="tendon_stiffness,tendon_damping",
        help="comma-separated plant fields to fit (default tendon_stiffness,tendon_damping); "
        "torque_offset fits a constant torque offset",
    )
    p.add_argument("--shared", default="", help="free fields fitted as one value for all joints")
    p.add_argument("--validation", action="append", default=[], help="held-out recording")
    p.add_argument("--substeps", type=int, help="plant substeps per sample (default: plant's)")
    p.add_argument("--max-iterations", type=int, default=50, help="LM iterations (default 50)")
    p.add_argument("--out", default="ident", help="output folder (default ident/)")
    p.add_argument("--force", action="store_true", help="replace a result set in --out")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)
    return p


def _names(text: str) -> tuple[str, ...]:
    return tuple(s.strip() for s in text.split(",") if s.strip())


def _inputs(args):
    """`(plant, plant name, recordings, validation, free, shared)`, every bad input a CLIError."""
    from ..dynamics import models, plant_files
    from ..identify import recording

    try:
        if args.plant_file:
            plant, name = plant_files.load(args.plant_file), os.path.basename(args.plant_file)
        else:
            plant, name = models.get(args.plant), args.plant
        recs = [recording.load(p) for p in args.data]
        held = [recording.load(p) for p in args.validation]
    except (ValueError, FileNotFoundError) as err:
        raise CLIError(err) from None
    free = _names(args.free)
    if not free:
        raise CLIError("--free names no parameter")
    if args.substeps is not None and args.substeps < 1:
        raise CLIError(f"--substeps must be >= 1, got {args.substeps}")
    if args.max_iterations < 1:
        raise CLIError(f"--max-iterations must be >= 1, got {args.max_iterations}")
    return plant, name, recs, held, free, _names(args.shared)


def run(args) -> int:
    """Run `jaxfinger identify` for parsed arguments; returns the exit status."""
    from ..identify import fit, lm, parameters
    from ..identify.solver import Solver
    from ..io import files, manifest

    plant, name, recs, held, free, shared = _inputs(args)
    try:  # the names and joint counts, before the folder is claimed
        m = fit._motors(plant)
        fit._check_recordings(plant, recs, m)
        fit._check_recordings(plant, held, m) if held else None
        parameters.layout(plant, free, shared, m, len(recs), False)
    except (ValueError, TypeError) as err:
        raise CLIError(err) from None
    out = os.path.abspath(args.out)
    try:
        previous = manifest.claim(out, "identify", force=args.force, markers=_MARKERS)
        files.check_writable_dir(out)
    except ValueError as err:
        raise CLIError(err) from None
    except OSError as err:
        raise CLIError(f"cannot write to the output folder: {err}") from None
    argv = [PROG, *(sys.argv[1:] if getattr(args, "argv", None) is None else args.argv)]
    manifest.begin(out, "identify", previous, argv=argv)
    produced: list[str] = []
    status = "partial"

    def progress(it, cost, lam):
        if not args.quiet:
            print(f"{PROG} identify: iteration {it}: cost {cost:.6g}, lambda {lam:.3g}")

    try:
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            solver = Solver(lm=lm.Options(max_iterations=args.max_iterations), progress=progress)
            ident = fit.identify(
                plant, recs, free, shared=shared, substeps=args.substeps, name=name,
                validation=held, solver=solver,
            )  # fmt: skip
        for w in caught:
            print(f"{PROG} identify: warning: {' '.join(str(w.message).split())}", file=sys.stderr)
        produced += [os.path.basename(p) for p in ident.save(out)]
        summary = os.path.join(out, "summary.md")
        files.atomic_write_text(summary, _summary(ident, args, time.perf_counter() - t0))
        produced.append("summary.md")
        from ..plotting.identification import plot_fit

        plot_fit(recs, ident, os.path.join(out, "fit.png"))
        produced.append("fit.png")
        status = "complete"
    except KeyboardInterrupt:
        print(f"{PROG} identify: interrupted; nothing half-written in {out}", file=sys.stderr)
        return 130
    except (ValueError, TypeError) as err:
        raise CLIError(err) from None
    finally:
        manifest.finish(out, "identify", produced, status=status, argv=argv)
    conv = "converged" if ident.converged else "NOT converged"
    rms = ", ".join(f"{k} {v:.3g} rad" for k, v in ident.rms.items())
    print(f"{conv} in {ident.iterations} iterations; residual RMS {rms}; results in {out}")
    return 0


#: Files that show a result set of `identify`.
_MARKERS = ("identified.json",)


def _summary(ident, args, wall: float) -> str:
    lines = [
        f"# Identification of `{ident.plant_name}`",
        "",
        f"Recordings: {', '.join(args.data)}; free: {', '.join(ident.free)}.",
        f"{'Converged' if ident.converged else 'Not converged'} in {ident.iterations} "
        f"Levenberg–Marquardt iterations ({ident.message}); {wall:.3g} s in all.",
        "",
        "| parameter | start | identified | std. error | 95 % interval |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name in ident.free:
        lo, hi = ident.ci95[name]
        for j, value in enumerate(np.atleast_1d(ident.values[name])):
            lines.append(
                f"| {name}[{j}] | {ident.start[name][j]:.6g} | {value:.6g} | "
                f"{ident.std[name][j]:.3g} | [{lo[j]:.6g}, {hi[j]:.6g}] |"
            )
    lines += ["", "| signal | residual RMS (rad) | noise in the data (rad) | held out (rad) |"]
    lines += ["| --- | --- | --- | --- |"]
    for sig, value in ident.rms.items():
        held = ident.validation_rms.get(sig)
        held_text = "—" if held is None else f"{held:.3g}"
        lines.append(f"| {sig} | {value:.3g} | {ident.noise.get(sig, float('nan')):.3g} | "
                     f"{held_text} |")  # fmt: skip
    lines += [
        "",
        "A residual RMS near the noise level says the model explains the data; a much larger "
        "one, a model error or a bad start.",
    ]
    if ident.not_identifiable:
        lines.append(
            f"Not identifiable from these recordings: {', '.join(ident.not_identifiable)}."
        )
    return "\n".join(lines) + "\n"
