"""The package's layout holds: layers from shared pieces at the bottom to the API and the command
line on top, read from the code's own imports (every import, at module level or inside a
function), with no cycle, no import from a higher layer and no private name used outside the
module that defines it; every subpackage shows its face (a docstring and ``__all__``).

The checks are plain functions over a folder, so each is also run on a small package made to
break it: a check that cannot fail would hold nothing.
"""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "cosim"

#: bottom to top; a module may import from its own layer and the layers below it
LAYERS = ("errors", "common", "runtime", "shapers", "run", "fmi", "modes", "control", "spec",
          "evaluation", "robust", "study", "lookup", "report", "api", "cli")


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package at ``root``."""
    found = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def imports(root: Path) -> dict[str, set[tuple[str, str | None]]]:
    """Module -> the (module of the package, imported name or None) pairs it imports."""
    known = modules(root)
    package = root.name
    edges: dict[str, set[tuple[str, str | None]]] = {name: set() for name in known}
    for name, path in known.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name in known:
                        edges[name].add((alias.name, None))
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
                    here = here[: len(here) - node.level + 1]
                    base = ".".join(here + ([node.module] if node.module else []))
                if base != package and not base.startswith(package + "."):
                    continue
                for alias in node.names:
                    submodule = f"{base}.{alias.name}"
                    if submodule in known:
                        edges[name].add((submodule, None))
                    elif base in known:
                        edges[name].add((base, alias.name))
    for name in edges:
        edges[name] = {(target, item) for target, item in edges[name] if target != name}
    return edges


def cycles(root: Path) -> list[list[str]]:
    """The import graph's strongly connected components of more than one module (Tarjan)."""
    graph = {name: {target for target, _ in targets} for name, targets in imports(root).items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for target in sorted(graph[node]):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def layer_of(name: str, layers: tuple[str, ...]) -> int:
    parts = name.split(".")
    if len(parts) == 1:
        return len(layers)  # the package's own __init__: the top
    if parts[1] not in layers:
        raise AssertionError(f"{name} belongs to no layer: add its subpackage to LAYERS")
    return layers.index(parts[1])


def upward_imports(root: Path, layers: tuple[str, ...]) -> list[str]:
    return sorted(f"{name} imports {target} (layer {layers[layer_of(target, layers)]!r} is above "
                  f"{layers[layer_of(name, layers)]!r})"
                  for name, targets in imports(root).items() for target, _ in targets
                  if layer_of(target, layers) > layer_of(name, layers))


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_names_used_elsewhere(root: Path) -> list[str]:
    """Private names imported from another module, and private attributes read on something
    other than ``self`` or ``cls`` where the reading module does not define that name itself."""
    known = modules(root)
    found = [f"{name} imports {item} from {target}"
             for name, targets in imports(root).items() for target, item in targets
             if item is not None and _private(item)]
    defined: dict[str, set[str]] = {}
    trees = {name: ast.parse(path.read_text(), str(path)) for name, path in known.items()}
    for name, tree in trees.items():
        names = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names.add(node.name)
            elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
                names.add(node.attr)
            elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                names.add(node.id)
            elif isinstance(node, ast.arg):
                names.add(node.arg)
        defined[name] = names
    everywhere = set().union(*defined.values())
    for name, tree in trees.items():
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and _private(node.attr)
                    and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))
                    and node.attr not in defined[name] and node.attr in everywhere):
                found.append(f"{name}:{node.lineno} reads {node.attr}, private to another module")
    return sorted(found)


def test_the_layers_are_the_subpackages():
    present = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    present |= {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    assert present == set(LAYERS)


def test_no_import_cycle():
    assert cycles(PACKAGE) == []


def test_no_import_from_a_higher_layer():
    assert upward_imports(PACKAGE, LAYERS) == []


def test_no_private_name_is_used_outside_its_module():
    assert private_names_used_elsewhere(PACKAGE) == []


def test_nothing_points_at_an_issue_tracker():
    """The code, its tests, benchmarks and docs explain themselves, not by a tracker's numbers."""
    root = PACKAGE.parent
    paths = [*PACKAGE.rglob("*.py"), *(root / "tests").glob("*.py"), *(root / "bench").iterdir(),
             *(root / "docs").rglob("*.md"), root / "README.md"]
    cited = [f"{path.relative_to(root)}: {m.group(0)!r}" for path in paths if path.is_file()
             for m in re.finditer(r"\bissues? #?\d+", path.read_text(encoding="utf-8"), re.I)]
    assert cited == []


@pytest.mark.parametrize("layer", [name for name in LAYERS if (PACKAGE / name).is_dir()])
def test_every_subpackage_shows_its_face(layer):
    """A one-paragraph docstring and an ``__all__`` whose every name resolves, none of them the
    name of a submodule (importing that submodule would replace the attribute)."""
    package = importlib.import_module(f"cosim.{layer}")
    assert package.__doc__ and len(package.__doc__.split()) >= 20, layer
    assert package.__all__ == sorted(package.__all__) and package.__all__, layer
    submodules = {p.stem for p in (PACKAGE / layer).glob("*.py")}
    for name in package.__all__:
        assert name not in submodules, (layer, name)
        value = getattr(package, name)
        assert not isinstance(value, type(package)), (layer, name)
    assert set(package.__all__) <= set(dir(package))


def _write(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "pkg"


def test_the_checks_find_what_they_look_for(tmp_path):
    """A package with a cycle, an upward import (inside a function, where lazy imports hide),
    a private import, a private attribute read across modules and a relative import."""
    root = _write(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/low/__init__.py": "",
        "pkg/low/a.py": "def f():\n    from pkg.high.b import g\n    return g\n",
        "pkg/low/c.py": "from pkg.low import d\n",
        "pkg/low/d.py": "from .c import x\n\ndef _hidden():\n    pass\n",
        "pkg/high/__init__.py": "",
        "pkg/high/b.py": ("from pkg.low.d import _hidden\n\ndef g(thing):\n"
                          "    return thing._hidden\n"),
    })
    layers = ("low", "high")
    assert cycles(root) == [["pkg.low.c", "pkg.low.d"]]
    assert upward_imports(root, layers) == [
        "pkg.low.a imports pkg.high.b (layer 'high' is above 'low')"]
    assert private_names_used_elsewhere(root) == [
        "pkg.high.b imports _hidden from pkg.low.d",
        "pkg.high.b:4 reads _hidden, private to another module"]
    with pytest.raises(AssertionError, match="belongs to no layer"):
        upward_imports(root, ("low",))
