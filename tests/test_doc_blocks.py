"""Every code block of the README and the guides runs as pasted.

Each ```python block of `README.md` and `docs/*.md` runs in a fresh Python process, in an
empty temporary working folder, exactly as written: nothing is prepended or replaced. A block
that goes on from the one above it (it uses that block's names) says so with the line
`<!-- block: continues -->` right above its fence; it then runs in the same process, after the
blocks it continues. A ```bash block runs (`bash -e`, same folder) when it calls `jaxfinger`
or `python`; a block of a checkout's own commands only (`pip`, `pytest`, `ruff`, `mkdocs`,
`jupyter`, the scripts of `benchmarks/`, `docs/` and `notebooks/`) is listed and not run. A
block that cannot run by nature (the user's own data, a cluster, two processes on a fixed port,
minutes of compute) carries `<!-- block: not run — the reason -->` right above its fence; the
test lists those.

A block writes only into a folder it names that `.gitignore` covers (`results/`): the test
fails on any other file left in the working folder. The blocks run two at a time (the CI
machine has two cores); `JAXFINGER_DOC_BLOCKS=a.md,b.md` runs those pages' blocks only.
"""

from __future__ import annotations

import concurrent.futures
import fnmatch
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [
    ROOT / "README.md",
    *sorted((ROOT / "docs").glob("*.md")),
    *sorted((ROOT / "docs" / "studies").glob("*.md")),
]
_FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```[ \t]*$", re.S | re.M)
_MARKER = re.compile(r"<!--\s*block:\s*([^>]*?)\s*-->\s*\Z")
_TIMEOUT_S = 420


@dataclass
class Block:
    page: str  # path relative to the repository root
    line: int  # line of the opening fence, 1-based
    lang: str  # "python" or "bash"
    code: str
    marker: str | None  # the text of `<!-- block: ... -->` above the fence, if any

    @property
    def label(self) -> str:
        return f"{self.page}:{self.line}"

    @property
    def not_run(self) -> str | None:
        """The reason given when the block is marked as not run, else None."""
        if self.marker and self.marker.startswith("not run"):
            return self.marker[len("not run") :].lstrip(" —-:").strip()
        return None

    @property
    def continues(self) -> bool:
        return self.marker == "continues"


@dataclass
class Chain:
    blocks: list[Block] = field(default_factory=list)

    @property
    def label(self) -> str:
        return self.blocks[0].label + (f"+{len(self.blocks) - 1}" if len(self.blocks) > 1 else "")


def page_blocks(path: Path) -> list[Block]:
    """The python and bash blocks of one page, in order, with their markers."""
    text = path.read_text(encoding="utf-8")
    out = []
    for m in _FENCE.finditer(text):
        lang = m.group(1)
        if lang not in ("python", "bash"):
            continue
        before = text[: m.start()].rstrip("\n")
        marker = _MARKER.search(before[-300:])
        out.append(
            Block(
                page=str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else path.name,
                line=text.count("\n", 0, m.start()) + 1,
                lang=lang,
                code=m.group(2),
                marker=marker.group(1).strip() if marker else None,
            )
        )
    return out


_SETUP = re.compile(
    r"(pip |python -m pytest|ruff |mkdocs |jupyter "
    r"|python benchmarks/|bash benchmarks/|python docs/|python notebooks/)"
)


def _commands(code: str) -> list[str]:
    """The command lines of a bash block: no comments, no continuation lines."""
    out, continued = [], False
    for raw in code.splitlines():
        line = raw.split(" #")[0].strip() if not raw.lstrip().startswith("#") else ""
        if line and not continued:
            out.append(line)
        continued = raw.rstrip().endswith("\\")
    return out


def _is_setup(block: Block) -> bool:
    """A bash block of a checkout's own commands only: install, test, lint, build the site,
    run the benchmarks or the README's renderer (they need the repository, not a folder)."""
    return block.lang == "bash" and all(_SETUP.match(c) for c in _commands(block.code))


def chains(pages=PAGES) -> tuple[list[Chain], list[Block], list[Block]]:
    """(the chains to run, the blocks marked not run, the setup blocks)."""
    runs, skipped, setup = [], [], []
    for page in pages:
        previous: Chain | None = None
        for block in page_blocks(page):
            if block.not_run is not None:
                skipped.append(block)
                previous = None
            elif _is_setup(block):
                setup.append(block)
                previous = None
            elif block.continues:
                assert previous is not None, f"{block.label}: continues no block run before it"
                previous.blocks.append(block)
            else:
                previous = Chain([block])
                runs.append(previous)
    return runs, skipped, setup


_DRIVER = """\
import sys
namespace = {"__name__": "__main__"}
for path, label, line in BLOCKS:
    source = open(path, encoding="utf-8").read()
    print(f"@@ block {label}", flush=True)
    if path.endswith(".py"):
        # padded so that a traceback names the page's own line numbers
        exec(compile("\\n" * line + source, label.split(":")[0], "exec"), namespace)
    else:
        import subprocess
        rc = subprocess.run(["bash", "-e", path]).returncode
        if rc:
            sys.exit(f"{label}: exit {rc}")
import resource
cpu = sum(
    getattr(resource.getrusage(who), f)
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
    for f in ("ru_utime", "ru_stime")
)
print(f"@@ cpu {cpu:.1f}", flush=True)
"""


def _ignored_patterns() -> list[str]:
    lines = (ROOT / ".gitignore").read_text(encoding="utf-8").splitlines()
    return [s.strip().strip("/") for s in lines if s.strip() and not s.startswith("#")]


def _left_behind(cwd: Path, chain: Chain) -> list[str]:
    """Top-level entries a chain wrote that are not a folder it names and .gitignore covers."""
    patterns = _ignored_patterns()
    text = "".join(b.code for b in chain.blocks)
    bad = []
    for entry in sorted(cwd.iterdir()):
        if entry.name.startswith("_block_") or entry.name == "_driver.py":
            continue
        ok = (
            entry.is_dir()
            and any(fnmatch.fnmatch(entry.name, p) for p in patterns)
            and entry.name in text
        )
        if not ok:
            bad.append(entry.name + ("/" if entry.is_dir() else ""))
    return bad


def run_chain(chain: Chain) -> dict:
    """Run one chain in a fresh process in an empty folder; its output, status and time."""
    with tempfile.TemporaryDirectory(prefix="jaxfinger_block_") as tmp:
        cwd = Path(tmp)
        entries = []
        for i, block in enumerate(chain.blocks):
            path = cwd / f"_block_{i}.{'py' if block.lang == 'python' else 'sh'}"
            path.write_text(block.code, encoding="utf-8")
            entries.append((str(path), block.label, block.line))
        driver = cwd / "_driver.py"
        driver.write_text(f"BLOCKS = {entries!r}\n" + _DRIVER, encoding="utf-8")
        env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
            "MPLBACKEND": "Agg",
        }
        env.pop("JAX_ENABLE_X64", None)  # as a user's shell: the library's float32 default
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, str(driver)],
            cwd=cwd,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,  # a timeout ends the block's own children too
        )
        try:
            out, _ = proc.communicate(timeout=_TIMEOUT_S)
            rc = proc.returncode
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
            rc = "timeout"
        seconds = time.perf_counter() - t0
        cpu = re.findall(r"^@@ cpu ([0-9.]+)$", out, re.M)
        return {
            "rc": rc,
            "out": out,
            "s": seconds,
            "cpu": float(cpu[-1]) if cpu else float("nan"),
            "left": _left_behind(cwd, chain),
        }


def _selected() -> list[Chain]:
    runs, _, _ = chains()
    only = os.environ.get("JAXFINGER_DOC_BLOCKS")
    if only:
        names = set(only.split(","))
        runs = [c for c in runs if Path(c.blocks[0].page).name in names]
    return runs


@pytest.fixture(scope="module")
def results():
    runs = _selected()
    t0 = time.perf_counter()
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        done = dict(zip((c.label for c in runs), pool.map(run_chain, runs), strict=True))
    total = time.perf_counter() - t0
    lines = [f"{r['s']:6.1f} s wall {r['cpu']:6.1f} s CPU  {label}" for label, r in done.items()]
    cpu = sum(r["cpu"] for r in done.values())
    print(f"\ndoc blocks: {len(runs)} chains in {total:.0f} s, {cpu:.0f} s CPU in all")
    print("\n".join(lines))
    return done


# --- structure: no run needed ----------------------------------------------------------------


def test_every_block_is_run_set_up_or_marked_with_a_reason():
    runs, skipped, setup = chains()
    n_blocks = sum(len(page_blocks(p)) for p in PAGES)
    assert n_blocks == sum(len(c.blocks) for c in runs) + len(skipped) + len(setup)
    unknown = [
        b.label
        for p in PAGES
        for b in page_blocks(p)
        if b.marker is not None and not (b.continues or b.not_run)
    ]
    assert not unknown, f"markers other than 'continues' and 'not run — reason': {unknown}"
    no_reason = [b.label for b in skipped if len(b.not_run) < 10]
    assert not no_reason, f"'not run' without a reason: {no_reason}"
    print(f"\n{n_blocks} blocks: {sum(len(c.blocks) for c in runs)} run in {len(runs)} chains,")
    print(f"{len(setup)} blocks of a checkout's own commands not run,")
    print(f"{len(skipped)} marked not run:")
    for b in skipped:
        print(f"  {b.label}: {b.not_run}")
    # the marked ones stay few: most blocks must run
    assert len(skipped) <= 12, [b.label for b in skipped]
    assert sum(len(c.blocks) for c in runs) >= 20


def test_the_block_reader_sees_markers_chains_and_setup(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "```python\nx = 1\n```\n\n<!-- block: continues -->\n```python\nprint(x)\n```\n\n"
        "<!-- block: not run — needs your own recording -->\n```python\nload('run.csv')\n```\n"
        "```bash\npip install -e .\n```\n```bash\njaxfinger simulate --list\n```\n"
        "```text\nnot code\n```\n"
    )
    runs, skipped, setup = chains([page])
    assert [len(c.blocks) for c in runs] == [2, 1]
    assert [b.not_run for b in skipped] == ["needs your own recording"]
    assert [b.code for b in setup] == ["pip install -e .\n"]


def test_a_failing_block_fails_and_a_stray_file_is_found():
    bad = Chain([Block("page.md", 3, "python", "open('stray.txt', 'w')\n1 / 0\n", None)])
    res = run_chain(bad)
    assert res["rc"] != 0 and "ZeroDivisionError" in res["out"] and "page.md" in res["out"]
    assert res["left"] == ["stray.txt"]


# --- the blocks themselves -------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("label", [c.label for c in _selected()])
def test_block_runs_as_pasted(results, label):
    res = results[label]
    assert res["rc"] == 0, f"{label} failed (exit {res['rc']}):\n{res['out'][-3000:]}"
    assert not res["left"], f"{label} wrote outside a named, ignored folder: {res['left']}"
