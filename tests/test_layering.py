"""The house's order, read from the code: which package may import which, no cycles, nothing of ``learn`` in
``replay``.

Each package of ``replay`` states what it may import in the last lines of its ``__init__`` docstring
(``May import: replay (its shared modules), replay.sheets.``); the root's names its shared modules, which
every package may import and which import only each other, and its commands, which may import anything of
``replay``. Every import counts, a function's and a type checker's too: an import inside a function is still a
dependency, and a cycle through type hints is still a knot a reader has to untie.
"""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROJECT = ("replay", "learn", "mjcf")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for package in PROJECT for p in sorted((ROOT / package).rglob("*.py"))}


def imports_of(name: str) -> set[str]:
    """The project's modules (or packages) that module ``name`` imports, anywhere in it."""
    tree = ast.parse(MODULES[name].read_text())
    package = name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            for alias in node.names:  # `from package import module` depends on the module
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base)
    return {m for m in found if m.split(".")[0] in PROJECT and m != name}


GRAPH = {name: imports_of(name) for name in MODULES}


def declared(docstring: str, label: str) -> list[str]:
    """The names after ``label:`` in a docstring, up to the full stop, comma separated."""
    match = re.search(rf"^{label}:(.*?)\.\s*$", docstring, re.M | re.S)
    assert match, f"no '{label}:' line"
    return [n.split("(")[0].strip() for n in match.group(1).replace("\n", " ").split(",") if n.strip()]


ROOT_DOC = importlib.import_module("replay").__doc__
SHARED = set(declared(ROOT_DOC, "Shared modules"))
COMMANDS = set(declared(ROOT_DOC, "Commands"))
PACKAGES = sorted(
    n for n, p in MODULES.items() if n.count(".") == 1 and n.startswith("replay.") and p.name == "__init__.py"
)
ALLOWED = {package: set(declared(importlib.import_module(package).__doc__, "May import")) for package in PACKAGES}


def group(name: str) -> str:
    """The package a module belongs to, ``replay`` for a shared module, ``commands`` for a command."""
    if name in SHARED or name == "replay":
        return "replay"
    if name in COMMANDS:
        return "commands"
    return ".".join(name.split(".")[:2])


def test_every_module_of_the_root_is_shared_or_a_command():
    root_modules = {n for n in MODULES if n.count(".") == 1 and n not in PACKAGES and n.startswith("replay.")}
    assert root_modules == SHARED | COMMANDS, root_modules ^ (SHARED | COMMANDS)


def test_every_package_names_what_it_may_import_and_those_exist():
    for package, allowed in ALLOWED.items():
        assert allowed <= set(PACKAGES) | {"replay"}, f"{package}: unknown {allowed - set(PACKAGES) - {'replay'}}"


@pytest.mark.parametrize("name", sorted(n for n in MODULES if n.startswith("replay")))
def test_replay_imports_only_in_the_declared_order(name):
    mine = group(name)
    for target in GRAPH[name]:
        assert not target.startswith("learn"), f"{name} imports {target}: replay is below learn"
        theirs = group(target)
        if mine == "commands":  # a command may use anything of replay
            continue
        if mine == "replay":
            assert theirs == "replay", f"{name} is a shared module: it imports {target}, which is not one"
        elif theirs not in (mine, "replay"):
            assert theirs in ALLOWED[mine], f"{name} ({mine}) imports {target} ({theirs}): not declared"


def test_the_declared_order_has_no_cycle():
    """Each package lies strictly above what it may import: the declarations themselves are a ladder."""
    order = []
    remaining = {p: set(a) - {"replay"} for p, a in ALLOWED.items()}
    while remaining:
        ready = sorted(p for p, needs in remaining.items() if needs <= set(order))
        assert ready, f"the declarations form a cycle among {sorted(remaining)}"
        order += ready
        for p in ready:
            del remaining[p]


def test_no_module_imports_itself_round_about():
    """No cycle among the project's modules (depth-first search for a back edge)."""
    state: dict[str, int] = {}  # 1 on the path, 2 done
    path: list[str] = []

    def visit(name):
        state[name] = 1
        path.append(name)
        for target in sorted(GRAPH.get(name, ())):
            if state.get(target) == 1:
                cycle = path[path.index(target) :] + [target]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if target in GRAPH and target not in state:
                visit(target)
        path.pop()
        state[name] = 2

    for name in sorted(GRAPH):
        if name not in state:
            visit(name)


def floors() -> int:
    """The longest chain of imports among the project's modules: how many floors the house has."""
    depth: dict[str, int] = {}

    def height(name):
        if name not in depth:
            depth[name] = 0
            depth[name] = 1 + max((height(t) for t in GRAPH.get(name, ()) if t in GRAPH), default=0)
        return depth[name]

    return max(height(n) for n in GRAPH)


def test_the_check_finds_a_planted_fault(monkeypatch):
    """The test can fail: an import of the fit package from the road package is against the order."""
    monkeypatch.setitem(GRAPH, "replay.road.drive", GRAPH["replay.road.drive"] | {"replay.fit.drive_iteration"})
    with pytest.raises(AssertionError, match="replay.road.drive .replay.road. imports replay.fit.drive_iteration"):
        test_replay_imports_only_in_the_declared_order("replay.road.drive")
    monkeypatch.setitem(GRAPH, "replay.road.inputs", GRAPH["replay.road.inputs"] | {"replay.road.drive"})
    monkeypatch.setitem(GRAPH, "replay.road.drive", {"replay.road.inputs"})
    with pytest.raises(pytest.fail.Exception, match="import cycle"):
        test_no_module_imports_itself_round_about()


if __name__ == "__main__":
    print(f"{len(GRAPH)} modules, {sum(map(len, GRAPH.values()))} imports, {floors()} floors")
