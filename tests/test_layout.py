"""The package's layers: no import cycle between its parts, and the data flow's lower layers never
import the higher ones. A part is a subpackage (`locomotion/sim/`) or a top-level module
(`locomotion/config.py`); every import counts, lazy ones and type-checking ones too."""

from __future__ import annotations

import ast
from pathlib import Path

import locomotion

PACKAGE = Path(locomotion.__file__).parent
# task file → config → scene and sim → env → algorithm → training loops: what each may not import
NEVER_IMPORTS = {
    "config": {"sim", "env", "algos", "train"},
    "sim": {"env", "algos", "train"},
    "env": {"algos", "train"},
    "algos": {"sim", "env", "train"},
}


def part(module: str) -> str:
    """`locomotion.sim.scene` -> `sim`, `locomotion.config` -> `config`."""
    return module.split(".")[1]


def imported_parts(path: Path) -> set[str]:
    """The parts of the package that the module at `path` imports."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        found |= {part(name) for name in names if name.startswith("locomotion.")}
    return {p for p in found if (PACKAGE / p).is_dir() or (PACKAGE / f"{p}.py").is_file()}


def import_graph() -> dict[str, set[str]]:
    """Part -> the other parts it imports."""
    graph: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        relative = path.relative_to(PACKAGE)
        if relative == Path("__init__.py"):
            continue
        name = relative.parts[0].removesuffix(".py")
        graph.setdefault(name, set()).update(imported_parts(path) - {name})
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as [a, b, ..., a], or None (depth-first search)."""
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> list[str] | None:
        if node in path:
            return [*path[path.index(node) :], node]
        if node in done:
            return None
        for child in sorted(graph.get(node, ())):
            if cycle := visit(child, [*path, node]):
                return cycle
        done.add(node)
        return None

    for start in sorted(graph):
        if cycle := visit(start, []):
            return cycle
    return None


def test_no_import_cycle_between_the_package_parts():
    cycle = find_cycle(import_graph())
    assert cycle is None, f"import cycle: {' -> '.join(cycle or [])}"


def test_the_cycle_finder_finds_a_cycle_and_passes_a_chain():
    assert find_cycle({"algos": {"train"}, "train": {"algos", "env"}, "env": set()}) == [
        "algos",
        "train",
        "algos",
    ]
    assert find_cycle({"train": {"algos", "env"}, "algos": {"config"}, "env": {"config"}}) is None


def test_lower_layers_never_import_higher_ones():
    graph = import_graph()
    wrong = {lower: sorted(graph[lower] & higher) for lower, higher in NEVER_IMPORTS.items()}
    assert not any(wrong.values()), f"lower layers importing higher ones: {wrong}"
