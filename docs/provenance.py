"""Where each committed data file of the docs came from: `docs/benchmarks/provenance.json`.

    python docs/provenance.py          # rewrite docs/benchmarks/provenance.json from git
    python docs/provenance.py --check  # exit 1 where a data file has no entry

For every data file under `docs/benchmarks/`, `docs/sweeps/` and `docs/results*/` (JSON, CSV,
text) the record holds the date and short hash of the last commit that changed it (`git log`),
and, when the file records them itself, the command that wrote it and the load average at its
start. The study pages print these through `docs/render_pages.py` (`<!--n:run.<name>-->`).
Run it after committing new data, then `python docs/render_pages.py`. Standard library only.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "benchmarks" / "provenance.json"
_SUFFIXES = {".json", ".csv", ".txt"}


def data_files(root: Path = ROOT) -> list[str]:
    """The data files the pages may cite, relative to `docs/`, sorted."""
    docs = root / "docs"
    found = []
    for folder in ("benchmarks", "sweeps", "results", "results_tendon"):
        for path in sorted((docs / folder).glob("*")):
            if path.suffix in _SUFFIXES and path != OUT and path.name != "manifest.json":
                found.append(path.relative_to(docs).as_posix())
    return found


def _command(data: dict) -> str | None:
    machine = data.get("machine")
    cmd = data.get("command") or (machine.get("argv") if isinstance(machine, dict) else None)
    if isinstance(cmd, list):
        cmd = " ".join(["python" if "python" in cmd[0] else cmd[0], *cmd[1:]])
    return cmd


def _load(data: dict) -> float | None:
    # only a load the file says it took at the start (`scaling.json`'s `load_average` is its end)
    for path in (("load_average_at_start",), ("machine", "load_average_at_start")):
        value = data
        for key in path:
            value = value.get(key) if isinstance(value, dict) else None
        if isinstance(value, list) and value:
            return round(float(value[0]), 1)
        if isinstance(value, int | float):
            return round(float(value), 1)
    return None


def record(root: Path, rel: str) -> dict:
    """`{date, commit, command, load}` of one data file (None where not recorded)."""
    log = subprocess.run(
        ["git", "log", "-1", "--format=%cs %h", "--", f"docs/{rel}"],
        cwd=root,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    out = {"date": log[0] if log else None, "commit": log[1] if log else None}
    data = {}
    if rel.endswith(".json"):
        data = json.loads((root / "docs" / rel).read_text(encoding="utf-8"))
    out["command"] = _command(data) if isinstance(data, dict) else None
    out["load"] = _load(data) if isinstance(data, dict) else None
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare the file list, do not write")
    args = parser.parse_args(argv)
    files = data_files()
    if args.check:
        missing = sorted(set(files) - set(json.loads(OUT.read_text(encoding="utf-8"))))
        if missing:
            print(f"no provenance for {missing}: run python docs/provenance.py", file=sys.stderr)
            return 1
        return 0
    records = {rel: record(ROOT, rel) for rel in files}
    tmp = OUT.with_suffix(".tmp")
    tmp.write_text(json.dumps(records, indent=1) + "\n", encoding="utf-8")
    tmp.replace(OUT)
    print(f"wrote {OUT.relative_to(ROOT)}: {len(records)} files")
    return 0


if __name__ == "__main__":
    sys.exit(main())
