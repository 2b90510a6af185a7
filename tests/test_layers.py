"""The shape of the import graph: no cycles, no import of a higher layer, small modules.

Layers, from the top: the CLI; the public API (``tsmc/__init__``) and ``tsmc.batch``; the
pipelines; the methods (control, solvers, markers, reports and the OpenSim converter); the model
quantities (plant, geometry, model); file I/O; errors, the constants the CLI parser
needs (``tsmc.defaults``) and the lazy attribute loader (``tsmc.lazy``), which import
nothing of tsmc. A module may import its own layer
and the layers below it. Every import is read from the source (``ast``), at module level
and inside functions alike, so a deferred import cannot hide an upward edge; the one
upward edge allowed is listed in ``ALLOWED`` with its reason.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = (
    ("tsmc.cli",),
    ("tsmc", "tsmc.batch"),
    ("tsmc.pipelines", "tsmc.render"),
    ("tsmc.control", "tsmc.solvers", "tsmc.markers", "tsmc.reports", "tsmc.osim",
     "tsmc.plots"),
    ("tsmc.plant", "tsmc.geometry", "tsmc.model", "tsmc.muscles"),
    ("tsmc.io",),
    ("tsmc.errors", "tsmc.defaults", "tsmc.lazy"),
)
ALLOWED = {
    # a model given as .osim is converted on demand, when it is loaded
    ("tsmc.model.loading", "tsmc.osim.convert"),
}


def _modules() -> dict[str, Path]:
    """Every module of the installed layout: tsmc/ as ``tsmc``, cli/ as ``tsmc.cli``."""
    found = {}
    for folder, package in ((ROOT / "tsmc", "tsmc"), (ROOT / "cli", "tsmc.cli")):
        for path in folder.rglob("*.py"):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join([package, *parts])] = path
    return found


MODULES = _modules()


def _imports(name: str, path: Path) -> list[tuple[str, bool]]:
    """(imported tsmc module, at module level) of every import in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    top_level = {id(node) for node in tree.body}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            # ``from package import module`` imports the module
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                       for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target and target != name:
                out.append((target, id(node) in top_level))
    return out


def _layer(module: str) -> int:
    best, depth = None, -1
    for index, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            matches = module == prefix or module.startswith(prefix + ".")
            if matches and prefix.count(".") > depth and (prefix != "tsmc" or module == "tsmc"):
                best, depth = index, prefix.count(".")
    if best is None:
        raise AssertionError(f"{module} is in no layer; add its package to LAYERS")
    return best


def test_every_module_has_a_layer():
    for module in MODULES:
        _layer(module)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_import_from_a_higher_layer(module):
    upward = [
        target for target, _ in _imports(module, MODULES[module])
        if _layer(target) < _layer(module) and (module, target) not in ALLOWED
    ]
    assert not upward, f"{module} (layer {LAYERS[_layer(module)]}) imports {upward}"


def test_no_import_cycles():
    """Module-level imports form no cycle (a cycle makes import order matter)."""
    graph = {m: sorted({t for t, top in _imports(m, p) if top}) for m, p in MODULES.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in graph.get(node, ()):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt):] + [nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)


def test_the_graph_is_read():
    """The reader finds known edges, so the tests above cannot pass by reading nothing."""
    edges = {t for t, _ in _imports("tsmc.plant.stepping", MODULES["tsmc.plant.stepping"])}
    assert {"tsmc.plant.constraints", "tsmc.plant.plant", "tsmc.errors"} <= edges


def test_no_module_above_600_lines():
    """One concept per module: none of the package's modules is longer than 600 lines."""
    long = {m: n for m, p in MODULES.items() if (n := len(p.read_text().splitlines())) > 600}
    assert not long, long


def _private_imports(path: Path) -> list[str]:
    """``module.name`` of every private tsmc module or name that ``path`` imports."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tsmc"):
            found += [f"{node.module}.{a.name}" for a in node.names if a.name.startswith("_")]
            found += [node.module] if any(p.startswith("_") for p in node.module.split(".")) else []
        elif isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name.startswith("tsmc")
                      and any(p.startswith("_") for p in a.name.split("."))]
    return found


def test_tests_use_public_names(tmp_path):
    """Tests exercise the library through its public names, never a private helper."""
    private = {p.name: names for p in sorted((ROOT / "tests").glob("*.py"))
               if (names := _private_imports(p))}
    assert not private, private
    probe = tmp_path / "probe.py"  # the reader sees both kinds of private import
    probe.write_text("from tsmc.plant.plant import _helper\nimport tsmc.plant._impl\n")
    assert _private_imports(probe) == ["tsmc.plant.plant._helper", "tsmc.plant._impl"]
