"""The package's structure: no module imports another's private names, imports run down the layers,
and the import graph has no circle. Read from the source (the AST), nothing is imported."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "daejnea"

#: Each module's layer (the longest matching prefix decides); a module imports its own layer or below. The
#: provenance record reads a robot's, so it sits above the robots though its package (config) is the files'.
#: The grasp's contact parameters (robots.contact: config and core only) travel with the system's Grasp, so
#: they sit below the system though their package is the robots'; so do the drives' losses (robots.losses:
#: config and core only), which the system carries for the controllers' model.
LAYERS = {
    "daejnea": 0, "daejnea.core": 0, "daejnea.config": 0, "daejnea._kernels": 0,
    "daejnea.system": 1, "daejnea.robots.contact": 1, "daejnea.robots.losses": 1,
    "daejnea.dynamics.recursion": 1, "daejnea.planning.trajectory": 1,
    "daejnea.planning.waypoints": 1, "daejnea.viz": 1,
    "daejnea.robots": 2, "daejnea.dynamics": 2, "daejnea.planning.ik": 2, "daejnea.config.provenance": 2,
    "daejnea.planning": 3, "daejnea.control": 3, "daejnea.sim": 3,
    "daejnea.identification": 4, "daejnea.study": 4, "daejnea.sim.validation": 4,
    "daejnea.bench": 5, "daejnea.cli": 5,
}
#: Private by name, public by role: the compiled kernels' package is the layer every module reaches them by.
ALLOWED_PRIVATE = {"_kernels"}


def _modules() -> dict[str, ast.Module]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = (ast.parse(path.read_text(encoding="utf-8")), path.name == "__init__.py")
    return out


def _imports(name: str, tree: ast.Module, is_package: bool) -> list[tuple[str, list[str], int]]:
    """``(module imported, names, line)`` of every import of a daejnea module, at any depth."""
    package = name if is_package else name.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "daejnea":
                out.append((target, [a.name for a in node.names], node.lineno))
        elif isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names if a.name.split(".")[0] == "daejnea"]
    return out


def _layer(module: str) -> int:
    best = max((p for p in LAYERS if module == p or module.startswith(p + ".")), key=len)
    return LAYERS[best]


def test_no_module_imports_another_modules_private_names():
    bad = [f"{name}:{line} imports {n} from {target}" for name, (tree, pkg) in _modules().items()
           for target, names, line in _imports(name, tree, pkg) for n in names
           if n.startswith("_") and not n.startswith("__") and n not in ALLOWED_PRIVATE and target != name]
    assert not bad, bad


def test_imports_run_down_the_layers():
    modules = _modules()
    assert all(any(m == p or m.startswith(p + ".") for p in LAYERS) for m in modules), "a module without a layer"
    bad = [f"{name}:{line} (layer {_layer(name)}) imports {target} (layer {_layer(target)})"
           for name, (tree, pkg) in modules.items() for target, _, line in _imports(name, tree, pkg)
           if target != "daejnea" and _layer(target) > _layer(name)]
    assert not bad, bad


def test_the_import_graph_has_no_circle():
    modules = _modules()
    graph = {name: {t for t, _, _ in _imports(name, tree, pkg) if t in modules and t != name and t != "daejnea"}
             for name, (tree, pkg) in modules.items()}
    # a package's __init__ importing its own modules is not a circle through them
    for name in graph:
        graph[name] = {t for t in graph[name] if not t.startswith(name + ".")}
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m):
        state[m] = 1
        path.append(m)
        for t in graph[m]:
            if state.get(t) == 1:
                raise AssertionError("import circle: " + " -> ".join(path[path.index(t):] + [t]))
            if t not in state:
                visit(t)
        path.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
