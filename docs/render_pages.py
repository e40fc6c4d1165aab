"""Fill the measured figures of the guides (docs/*.md) and studies (docs/studies/*.md) from data.

    python docs/render_pages.py          # rewrite the marked figures in place
    python docs/render_pages.py --check  # exit 1 where a page and its data disagree

A figure in a guide is written `<!--n:key-->2.21<!--/n-->` (units outside the marks): the
comment pair is dropped from the site (docs/hooks.py), and this script replaces what lies
between with entry `key` of `numbers()` (built in the docs/figures*.py modules, one per page or
study), read from a JSON, CSV or text file a script wrote
(`docs/benchmarks/*.json` from `benchmarks/`, `docs/sweeps/*` from
`benchmarks/sweep_maps*.py`). An unknown key, or a number that no page uses, is an error.
README.md has its own template (docs/render_readme.py), whose formatting helpers this script
shares. Standard library only.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# docs/ is no package: its modules import one another by name (loaded as a file, too)
sys.path.insert(0, str(Path(__file__).resolve().parent))
_MARK = re.compile(r"<!--n:([a-z0-9_.]+)-->(.*?)<!--/n-->", re.S)


def numbers(root: Path = ROOT) -> dict[str, str]:
    """Every marked figure of the guides and studies, formatted, keyed by its name."""
    f, t, p, sp, st, pg = (
        importlib.import_module(name)
        for name in (
            "figures",  # sweeps.md, tuning.md, the data files' provenance
            "figures_tuning",  # tuning.md's per-joint figures
            "figures_performance",  # the performance study
            "figures_studies_perf",  # the performance and identification studies
            "figures_studies_tuning",  # the tuning and per-joint studies
            "figures_pages",  # model, tendons, reproduce and their studies
        )
    )
    parts = (
        f._sweeps,
        f._sensitivities,
        f._pso_functions,
        f._refine_rule,
        f._search_boxes,
        f._runs,
        t._per_joint,
        t._per_joint_reruns,
        p._first_calls,
        p._throughput,
        p._gradients,
        p._chain_pso_scaling,
        sp._studies,
        st.numbers,
        pg.numbers,
    )
    out: dict[str, str] = {}
    for part in parts:
        out.update(part(root))
    return out


def pages(root: Path = ROOT) -> list[Path]:
    """The guides (`docs/*.md`) and the study pages (`docs/studies/*.md`)."""
    return sorted((root / "docs").glob("*.md")) + sorted((root / "docs" / "studies").glob("*.md"))


def render_page(text: str, values: dict[str, str], name: str = "page") -> str:
    """`text` with every `<!--n:key-->...<!--/n-->` filled from `values`."""
    unknown = sorted({key for key, _ in _MARK.findall(text)} - values.keys())
    if unknown:
        raise KeyError(f"{name} marks figures with no data: {unknown}")
    return _MARK.sub(lambda m: f"<!--n:{m.group(1)}-->{values[m.group(1)]}<!--/n-->", text)


def render(root: Path = ROOT) -> dict[Path, str]:
    """Every guide as the data give it now; a key of `numbers()` that no page uses is an error."""
    values = numbers(root)
    out, used = {}, set()
    for path in pages(root):
        text = path.read_text(encoding="utf-8")
        used |= {m[0] for m in _MARK.findall(text)}
        out[path] = render_page(text, values, path.name)
    # `run.<file>` (where a data file came from) is there for any page to cite
    unused = sorted(k for k in values.keys() - used if not k.startswith("run."))
    if unused:
        raise KeyError(f"numbers() has figures that no page marks: {unused}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    stale = []
    for path, text in render().items():
        if path.read_text(encoding="utf-8") != text:
            stale.append(path.relative_to(ROOT / "docs").as_posix())
            if not args.check:
                path.write_text(text, encoding="utf-8")
    if args.check and stale:
        print(f"stale figures in {stale}: run python docs/render_pages.py", file=sys.stderr)
        return 1
    print(("stale: " if args.check else "rewrote: ") + (", ".join(stale) or "none"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
