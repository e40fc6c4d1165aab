"""`jaxfinger reproduce`: the paper's figures, tables and claims into one folder.

`jaxfinger reproduce --out results/ [--quick] [--plant finger] [--seed 0] [--seeds 10]`
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from .common import PROG, CLIError, require_positive

__all__ = ["add_parser", "run"]

#: Files that show a result set of `reproduce` written before manifests existed.
_MARKERS = ("provenance.json",)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register `reproduce` on an `add_subparsers()` object; its `func` default is `run`."""
    p = subparsers.add_parser(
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
    ee = p.add_mutually_exclusive_group()
    ee.add_argument(
        "--equal-effort",
        dest="equal_effort",
        action="store_true",
        default=None,
        help="ours, not the paper's: tune the four controllers with equal effort (PSO 20 x 30, "
        "robust objective on 8 noise seeds) and compare them on 16 held-out seeds, with 95%% "
        "confidence intervals (table_equal_effort.csv; default: yes unless --quick)",
    )
    ee.add_argument(
        "--no-equal-effort",
        dest="equal_effort",
        action="store_false",
        help="skip the equal-effort comparison",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace the result set already in --out (its own files, listed in its manifest)",
    )
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run `jaxfinger reproduce` for parsed arguments; returns the exit status.

    `args.argv` (the arguments `main` was given, or None for `sys.argv[1:]`) is recorded as the
    command in the provenance.
    """
    from .. import paper
    from ..io import files, manifest, numbers

    overrides: dict[str, Any] = {"plant": args.plant, "seed": args.seed}
    if args.seeds is not None:
        overrides["n_seeds"] = args.seeds
    if args.t_final is not None:
        require_positive(args.t_final, "--t-final", "s")
        overrides["t_final"] = args.t_final
    try:
        numbers.check_seed(args.seed, "--seed")
        s = paper.settings(quick=args.quick, **overrides)
        numbers.check_seeds(s.seed, s.n_seeds, "--seed", "--seeds")
        previous = manifest.claim(args.out, "reproduce", force=args.force, markers=_MARKERS)
        out = files.check_writable_dir(args.out)
    except (ValueError, OSError) as err:
        raise CLIError(err) from None
    command = [PROG, *(sys.argv[1:] if args.argv is None else args.argv)]
    written: list[str] = []
    status = "partial"
    manifest.begin(out, "reproduce", previous, argv=command, provenance_names=_MARKERS)
    try:
        rep = paper.reproduce(
            out,
            s,
            command=command,
            pso=args.pso,
            written=written,
            equal_effort=getattr(args, "equal_effort", None),
        )
        status = "complete"
    finally:
        # Interrupted: the manifest lists what was written and says "partial"; the provenance,
        # written last, is absent.
        names = [os.path.relpath(p, out) for p in written]
        manifest.finish(out, "reproduce", names, status=status, argv=command)
    print(f"wrote {len(rep.files)} files and {manifest.MANIFEST} to {out}")
    for c in rep.claims:
        print(f"  claim {c.number:<4} {c.verdict:<15} {c.claim}")
    if rep.equal_effort is not None:
        ranking = " < ".join(rep.equal_effort.ranking)
        print(f"  ours: tuned with equal effort, by held-out MSE {ranking}")
    return 0
