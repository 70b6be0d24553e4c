"""The package layout: layers, no import cycles, module sizes, one registry."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import lqgfourier as lf

SRC = Path(lf.__file__).resolve().parent

# Lowest first: a module may import modules of its own layer or of lower ones only.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("core",),
    ("transforms", "io"),
    ("atmosphere", "telemetry"),
    ("kalman",),
    ("pfc", "eof"),
    ("predictors",),
    ("evaluation", "analysis"),
    ("experiments",),
    ("plotting",),
    ("reporting",),
    ("cli",),
)
LAYER_OF = {package: rank for rank, packages in enumerate(LAYERS) for package in packages}
# The package's front door and the deprecated aliases import everything by design.
TOP_LEVEL = {"lqgfourier", "lqgfourier.__main__", "lqgfourier._compat"}
MAX_LINES = 600


def _module_name(path: Path) -> str:
    parts = ("lqgfourier", *path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, name: str) -> set[str]:
    """Modules of the package imported anywhere in ``path`` (functions included)."""
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "lqgfourier")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                module = ".".join([*base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            if module.split(".")[0] != "lqgfourier":
                continue
            # "from . import fourier" imports a module, not a name of the package.
            submodules = {f"{module}.{a.name}" for a in node.names} & set(MODULES)
            found |= submodules
            if len(submodules) < len(node.names):
                found.add(module)
    return found


MODULES = {_module_name(p): p for p in sorted(SRC.rglob("*.py"))}
GRAPH = {name: _imports(path, name) - {name} for name, path in MODULES.items()}


def _layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYER_OF.get(parts[1]) if len(parts) > 1 else None


def test_every_subpackage_has_a_layer():
    packages = {p.parent.name for p in SRC.rglob("__init__.py") if p.parent != SRC}
    assert packages == set(LAYER_OF), "add the new package to LAYERS (and docs/organisation.rst)"
    flat = sorted(p.name for p in SRC.glob("*.py"))
    assert flat == ["__init__.py", "__main__.py", "_compat.py"]


@pytest.mark.parametrize("module", sorted(set(MODULES) - TOP_LEVEL))
def test_no_import_from_a_higher_layer(module):
    own = _layer(module)
    assert own is not None, module
    for target in sorted(GRAPH[module]):
        assert target not in TOP_LEVEL, f"{module} imports the top-level package {target}"
        other = _layer(target)
        assert other is not None and other <= own, (
            f"{module} (layer {own}) imports {target} (layer {other})"
        )


def test_no_import_cycle():
    # Tarjan's strongly connected components over the module graph.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in GRAPH.get(v, ()):
            if w not in MODULES or w in TOP_LEVEL:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for module in MODULES:
        if module not in index and module not in TOP_LEVEL:
            visit(module)
    # A package's __init__ re-exports its modules, which import their siblings directly
    # (never the __init__), so a cycle through an __init__ is a real cycle too.
    assert cycles == []


@pytest.mark.parametrize("module", sorted(MODULES))
def test_module_size(module):
    n_lines = len(MODULES[module].read_text().splitlines())
    assert n_lines <= MAX_LINES, f"{module} has {n_lines} lines (limit {MAX_LINES})"


def test_only_plotting_imports_matplotlib():
    offenders = []
    for name, path in MODULES.items():
        if name.startswith("lqgfourier.plotting"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            modules = []
            if isinstance(node, ast.Import):
                modules = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                modules = [node.module or ""]
            if any(m.split(".")[0] == "matplotlib" for m in modules):
                offenders.append(name)
    assert offenders == []


def test_one_registry_serves_the_cli_and_the_experiments(monkeypatch):
    from lqgfourier.cli import replay as cli_replay
    from lqgfourier.experiments import run, spec
    from lqgfourier.predictors import registry

    class Recorder(lf.Integrator):
        pass

    monkeypatch.setitem(registry.REGISTRY, "recorder", Recorder)
    for module in (cli_replay, run, spec):
        assert module.REGISTRY is registry.REGISTRY
    assert registry.predictor_class("recorder") is Recorder
    with pytest.raises(ValueError, match="unknown predictor 'nope'; registered: integrator"):
        registry.predictor_class("nope")


def test_no_module_is_shadowed_by_a_name_of_its_package():
    # lqgfourier.kalman.filter_bank must be one thing: a module or the function.
    import importlib

    clashes = []
    for name in MODULES:
        package, _, leaf = name.rpartition(".")
        if package not in MODULES:
            continue
        parent = importlib.import_module(package)
        exported = leaf in getattr(parent, "__all__", ())
        if exported and not isinstance(getattr(parent, leaf), type(lf)):
            clashes.append(name)
    assert clashes == []


def test_the_organisation_page_shows_every_module():
    import re

    page = (SRC.parents[1] / "docs" / "organisation.rst").read_text()
    listed, folder = set(), ""
    for line in page.splitlines():
        entry = re.search(r"[├└]── (\S+)", line)
        if entry is None:
            continue
        if entry.group(1).endswith("/"):
            folder = entry.group(1).rstrip("/")
        elif line.startswith("   │") or line.startswith("       "):
            listed.add(f"{folder}/{entry.group(1)}")
        else:
            listed.add(entry.group(1))
    files = {str(path.relative_to(SRC)) for path in MODULES.values() if path.name != "__init__.py"}
    assert sorted(files - listed) == [], "add these modules to docs/organisation.rst's tree"
    assert sorted(listed - files - {"__init__.py"}) == [], "the page lists modules that are gone"
