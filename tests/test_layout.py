"""The floor plan holds: modules small, no private names across module borders, no import
cycles, data flowing one way between the packages, and every package with a public face.

These read the source files (ast), they import nothing of the package.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# folder -> installed package (pyproject.toml's package-dir)
ROOTS = {
    "lidarcam": "lidarcam",
    "calibration": "lidarcam.calibration",
    "fusion": "lidarcam.fusion",
    "detectors": "lidarcam.detectors",
    "datasets": "lidarcam.datasets",
    "bench": "lidarcam.bench",
}
# which packages each package may import (DESIGN.md: datasets -> detectors -> fusion /
# calibration -> bench; the core imports none of the others)
MAY_IMPORT = {
    "lidarcam": set(),
    "datasets": {"lidarcam"},
    "detectors": {"lidarcam", "datasets"},
    "calibration": {"lidarcam", "datasets"},
    "fusion": {"lidarcam", "datasets", "detectors"},
    "bench": {"lidarcam", "datasets", "detectors", "fusion", "calibration"},
}
MAX_LINES = 500
# One algorithm that reads better whole may be longer (the README's layout section says why).
LONG_MODULES: dict[str, int] = {}


def _modules() -> dict[str, Path]:
    out = {}
    for folder, package in ROOTS.items():
        for path in sorted((REPO / folder).rglob("*.py")):
            rel = path.relative_to(REPO / folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out[".".join([package, *parts])] = path
    return out


MODULES = _modules()


def _package_of(module: str) -> str:
    """The top folder ("calibration", "lidarcam", ...) a module name belongs to."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ROOTS else "lidarcam"


def _resolve(module: str, path: Path, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".")
    if path.name != "__init__.py":
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module: str, path: Path, top_level_only: bool):
    """(imported module, imported names, line) of the lidarcam imports of a module."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            target = _resolve(module, path, node)
            if target.startswith("lidarcam"):
                yield target, [a.name for a in node.names], node.lineno
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("lidarcam"):
                    yield alias.name, [], node.lineno


def test_modules_are_small():
    long = {
        str(path.relative_to(REPO)): n
        for path in MODULES.values()
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_LINES
        and n > LONG_MODULES.get(str(path.relative_to(REPO)), 0)
    }
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_no_private_names_cross_module_borders():
    crossings = []
    for module, path in MODULES.items():
        for target, names, line in _imports(module, path, top_level_only=False):
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if target != module and private:
                crossings.append(f"{path.relative_to(REPO)}:{line} imports {private} of {target}")
    assert not crossings, "\n".join(crossings)


def test_packages_import_in_one_direction():
    wrong = []
    for module, path in MODULES.items():
        here = _package_of(module)
        for target, _names, line in _imports(module, path, top_level_only=False):
            there = _package_of(target)
            if there != here and there not in MAY_IMPORT[here] and module != "lidarcam.cli":
                wrong.append(f"{path.relative_to(REPO)}:{line}: {here} imports {target}")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycles():
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for module, path in MODULES.items():
        for target, names, _line in _imports(module, path, top_level_only=False):
            # "from pkg import sub" imports the sub-module when there is one
            for candidate in [f"{target}.{n}" for n in names] + [target]:
                if candidate in MODULES and candidate != module:
                    graph[module].add(candidate)
                    break
    # a package imports its own modules from its __init__: only a module importing its own
    # package's face back is a cycle, so drop the edges from a package to its children
    for module in graph:
        graph[module] = {t for t in graph[module] if not t.startswith(module + ".")}
    cycles, state = [], {}

    def visit(node, stack):
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append(" -> ".join(stack[stack.index(nxt) :] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


@pytest.mark.parametrize("module", sorted(m for m, p in MODULES.items() if p.name == "__init__.py"))
def test_every_package_has_a_public_face(module):
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    names = [
        t.id
        for node in tree.body
        for t in (node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)])
        if isinstance(t, ast.Name)
    ]
    assert "__all__" in names, f"{MODULES[module].relative_to(REPO)} declares no __all__"
