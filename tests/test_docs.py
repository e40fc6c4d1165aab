"""The documentation: README rendered from data, an API entry for every public name, pages a
user can follow, and (with the `docs` extra) a strict build of the site."""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import jaxfinger as jf

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
API = DOCS / "api"


def _render_module():
    spec = importlib.util.spec_from_file_location("render_readme", DOCS / "render_readme.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _api_blocks() -> dict[str, set[str] | None]:
    """Every `::: dotted.name` of the API pages, with the members it renders (None: all of
    them; `options: members: false` or `members: [a, b]` restrict them)."""
    blocks: dict[str, set[str] | None] = {}
    pattern = re.compile(r"^::: ([\w.]+)[ \t]*\n((?:[ \t]+\S.*\n)*)", re.M)
    for page in API.glob("*.md"):
        for name, options in pattern.findall(page.read_text(encoding="utf-8")):
            listed = re.search(r"^\s+members:\s*(.+)$", options, re.M)
            if listed is None:
                blocks[name] = None
            elif listed.group(1).strip() == "false":
                blocks[name] = set()
            else:
                blocks[name] = set(re.findall(r"\w+", listed.group(1)))
    return blocks


def _renders(blocks, module: str | None, name: str) -> bool:
    """Whether the block of `module` renders its member `name`."""
    if module not in blocks:
        return False
    members = blocks[module]
    return members is None or name in members


def _documented(obj, blocks, package: str = "jaxfinger", name: str = "") -> bool:
    """An object has an entry when the block of its defining module renders it; a module when
    it has a block; a constant (no `__module__`) when a documented module of `package`
    defines it under `name`."""
    if inspect.ismodule(obj):
        return obj.__name__ in blocks
    if inspect.isclass(obj) or inspect.isfunction(obj):
        return _renders(blocks, obj.__module__, obj.__name__)
    return any(
        getattr(mod, name, None) is obj and _renders(blocks, mod_name, name)
        for mod_name, mod in list(sys.modules.items())
        if (mod_name == package or mod_name.startswith(package + ".")) and mod is not None
    )


# --- the README ------------------------------------------------------------------------------


def test_readme_is_what_the_template_and_the_data_render_now():
    rendered = _render_module().render(ROOT)
    current = (ROOT / "README.md").read_text(encoding="utf-8")
    assert current == rendered, "README.md is stale: run python docs/render_readme.py"


def test_readme_is_short_and_keeps_what_ci_runs():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert '-e ".[dev]"' in ci and 'pip install -e ".[dev]"' in text
    # the dev extra brings the docs extra, so CI builds the site (test_the_site_builds_strictly)
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert "jaxfinger[docs]" in extras["optional-dependencies"]["dev"]
    assert "python -m pytest -q" in ci and "python -m pytest -q" in text
    assert 'python -m pytest -q -m "not slow"' in text


def test_every_number_placeholder_has_data_and_every_datum_a_placeholder(tmp_path):
    render = _render_module()
    template = (ROOT / render.TEMPLATE).read_text(encoding="utf-8")
    (tmp_path / "docs").mkdir()
    shutil.copytree(DOCS / "benchmarks", tmp_path / "docs" / "benchmarks")
    shutil.copytree(DOCS / "results", tmp_path / "docs" / "results")
    (tmp_path / render.TEMPLATE).write_text(template + "\n{{ no_such_number }}\n")
    with pytest.raises(KeyError, match="no_such_number"):
        render.render(tmp_path)
    (tmp_path / render.TEMPLATE).write_text(template.replace("{{ pso_run_s }}", "0.15"))
    with pytest.raises(KeyError, match="pso_run_s"):
        render.render(tmp_path)


def test_a_changed_benchmark_changes_the_readme(tmp_path):

    render = _render_module()
    (tmp_path / "docs").mkdir()
    shutil.copytree(DOCS / "benchmarks", tmp_path / "docs" / "benchmarks")
    shutil.copytree(DOCS / "results", tmp_path / "docs" / "results")
    shutil.copy(ROOT / render.TEMPLATE, tmp_path / render.TEMPLATE)
    suite = tmp_path / "docs" / "benchmarks" / "test_suite.json"
    data = json.loads(suite.read_text())
    data["full"]["minutes"] = 99.9
    suite.write_text(json.dumps(data))
    assert "in 99.9 min" in render.render(tmp_path)


def _pages_module():
    spec = importlib.util.spec_from_file_location("render_pages", DOCS / "render_pages.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_guides_figures_are_what_the_data_render_now():
    stale = [p.name for p, text in _pages_module().render(ROOT).items() if p.read_text() != text]
    assert not stale, f"stale figures in {stale}: run python docs/render_pages.py"


def test_every_data_file_the_pages_may_cite_has_its_provenance():
    spec = importlib.util.spec_from_file_location("provenance", DOCS / "provenance.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    records = json.loads((DOCS / "benchmarks" / "provenance.json").read_text(encoding="utf-8"))
    missing = sorted(set(module.data_files(ROOT)) - set(records))
    assert not missing, f"no provenance for {missing}: run python docs/provenance.py"
    assert all(r["date"] and r["commit"] for r in records.values())


def _copy_data(tmp_path):
    for sub in ("benchmarks", "results", "results_tendon", "sweeps"):
        shutil.copytree(DOCS / sub, tmp_path / "docs" / sub)
    for page in [*DOCS.glob("*.md"), *DOCS.glob("studies/*.md")]:
        (tmp_path / "docs" / page.relative_to(DOCS)).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(page, tmp_path / "docs" / page.relative_to(DOCS))


def test_a_guide_figure_with_no_data_or_data_with_no_figure_is_an_error(tmp_path):
    render = _pages_module()
    _copy_data(tmp_path)
    page = tmp_path / "docs" / "studies" / "sweeps.md"
    text = page.read_text()
    page.write_text(text + "\n<!--n:no.such_number-->1<!--/n-->\n")
    with pytest.raises(KeyError, match="no.such_number"):
        render.render(tmp_path)
    page.write_text(re.sub(r"<!--n:sweep\.sweep_s-->(.*?)<!--/n-->", r"\1", text))
    with pytest.raises(KeyError, match="sweep.sweep_s"):
        render.render(tmp_path)


def test_a_changed_benchmark_changes_the_guide(tmp_path):

    render = _pages_module()
    _copy_data(tmp_path)
    path = tmp_path / "docs" / "benchmarks" / "sweep.json"
    data = json.loads(path.read_text())
    data["sweep_vs_engine"]["sweep_s"] = 9.876
    data["sweep_vs_engine"]["sweep_over_bare"] = 5.25
    path.write_text(json.dumps(data))
    page = render.render(tmp_path)[tmp_path / "docs" / "studies" / "sweeps.md"]
    assert "`jf.sweep` <!--n:sweep.sweep_s-->9.88<!--/n--> s" in page
    assert "<!--n:sweep.met_over_bare-->no<!--/n-->" in page


# --- the API reference -----------------------------------------------------------------------


def test_every_name_of_jaxfinger_all_has_an_api_entry():
    blocks = _api_blocks()
    index = (API / "index.md").read_text(encoding="utf-8")
    missing = []
    for name in jf.__all__:
        if f"`jf.{name}`" not in index:
            missing.append(f"jf.{name} (not in api/index.md)")
        if name != "__version__" and not _documented(getattr(jf, name), blocks):
            missing.append(f"jf.{name} (no ::: block for its module)")
    assert not missing, missing


def test_every_public_module_has_an_api_entry():
    blocks = _api_blocks()
    modules = []
    for path in sorted((ROOT / "jaxfinger").rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if parts[-1] == "__main__" or any(p.startswith("_") for p in parts[1:]):
            continue
        if len(parts) > 1:
            modules.append(".".join(parts))
    assert len(modules) > 50
    missing = [m for m in modules if m not in blocks]
    assert not missing, f"modules without a ::: block in docs/api/: {missing}"
    stale = [b for b in blocks if b.startswith("jaxfinger") and b not in modules]
    assert not stale, f"::: blocks naming no module: {stale}"


@pytest.mark.parametrize(
    "package",
    [
        "controllers",
        "dynamics",
        "optim",
        "identify",
        "sim",
        "scale",
        "io",
        "plotting",
        "paper",
        "cli",
    ],
)
def test_every_public_name_of_a_subpackage_has_an_api_entry(package):
    module = importlib.import_module(f"jaxfinger.{package}")
    blocks = _api_blocks()
    names = getattr(module, "__all__", [])
    missing = [n for n in names if not _documented(getattr(module, n), blocks, module.__name__, n)]
    assert not missing, f"jaxfinger.{package}: {missing}"


# --- pages a user can follow -----------------------------------------------------------------

_UNFOLLOWABLE = re.compile(r"\bissues? \d+|\.\./shared/|shared/DESIGN\.md|What changed", re.I)


def _pages():
    yield ROOT / "README.md"
    yield ROOT / "README.template.md"
    yield from sorted(DOCS.rglob("*.md"))


def test_no_page_cites_an_issue_number_or_a_file_outside_the_repository():
    found = []
    for page in _pages():
        for lineno, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            if _UNFOLLOWABLE.search(line):
                found.append(f"{page.relative_to(ROOT)}:{lineno}: {line.strip()}")
    assert not found, "\n".join(found)


def test_the_site_navigation_lists_every_guide_and_only_pages_that_exist():
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    nav = config[config.index("\nnav:") :]
    listed = set(re.findall(r"(?:: |- )([\w/.-]+\.(?:md|ipynb))\s*$", nav, re.M))
    for rel in listed:
        assert (DOCS / rel).exists(), rel
    guides = {p.name for p in DOCS.glob("*.md")}
    assert guides <= listed, f"guides missing from mkdocs.yml nav: {sorted(guides - listed)}"
    notebooks = {f"notebooks/{p.name}" for p in (ROOT / "notebooks").glob("*.ipynb")}
    assert notebooks <= listed, sorted(notebooks - listed)
    api = {f"api/{p.name}" for p in API.glob("*.md")}
    assert api <= listed, sorted(api - listed)


def test_relative_links_between_pages_point_to_files_that_exist():
    broken = []
    for page in _pages():
        text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue
            path = (page.parent / target.split("#")[0]).resolve()
            if not path.exists():
                broken.append(f"{page.relative_to(ROOT)} -> {target}")
    assert not broken, broken


# --- the site itself (the `docs` extra) ------------------------------------------------------


@pytest.mark.slow
def test_the_site_builds_strictly(tmp_path):
    # not skipped when they are missing: the dev extra, which CI installs, brings the docs extra
    for module in ("mkdocs", "mkdocstrings", "mkdocs_jupyter", "material"):
        assert importlib.util.find_spec(module), f'{module} missing: pip install -e ".[dev]"'
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    warnings = [line for line in proc.stderr.splitlines() if line.startswith("WARNING")]
    assert not warnings, warnings
    assert (tmp_path / "api" / "sim" / "index.html").exists()
    # docs/hooks.py removed every figure mark (a mark starting a line would split a paragraph)
    marked = [p.name for p in tmp_path.rglob("*.html") if "<!--n:" in p.read_text("utf-8")]
    assert not marked, marked
    # the notebooks are rendered with their stored outputs, figures included
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        page = (tmp_path / "notebooks" / path.stem / "index.html").read_text(encoding="utf-8")
        assert "run time" in page, path.name
        if path.name == "00_quickstart.ipynb":
            assert page.count("data:image/png;base64,") >= 3


def test_a_figure_mark_at_the_start_of_a_line_stays_inside_its_paragraph():
    markdown = pytest.importorskip("markdown")
    spec = importlib.util.spec_from_file_location("hooks", DOCS / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    page = "The index is\n<!--n:a.b-->121<!--/n--> N m, *low*.\n"
    assert (
        markdown.markdown(hooks.on_page_markdown(page))
        == "<p>The index is\n121 N m, <em>low</em>.</p>"
    )
    assert "<p>" not in markdown.markdown(page).split("121")[1]  # what the hook prevents


def test_no_inline_figure_mark_starts_a_line():
    """A line starting with `<!--` opens a raw HTML block in Markdown, which would split the
    paragraph on GitHub (the site drops the marks first); a mark whose value is a block (a
    table: the value starts with a newline) may start a line."""
    found = []
    for page in [*sorted(DOCS.glob("*.md")), *sorted(DOCS.glob("studies/*.md"))]:
        text = re.sub(r"^```.*?^```", "", page.read_text(encoding="utf-8"), flags=re.S | re.M)
        for line in text.splitlines():
            if re.match(r"<!--n:[a-z0-9_.]+-->[^\n]", line):
                found.append(f"{page.relative_to(DOCS)}: {line[:60]}")
    assert not found, "join these marks to the line before:\n" + "\n".join(found)


def test_the_api_pages_show_examples_as_code_and_sphinx_roles_as_names():
    """docs/griffe_comments.py, which mkdocs.yml loads: flush usage examples become code blocks,
    Sphinx roles code spans, prose stays prose."""
    pytest.importorskip("griffe")
    spec = importlib.util.spec_from_file_location("griffe_comments", DOCS / "griffe_comments.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    fence = module.fence_examples
    text = "Title.\n\njaxfinger simulate --list\njaxfinger tune --out DIR\n\nSee :func:`~a.b.load`."
    assert fence(text) == (
        "Title.\n\n```bash\njaxfinger simulate --list\njaxfinger tune --out DIR\n```\n\nSee `load`."
    )
    code = 'ctrl = jf.controllers.get("ndo_pid")  # the PID\nres.gains'
    assert fence(code) == f"```python\n{code}\n```"
    prose = "With z = exp(j w T) (T the control period):\n\nz = log(value)\n\nArgs:\n    x: (n,) m."
    assert fence(prose) == prose
    assert module._trailing_comment('    q: jax.Array  # (N, n) rad, "#" in strings kept') == (
        '(N, n) rad, "#" in strings kept'
    )
    assert module._trailing_comment('    label: str = "a # b"') is None


# --- the study pages hold no hand-copied figure ----------------------------------------------

_NUMBER = re.compile(r"(?<![\w.`/-])[-+−]?\d[\d,.]*(?:e[-+]?\d+)?(?![\w`/])")
_NUMBERED_NAME = re.compile(
    r"\b(?:eq|eqs|Table|Tables|Sec|Fig|Figs)\.?\s*\(?\d+(?:[-–,]\s*\d+)*\)?"
)


def hand_figures(text: str) -> list[str]:
    """The numbers of a study page that no `<!--n:...-->` mark inserted: outside marks, code
    blocks, code spans, headings, link targets and numbered names (`eq. 38`, `Table 1`)."""
    text = re.sub(r"<!--n:[a-z0-9_.]+-->.*?<!--/n-->", " ", text, flags=re.S)
    text = re.sub(r"^```.*?^```", " ", text, flags=re.S | re.M)
    text = re.sub(r"<!--.*?-->", " ", text, flags=re.S)
    text = re.sub(r"`[^`\n]*`", " ", text)
    text = re.sub(r"\]\([^)]*\)", "]", text)
    text = re.sub(r"^#.*$", " ", text, flags=re.M)
    text = _NUMBERED_NAME.sub(" ", text)
    return _NUMBER.findall(text)


def test_the_hand_figure_finder_finds_them():
    page = "# Step 2\nIt took 3.5 s (`--seeds 5`), eq. 38, <!--n:a.b-->1.2<!--/n--> and 4e-3.\n"
    assert hand_figures(page) == ["3.5", "4e-3"]


def test_no_study_page_holds_a_figure_its_data_did_not_insert():
    found = {
        page.name: figures
        for page in sorted((DOCS / "studies").glob("*.md"))
        if (figures := hand_figures(page.read_text(encoding="utf-8")))
    }
    assert not found, f"hand-written figures on study pages (mark them from data): {found}"
