"""The import graph of ``src/alpromp``: no circles, no arrow up the layers of docs/architecture.md.

Every ``import`` counts, wherever it stands: at the top of a module, inside a function (a lazy
import) or under ``TYPE_CHECKING``. ``from package import name`` is an arrow to the submodule
``package.name`` where there is one, else to the package. Importing a submodule runs its
package's ``__init__`` first; that implicit arrow is not counted (a package's ``__init__`` may
import its own submodules).
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

#: The layers, lowest first (docs/architecture.md, "Import layers"). A module may import modules
#: of its own layer or of lower ones, never of a higher one. A package's name stands for the
#: package and all its modules.
LAYERS: tuple[tuple[str, ...], ...] = (
    # foundations: no alpromp imports of their own but among themselves
    (
        "alpromp",
        "alpromp._validation",
        "alpromp._linalg",
        "alpromp._params",
        "alpromp._state",
        "alpromp.compat",
    ),
    ("alpromp._isolation",),
    # the numeric core
    ("alpromp.poses", "alpromp.basis"),
    ("alpromp.context", "alpromp.promp"),
    ("alpromp.context_types",),
    ("alpromp.via_points", "alpromp.library"),
    # the demonstration record
    ("alpromp.demonstration",),
    # learning: strategies build on acquisition, planning and the learner on both
    ("alpromp.acquisition",),
    ("alpromp.strategies", "alpromp.success", "alpromp.configurations"),
    ("alpromp.planning",),
    ("alpromp.learner",),
    # files
    ("alpromp.rosbag",),
    ("alpromp.formats",),
    # sessions and their pictures and words
    ("alpromp.errors",),
    ("alpromp.config", "alpromp.display", "alpromp.plotting", "alpromp.robot"),
    ("alpromp.picture", "alpromp.store"),
    # applications: the simulator, the experiments, the page, the command
    ("alpromp.sim",),
    ("alpromp.experiments", "alpromp.serve"),
    ("alpromp.cli",),
)


def _modules() -> dict[str, tuple[Path, str]]:
    """Every module: its name -> (file, the package that relative imports start from)."""
    out = {}
    for path in sorted((SRC / "alpromp").rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
            package = ".".join(parts)
        else:
            package = ".".join(parts[:-1])
        out[".".join(parts)] = (path, package)
    return out


def import_graph() -> dict[str, dict[str, int]]:
    """Module -> {imported alpromp module: line of the first such import}."""
    modules = _modules()
    graph: dict[str, dict[str, int]] = {}
    for name, (path, package) in modules.items():
        arrows: dict[str, int] = {}
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                targets = [
                    f"{module}.{alias.name}" if f"{module}.{alias.name}" in modules else module
                    for alias in node.names
                ]
            for target in targets:
                if target in modules and target != name:
                    arrows.setdefault(target, node.lineno)
        graph[name] = arrows
    return graph


def layer_of(module: str) -> int:
    """The index of ``module``'s layer (the layer of its longest listed prefix)."""
    best, where = -1, None
    for i, layer in enumerate(LAYERS):
        for entry in layer:
            if (module == entry or module.startswith(entry + ".")) and len(entry) > best:
                best, where = len(entry), i
    if where is None:
        raise AssertionError(f"{module} is in no layer of tests/test_architecture.py: add it")
    return where


def cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The import circles: every strongly connected component of more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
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
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_the_import_graph_has_no_circles():
    assert cycles(import_graph()) == []


def test_no_module_imports_from_a_higher_layer():
    graph = import_graph()
    upward = [
        f"{module} (layer {layer_of(module)}) imports {target} (layer {layer_of(target)}), line {line}"
        for module, arrows in sorted(graph.items())
        for target, line in sorted(arrows.items())
        if layer_of(target) > layer_of(module)
    ]
    assert upward == []


def test_the_library_imports_neither_the_simulator_nor_the_experiments():
    apps = ("alpromp.sim", "alpromp.experiments", "alpromp.cli", "alpromp.serve")
    graph = import_graph()
    library = [m for m in graph if not any(m == a or m.startswith(a + ".") for a in apps)]
    wrong = [
        (m, t) for m in library for t in graph[m] if any(t == a or t.startswith(a + ".") for a in apps[:2])
    ]
    assert wrong == []


def test_the_check_sees_a_circle_and_an_upward_import():
    """The checks themselves: a made-up circle is found, and a made-up arrow up the layers."""
    assert cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}}) == [["a", "b", "c"]]
    assert layer_of("alpromp.acquisition") < layer_of("alpromp.strategies")
    assert layer_of("alpromp.demonstration") < layer_of("alpromp.rosbag") < layer_of("alpromp.formats")
    assert layer_of("alpromp.sim.tasks.drill") == layer_of("alpromp.sim")


def test_no_module_imports_another_modules_private_names():
    """A name with a leading underscore is its module's own: other modules import public names
    (the private modules ``_validation``, ``_linalg``, ... are shared by design and export public
    names)."""
    private = []
    for name, (path, _) in _modules().items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("alpromp"):
                private += [
                    f"{name} imports {node.module}.{alias.name}, line {node.lineno}"
                    for alias in node.names
                    if alias.name.startswith("_") and not alias.name.startswith("__")
                ]
    assert private == []
