"""The import rules of docs/ARCHITECTURE.md, read from the code: no cycles, layers point down."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pe_game", "learners")

#: ``pe_game`` layers, bottom up: a module of a layer imports only from the layers listed for it.
LAYERS = {
    "core": ("atomic", "resources", "thesis", "maps", "grid", "visibility", "cache", "solver", "dmp", "slip",
            "offset_game", "states", "game", "spec", "limits", "policies", "mapgen",
            "two_pursuers", "rules", "continuous"),
    "render": ("render",),
    "envs": ("envs",),
    "analysis": ("analysis",),
    "benchmarks": ("benchmarks",),
    "cli": ("cli",),
}
MAY_IMPORT = {
    "core": {"core"},
    "render": {"core", "render"},
    "envs": {"core", "render", "envs"},
    "analysis": {"core", "analysis"},
    "benchmarks": {"core", "envs", "analysis", "benchmarks"},
    "cli": set(LAYERS),
}
#: The shared layer of the learners: it imports no trainer.
LEARNERS_BASE = ("learners.nets", "learners.runs", "learners.config", "learners.search", "learners.batching")


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


MODULES = _modules()


def _imports(name: str) -> set[str]:
    """Project modules that ``name`` imports anywhere (module level or inside functions)."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


GRAPH = {name: _imports(name) for name in MODULES}


def _layer(name: str) -> str | None:
    if not name.startswith("pe_game."):
        return None
    top = name.split(".")[1]
    return next((layer for layer, tops in LAYERS.items() if top in tops), None)


def test_every_pe_game_module_has_a_layer():
    loose = [m for m in MODULES if m.startswith("pe_game.") and _layer(m) is None]
    assert not loose, f"give these modules a layer in LAYERS: {loose}"


def test_no_import_cycles():
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(GRAPH[v]):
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

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    assert not cycles, f"modules that import each other in a circle: {cycles}"


def test_pe_game_never_imports_learners():
    bad = {m: sorted(d for d in deps if d.startswith("learners")) for m, deps in GRAPH.items() if m.startswith("pe_game")}
    assert not {m: d for m, d in bad.items() if d}


@pytest.mark.parametrize("layer", list(LAYERS))
def test_pe_game_layers_import_downwards(layer):
    wrong = {
        m: sorted(d for d in deps if _layer(d) not in MAY_IMPORT[layer] and d != "pe_game")
        for m, deps in GRAPH.items()
        if _layer(m) == layer
    }
    assert not {m: d for m, d in wrong.items() if d}, f"{layer} may import only {sorted(MAY_IMPORT[layer])}"


def test_the_learners_shared_layer_imports_no_trainer():
    wrong = {m: sorted(d for d in GRAPH[m] if d.startswith("learners") and d not in LEARNERS_BASE) for m in LEARNERS_BASE}
    assert not {m: d for m, d in wrong.items() if d}


def test_the_rules_catch_a_cycle_and_an_upward_import():
    """The checks above can fail: a planted cycle and a core module importing an adapter."""
    GRAPH["pe_game.grid"].add("pe_game.solver")  # solver -> grid already
    GRAPH["pe_game.maps"].add("pe_game.envs.parallel")
    try:
        with pytest.raises(AssertionError, match="circle"):
            test_no_import_cycles()
        with pytest.raises(AssertionError, match="core may import only"):
            test_pe_game_layers_import_downwards("core")
    finally:
        GRAPH["pe_game.grid"].discard("pe_game.solver")
        GRAPH["pe_game.maps"].discard("pe_game.envs.parallel")
