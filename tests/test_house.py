"""House rules of the package layout (docs: DESIGN.md, "Rules of the house"), read from the source.

The import graph is built with `ast` from every module of `jaxfinger`, with every import
counted wherever it stands (module level or inside a function), relative imports resolved, and
`from package import name` counted as an import of the submodule `package.name` when there is
one, else of `package` (its `__init__`). The lazy `__getattr__` of `jaxfinger/__init__.py` is
left out: it loads the public names on first use and is no dependency of the package itself.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = "jaxfinger"

# What `jaxfinger.io` may import besides itself: the package root (for `__version__`; its own
# module level imports only `runtime`), the XLA/runtime settings and the exit helper. None of
# them imports any layer of the package.
IO_MAY_IMPORT = {"jaxfinger", "jaxfinger.runtime", "jaxfinger._process"}
LAYERS_ABOVE_IO = ("sim", "optim", "scale", "paper", "cli", "plotting", "controllers", "dynamics")


def _modules(root: pathlib.Path) -> dict[str, tuple[pathlib.Path, bool]]:
    """Dotted module name -> (file, is a package `__init__`)."""
    out = {}
    for f in sorted((root / PACKAGE).rglob("*.py")):
        parts = list(f.relative_to(root).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join(parts)] = (f, is_pkg)
    return out


def _lazy_getattr_nodes(tree: ast.Module) -> set[int]:
    nodes = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name == "__getattr__":
            nodes |= {id(n) for n in ast.walk(node)}
    return nodes


def import_graph(root: pathlib.Path = ROOT) -> dict[str, set[str]]:
    """Module -> the package modules it imports (anywhere in its source)."""
    modules = _modules(root)

    def owner(name: str) -> str | None:  # the module a dotted name lives in
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for name, (path, is_pkg) in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        skip = _lazy_getattr_nodes(tree) if name == PACKAGE else set()
        base = name.split(".") if is_pkg else name.split(".")[:-1]
        deps = set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                deps |= {owner(a.name) for a in node.names if a.name.split(".")[0] == PACKAGE}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    prefix = base[: len(base) - node.level + 1]
                    target = ".".join(prefix + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.split(".")[0] != PACKAGE:
                    continue
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    deps.add(sub if sub in modules else owner(target))
        deps.discard(None)
        deps.discard(name)
        graph[name] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    component = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        component.append(w)
                        if w == v:
                            break
                    if len(component) > 1:
                        out.append(sorted(component))
    return out


def _describe(graph, component) -> str:
    inside = set(component)
    return "; ".join(f"{m} -> {sorted(graph[m] & inside)}" for m in component)


def test_the_package_has_no_import_cycle():
    graph = import_graph()
    found = cycles(graph)
    assert not found, "import cycles: " + " | ".join(_describe(graph, c) for c in found)


def test_io_imports_nothing_from_the_layers_above_it():
    graph = import_graph()
    io_modules = [m for m in graph if m == "jaxfinger.io" or m.startswith("jaxfinger.io.")]
    assert "jaxfinger.io.provenance" in io_modules
    bad = {}
    for m in io_modules:
        outside = {d for d in graph[m] if not d.startswith("jaxfinger.io")}
        above = {d for d in outside if d.split(".")[1:2] and d.split(".")[1] in LAYERS_ABOVE_IO}
        if (outside - IO_MAY_IMPORT) or above:
            bad[m] = sorted(outside)
    assert not bad, f"jaxfinger.io imports from above it: {bad}"


def test_plant_type_dispatch_lives_only_in_the_registry():
    """`isinstance(x, Plant | TendonPlant | PLANT_TYPES)` only in `jaxfinger.dynamics.models`."""
    names = {"Plant", "TendonPlant", "PLANT_TYPES"}

    def type_names(node):
        for n in ast.walk(node):
            if isinstance(n, ast.Name):
                yield n.id
            elif isinstance(n, ast.Attribute):
                yield n.attr

    sites = []
    for name, (path, _) in _modules(ROOT).items():
        if name == "jaxfinger.dynamics.models":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id == "isinstance"
                and len(node.args) == 2
                and names & set(type_names(node.args[1]))
            ):
                sites.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not sites, f"plant type dispatch outside dynamics/models.py: {sites}"


# The analysis itself: it must see what the tests above rely on.


def _write_package(root: pathlib.Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / PACKAGE / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_the_analysis_finds_a_cycle_made_by_a_function_level_import(tmp_path):
    _write_package(
        tmp_path,
        {
            "__init__.py": "def __getattr__(name):\n    from .sub import b\n    return b\n",
            "sub/__init__.py": "from . import a\n",
            "sub/a.py": "def f():\n    from .b import g\n    return g\n",
            "sub/b.py": "from jaxfinger.sub.a import f\n",
            "c.py": "from .sub import a\n",
        },
    )
    graph = import_graph(tmp_path)
    assert graph["jaxfinger"] == set()  # the lazy __getattr__ is left out
    assert graph["jaxfinger.sub"] == {"jaxfinger.sub.a"}
    assert graph["jaxfinger.c"] == {"jaxfinger.sub.a"}
    assert cycles(graph) == [["jaxfinger.sub.a", "jaxfinger.sub.b"]]


@pytest.mark.parametrize(
    ("edge", "kind"),
    [
        (("jaxfinger.io.provenance", "jaxfinger.io.processes"), "inside a function"),
        (("jaxfinger.io.provenance", "jaxfinger.runtime"), "`from .. import runtime`"),
        (("jaxfinger.dynamics", "jaxfinger.dynamics.plants"), "a subpackage re-export"),
    ],
)
def test_the_analysis_sees_every_kind_of_import_in_the_package(edge, kind):
    source, target = edge
    assert target in import_graph()[source], kind


# --- public signatures -----------------------------------------------------------------------

MAX_PARAMETERS = 12  # DESIGN.md: more means the options want to be an object


def _public_callables():
    """`(qualified name, callable)` of every public function and method: each module's
    `__all__` (re-exports included, e.g. `jaxfinger.optim.pso.minimize`). A dataclass's
    generated `__init__` is left out: its parameters are a record's fields (`TuneResult`,
    `Identification`), not options."""
    import dataclasses
    import importlib
    import inspect

    for path in sorted((ROOT / "jaxfinger").rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if any(p.startswith("_") for p in parts[1:]) or parts[-1] == "__main__":
            continue
        module = importlib.import_module(".".join(parts))
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name, None)
            members = [(f"{module.__name__}.{name}", obj)]
            if inspect.isclass(obj):
                members += [
                    (f"{module.__name__}.{name}.{m}", f)
                    for m, f in vars(obj).items()
                    if not m.startswith("_")
                    or (m == "__init__" and not dataclasses.is_dataclass(obj))
                ]
            for qual, f in members:
                f = getattr(f, "__func__", f)  # classmethod / staticmethod
                if inspect.isfunction(f):
                    yield qual, f


def test_no_public_function_takes_more_than_twelve_parameters():
    import inspect

    found = dict(_public_callables())
    assert "jaxfinger.optim.pso.minimize" in found and "jaxfinger.scale.sweep.sweep" in found
    over = {
        q: n
        for q, f in found.items()
        if (n := len(inspect.signature(f).parameters)) > MAX_PARAMETERS
    }
    assert not over, f"public functions with more than {MAX_PARAMETERS} parameters: {over}"
