"""Execute every notebook of this folder in place and store it with its outputs.

    python notebooks/execute.py            # every notebooks/*.ipynb at full size
    python notebooks/execute.py --quick    # JAXFINGER_QUICK=1: the test suite's small settings
    python notebooks/execute.py notebooks/01_pso_tuning.ipynb   # some of them

Each notebook runs top to bottom in a fresh `python3` kernel (nbclient) with the repository
root as working directory, on the CPU (`JAX_PLATFORMS=cpu`), with JAX's persistent compilation
cache off (`JAXFINGER_NO_CACHE=1`), so the stated time is what a first run costs. The script
writes one markdown cell near the top of each notebook (tagged `run-info`, replaced on every
run) stating its measured wall time, the CPU time of its kernel (which the machine's load
changes less) and the settings, and stores the outputs in a form that reruns diff cleanly: no
execution timestamps, streams coalesced (a progress line rewritten with carriage returns keeps
only its last state). A notebook whose cell fails is left unchanged on disk and
the script exits 1 after trying the others.
"""

from __future__ import annotations

import argparse
import datetime
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FOLDER = ROOT / "notebooks"
TAG = "run-info"
MAX_BYTES = 2_000_000  # a stored notebook above this holds data, not figures: refuse it


def _commit() -> str:
    """The short commit of the checkout, `+dirty` when tracked files differ from it."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "jaxfinger"],
            cwd=ROOT,
            capture_output=True,
            text=True,
        ).stdout.strip()
    except OSError:
        return "unknown"
    return (head or "unknown") + ("+dirty" if dirty else "")


def run_info_text(seconds: float, cpu: float, quick: bool, *, load, commit: str, date: str) -> str:
    """The markdown of the run-info cell: measured wall and CPU time, and the settings."""
    import jax

    size = "quick size (`JAXFINGER_QUICK=1`)" if quick else "full size (`JAXFINGER_QUICK` unset)"
    return (
        f"*Stored executed: run time {seconds:.0f} s* wall ({cpu:.0f} s of CPU in the kernel) "
        f"at {size}, by `python notebooks/execute.py{' --quick' if quick else ''}` on {date} "
        f"(jaxfinger at {commit}, JAX {jax.__version__} on the CPU, {os.cpu_count()} cores, "
        f"load average {load[0]:.1f} at the start and {load[1]:.1f} at the end, "
        "compilation cache off)."
    )


def set_run_info(nb: dict, text: str) -> None:
    """Puts `text` into the notebook's run-info cell, creating it after the first cell."""
    for cell in nb["cells"]:
        if TAG in cell.get("metadata", {}).get("tags", []):
            cell["source"] = text
            return
    cell = {"cell_type": "markdown", "metadata": {"tags": [TAG]}, "source": text}
    if (nb.get("nbformat"), nb.get("nbformat_minor", 0)) >= (4, 5):
        cell["id"] = TAG  # a fixed id: reruns change only the text
    nb["cells"].insert(1 if nb["cells"] else 0, cell)


def clean_outputs(nb: dict) -> None:
    """Drops what changes on every run without saying anything: execution timestamps, and the
    superseded states of lines rewritten in place (`\\r`); merges consecutive stream outputs."""
    for cell in nb["cells"]:
        cell.get("metadata", {}).pop("execution", None)
        if cell["cell_type"] != "code":
            continue
        merged = []
        for out in cell.get("outputs", []):
            if (
                out.get("output_type") == "stream"
                and merged
                and merged[-1].get("output_type") == "stream"
                and merged[-1].get("name") == out.get("name")
            ):
                merged[-1]["text"] += out["text"]
            else:
                merged.append(out)
        for out in merged:
            if out.get("output_type") == "stream":
                lines = out["text"].split("\n")
                out["text"] = "\n".join(line.rsplit("\r", 1)[-1] for line in lines)
        cell["outputs"] = merged


def execute(path: Path, quick: bool, timeout: int) -> float:
    """Runs one notebook in place; returns its wall time in seconds."""
    import nbclient
    import nbformat

    from jaxfinger.io import files

    nb = nbformat.read(path, as_version=4)
    env_before = dict(os.environ)
    os.environ["JAX_PLATFORMS"] = "cpu"
    os.environ["JAXFINGER_NO_CACHE"] = "1"
    os.environ.pop("JAX_ENABLE_X64", None)
    os.environ.pop("JAXFINGER_QUICK", None)
    if quick:
        os.environ["JAXFINGER_QUICK"] = "1"
    load = os.getloadavg()[0]
    date = datetime.date.today().isoformat()
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    try:
        client = nbclient.NotebookClient(
            nb,
            timeout=timeout,
            kernel_name="python3",
            record_timing=False,
            resources={"metadata": {"path": str(ROOT)}},
        )
        t0 = time.perf_counter()
        client.execute()  # starts a kernel, runs every cell, shuts the kernel down
        seconds = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the kernel, once reaped
        cpu = (after.ru_utime + after.ru_stime) - (children.ru_utime + children.ru_stime)
        load = (load, os.getloadavg()[0])
    finally:
        os.environ.clear()
        os.environ.update(env_before)
    clean_outputs(nb)
    info = run_info_text(seconds, cpu, quick, load=load, commit=_commit(), date=date)
    set_run_info(nb, info)
    text = nbformat.writes(nbformat.from_dict(nb)) + "\n"
    if len(text.encode()) > MAX_BYTES:
        raise RuntimeError(f"{path.name}: {len(text.encode())} bytes stored, over {MAX_BYTES}")
    files.atomic_write_text(path, text)
    return seconds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="*", type=Path, help="default: notebooks/*.ipynb")
    parser.add_argument("--quick", action="store_true", help="JAXFINGER_QUICK=1 (small sizes)")
    parser.add_argument("--timeout", type=int, default=1800, help="seconds per cell (default 1800)")
    args = parser.parse_args(argv)
    paths = args.notebooks or sorted(FOLDER.glob("*.ipynb"))
    missing = [str(p) for p in paths if not p.is_file() or p.suffix != ".ipynb"]
    if missing:
        print(f"execute.py: notebooks must be .ipynb files, got {missing}", file=sys.stderr)
        return 2
    failed, total = [], 0.0
    for path in paths:
        print(f"{path.name}: running ...", file=sys.stderr, flush=True)
        try:
            seconds = execute(path, args.quick, args.timeout)
        except Exception as exc:  # a failing notebook: report it, leave the file, go on
            print(f"{path.name}: FAILED, left unchanged: {str(exc)[-2000:]}", file=sys.stderr)
            failed.append(path.name)
            continue
        total += seconds
        print(f"{path.name}: {seconds:.0f} s", file=sys.stderr, flush=True)
    print(f"{len(paths) - len(failed)} notebooks stored executed in {total:.0f} s", file=sys.stderr)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
