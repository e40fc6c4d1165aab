"""How long the test suite takes, and what it counts: writes docs/benchmarks/test_suite.json.

    python benchmarks/test_suite.py --subset fast [--repeat 3]   # python -m pytest -q -m "not slow"
    python benchmarks/test_suite.py --subset full                 # python -m pytest -q

Each run's closing line (`N passed, M skipped in S s`) and the load average before and after
are recorded; the README's test figures are read from the JSON (`docs/render_readme.py`). The
entry of the other subset is kept as it was.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import re
import subprocess
import sys
import time
import tomllib

COMMANDS = {
    "fast": [sys.executable, "-m", "pytest", "-q", "-m", "not slow", "-p", "no:cacheprovider"],
    "full": [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
}


def _counts(tail: str) -> dict:
    out = {}
    for n, what in re.findall(r"(\d+) (passed|failed|skipped|deselected|errors?)", tail):
        out[what.rstrip("s") if what.startswith("error") else what] = int(n)
    return out


def _addopts() -> str:
    """pytest's `addopts` from pyproject.toml (the worker count of pytest-xdist among them)."""
    try:
        with open("pyproject.toml", "rb") as fh:
            return tomllib.load(fh)["tool"]["pytest"]["ini_options"].get("addopts", "")
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return ""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--subset", choices=sorted(COMMANDS), default="fast")
    p.add_argument("--repeat", type=int, default=1, help="runs in a row (default 1)")
    p.add_argument("--out", default="docs/benchmarks/test_suite.json")
    p.add_argument("--log", default=None, help="also write each run's whole output here")
    p.add_argument(
        "--setting",
        default="a working tree of the development machine, its packages installed",
        help="where it ran (e.g. a clean clone), recorded as given",
    )
    args = p.parse_args(argv)
    runs = []
    for i in range(args.repeat):
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        proc = subprocess.run(COMMANDS[args.subset], capture_output=True, text=True, check=False)
        seconds = time.perf_counter() - t0
        if args.log:
            with open(f"{args.log}.{i + 1}", "w", encoding="utf-8") as fh:
                fh.write(proc.stdout + proc.stderr)
        tail = "\n".join(proc.stdout.strip().splitlines()[-3:])
        runs.append(
            {
                "returncode": proc.returncode,
                "seconds": round(seconds, 1),
                "load_average": [round(load0, 2), round(os.getloadavg()[0], 2)],
                **_counts(tail.splitlines()[-1] if tail else ""),
            }
        )
        print(f"run {i + 1}/{args.repeat}: rc {proc.returncode}, {runs[-1]}", flush=True)
    try:
        with open(args.out, encoding="utf-8") as fh:
            record = json.load(fh)
    except (OSError, ValueError):
        record = {"benchmark": "test_suite"}
    note = record.pop("carried_over", None)  # the former top-level note: it was the full run's
    if note and "full" in record and args.subset != "full":
        record["full"].setdefault("carried_over", note)
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    last = runs[-1]
    entry = {
        "command": " ".join(["python", *COMMANDS[args.subset][1:]]),
        "script": " ".join(["python", "benchmarks/test_suite.py", *(argv or sys.argv[1:])]),
        "setting": args.setting,
        "addopts": _addopts(),
        "date": datetime.date.today().isoformat(),
        "commit": commit,
        "cpus": os.cpu_count(),
        "runs": runs,
        "all_passed": all(r["returncode"] == 0 for r in runs),
    }
    if args.subset == "full":
        entry.update(
            passed=last.get("passed", 0),
            skipped=last.get("skipped", 0),
            minutes=round(last["seconds"] / 60, 1),
        )
    else:
        n = sum(last.get(k, 0) for k in ("passed", "failed", "skipped", "error"))
        entry.update(tests=n, seconds=last["seconds"])
    record[args.subset] = entry
    tmp = args.out + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(record, fh, indent=2)
        fh.write("\n")
    os.replace(tmp, args.out)
    return 0 if record[args.subset]["all_passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
