"""The package's layers (docs/architecture.md): imports go one way, down the layers, with no cycle.

Read from the source (every ``import`` statement, also those inside functions), so the test
runs nothing of the model. A new module must be given a layer here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "rvmodel"

#: Bottom to top. A module may import its own layer (without a cycle) and the layers below.
LAYERS = (
    ("base", ["_jit", "cancel", "io.safe_write", "io.measured"]),
    ("physics", ["physics.*"]),
    ("numerics", ["numerics.*"]),
    ("records", ["parameters", "run", "result", "_aside"]),
    ("solver", ["solver", "_aside_child"]),
    ("files", ["io.paramfile"]),
    ("studies", ["studies.*"]),
    ("commands", ["cli", "bench", "__main__", "__init__"]),
)


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PKG.rglob("*.py")):
        parts = path.relative_to(PKG).with_suffix("").parts
        if parts[-1] == "__init__" and len(parts) > 1:
            name = ".".join(parts[:-1]) + ".__init__"
        else:
            name = ".".join(parts)
        out[name] = path
    return out


def _layer(name: str) -> int:
    for rank, (_, members) in enumerate(LAYERS):
        for m in members:
            if name == m or (m.endswith(".*") and name.startswith(m[:-1])):
                return rank
    raise AssertionError(f"rvmodel.{name} has no layer in tests/test_layers.py LAYERS")


def _resolve(name: str, node: ast.ImportFrom | ast.Import, modules) -> list[str]:
    """The rvmodel modules (dotted, without ``rvmodel.``) an import statement in ``name`` loads."""
    pkg = name.split(".")[:-1]
    found = []
    if isinstance(node, ast.Import):
        bases = [a.name for a in node.names if a.name == "rvmodel" or a.name.startswith("rvmodel.")]
        candidates = [[b.removeprefix("rvmodel").lstrip(".")] for b in bases]
    else:
        if node.level:
            base = pkg[: len(pkg) - (node.level - 1)] + (node.module.split(".") if node.module else [])
        elif node.module and (node.module == "rvmodel" or node.module.startswith("rvmodel.")):
            base = node.module.split(".")[1:]
        else:
            return []
        base_name = ".".join(base)
        candidates = [[f"{base_name}.{a.name}" if base_name else a.name, base_name] for a in node.names]
    for options in candidates:
        for opt in options:
            key = opt if opt in modules else f"{opt}.__init__" if f"{opt}.__init__" in modules else None
            if opt == "":
                key = "__init__"
            if key:
                found.append(key)
                break
    return found


def _graph():
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                deps.update(_resolve(name, node, modules))
        deps.discard(name)
        graph[name] = deps
    return graph


def test_every_module_has_a_layer():
    for name in _modules():
        if not name.endswith(".__init__"):
            _layer(name)


def test_nothing_imports_upward():
    wrong = []
    for name, deps in _graph().items():
        if name.endswith(".__init__") and name != "__init__":
            continue  # a subpackage's __init__ holds only its docstring
        for dep in deps:
            if dep.endswith(".__init__"):
                continue
            if _layer(dep) > _layer(name):
                wrong.append(f"rvmodel.{name} ({LAYERS[_layer(name)][0]}) imports rvmodel.{dep} "
                             f"({LAYERS[_layer(dep)][0]})")  # fmt: skip
    assert not wrong, "\n".join(wrong)


def test_no_import_cycle():
    graph = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(d):] + [d]))
            if d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)


def test_the_checker_sees_an_upward_import(tmp_path, monkeypatch):
    """The layer test can fail: an upward import planted in a copy of a physics module is found."""
    graph = _graph()
    assert "numerics.kernel" in graph["solver"] or any(d.startswith("numerics.") for d in graph["solver"])
    fake = {**_modules()}
    planted = tmp_path / "geometry.py"
    planted.write_text((PKG / "physics" / "geometry.py").read_text() + "\nfrom ..solver import simulate\n")
    deps = set()
    for node in ast.walk(ast.parse(planted.read_text())):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            deps.update(_resolve("physics.geometry", node, fake))
    assert "solver" in deps and _layer("solver") > _layer("physics.geometry")


@pytest.mark.parametrize("public", ["simulate", "Parameters", "Result", "sweep"])
def test_public_api_names_stay(public):
    import rvmodel

    assert hasattr(rvmodel, public)


def test_the_docs_picture_of_the_layers_is_current():
    """docs/layers.svg is drawn from these layers and imports by scripts/layers.py."""
    import subprocess
    import sys

    script = PKG.parent / "scripts" / "layers.py"
    run = subprocess.run([sys.executable, str(script), "--check"], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr


def test_the_app_has_no_import_cycle_and_rvmodel_never_imports_it():
    app = PKG.parent / "app"
    names = {p.stem for p in app.glob("*.py")}
    graph = {}
    for path in app.glob("*.py"):
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                deps.update([node.module] if node.module else [a.name for a in node.names])
            elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("app."):
                deps.add(node.module.split(".")[1])
        graph[path.stem] = {d for d in deps if d in names} - {path.stem}

    def reaches(a, b, seen=()):
        return any(d == b or (d not in seen and reaches(d, b, (*seen, d))) for d in graph[a])

    cycles = sorted(f"app.{a} <-> app.{b}" for a in graph for b in graph[a] if reaches(b, a))
    assert not cycles, cycles
    for path in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                assert not any(m == "app" or m.startswith("app.") for m in mods), f"{path} imports the app"
