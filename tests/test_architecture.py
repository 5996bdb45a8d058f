"""The import graph of app/ keeps its shape: no circles, nothing imports upward, small modules.

Every module under ``app/`` is parsed with :mod:`ast` (nothing is imported or
run) and every import it names — at module level, inside functions, under
``TYPE_CHECKING`` — is an arrow of the graph. Checked:

- no circle between modules;
- no circle between the rooms of any one package (its subpackages and
  modules, the package's own ``__init__`` aside), at every level: between
  ``app.core`` and ``app.data`` as between ``app.core.fit`` and
  ``app.core.model``;
- no arrow against the declared floors (:data:`LAYERS`): a room imports only
  rooms on lower floors (rooms on one floor are strangers to each other);
- no module over :data:`MAX_LINES` lines, but for the ones in
  :data:`TOO_LONG` (each entry a ceiling that only comes down).

docs/architecture.md says what the floors mean and where new code goes.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
APP = REPO / "app"

#: Floors, from the ground up, of the rooms of each package. A room may import
#: rooms on lower floors of its package only (and anything inside itself). A
#: package not listed here has no declared floors (its circles are still checked).
LAYERS: dict[str, list[set[str]]] = {
    "app": [
        {"core", "io", "parallel", "lazy"},
        {"data", "robots"},
        {"store", "export"},
        {"live"},
        {"execute"},
        {"tasks"},
        {"improve", "policy"},
        {"jobs"},
        {"ui"},
        {"cli"},
    ],
    "app.core": [
        {"fit"},
        {"model"},
        {"rank", "baselines"},
        {"estimator"},
        {"lsdp"},
        {"evaluate"},
    ],
    "app.ui": [
        {"common", "auth"},
        # the tabs: no panel imports another
        {"recordings", "live", "train", "compare", "ranking", "export", "execute", "generalise", "improve"},
        {"server"},
    ],
}

MAX_LINES = 600

#: Modules still over MAX_LINES, with the most lines each may have. Split one
#: and delete its entry (an entry no longer needed fails, so the list shrinks).
TOO_LONG: dict[str, int] = {}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(APP.rglob("*.py"))}


def _is_package(name: str, modules: dict[str, Path]) -> bool:
    return modules[name].name == "__init__.py"


def _statements(tree: ast.Module) -> list[ast.stmt]:
    """Every statement of a module, nested ones included (imports are statements; expressions are skipped)."""
    out: list[ast.stmt] = []
    todo: list[ast.stmt] = list(tree.body)
    while todo:
        node = todo.pop()
        out.append(node)
        for name in ("body", "orelse", "finalbody", "handlers", "cases"):
            todo.extend(getattr(node, name, ()) or ())
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The modules of app/ that module ``name`` imports (``from p import m`` counts m when it is a module)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = name if _is_package(name, modules) else name.rpartition(".")[0]
    out: set[str] = set()
    for node in _statements(tree):
        if isinstance(node, ast.Import):
            targets = [(a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [(mod, a.name) for a in node.names]
        else:
            continue
        for mod, attr in targets:
            if attr is not None and f"{mod}.{attr}" in modules:
                out.add(f"{mod}.{attr}")
            elif mod in modules:
                out.add(mod)
            elif mod.split(".")[0] == "app":
                while mod and mod not in modules:  # import of a name that does not exist: the nearest module
                    mod = mod.rpartition(".")[0]
                if mod:
                    out.add(mod)
    out.discard(name)
    return out


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _cycles(nodes: set[str], edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for root in sorted(nodes):
        if root in index:
            continue
        work = [(root, iter(sorted(edges.get(root, set()) & nodes)))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(edges.get(w, set()) & nodes))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        found.append(sorted(comp))
    return found


def _explain(comp: list[str], edges: dict[str, set[str]]) -> str:
    members = set(comp)
    return "; ".join(f"{a} -> {b}" for a in comp for b in sorted(edges.get(a, set()) & members))


def _room_edges(graph: dict[str, set[str]], package: str) -> dict[str, dict[str, set[str]]]:
    """Arrows between the rooms (direct children) of ``package``: room → room → the module arrows."""
    prefix = package + "."
    rooms: dict[str, dict[str, set[str]]] = defaultdict(lambda: defaultdict(set))
    for src, targets in graph.items():
        if not src.startswith(prefix):
            continue
        a = src[len(prefix):].split(".")[0]
        for dst in targets:
            if not dst.startswith(prefix):
                continue
            b = dst[len(prefix):].split(".")[0]
            if a != b:
                rooms[a][b].add(f"{src} -> {dst}")
    return rooms


def _packages(graph: dict[str, set[str]]) -> list[str]:
    modules = _modules()
    return sorted(n for n in graph if _is_package(n, modules))


def test_the_graph_is_read() -> None:
    modules = _modules()
    assert "app.core" in modules and "app.ui.server" in modules and "app.cli" in modules
    imports = _imports("app.core.lsdp", modules["app.core.lsdp"], modules)
    assert "app.core.model.primitive" in imports and "app.core.fit.basis" in imports


def test_cycle_finder_finds_a_circle_and_nothing_else() -> None:
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles({"a", "b", "c", "d"}, edges) == [["a", "b", "c"]]
    assert _cycles({"a", "b", "d"}, edges) == []


def test_no_circle_between_modules(graph: dict[str, set[str]]) -> None:
    found = _cycles(set(graph), graph)
    assert not found, "import circles: " + " | ".join(_explain(c, graph) for c in found)


def test_no_circle_between_the_rooms_of_a_package(graph: dict[str, set[str]]) -> None:
    problems = []
    for package in _packages(graph):
        rooms = _room_edges(graph, package)
        room_graph = {a: set(bs) for a, bs in rooms.items()}
        nodes = set(room_graph) | {b for bs in room_graph.values() for b in bs}
        for comp in _cycles(nodes, room_graph):
            why = [next(iter(sorted(rooms[a][b]))) for a in comp for b in sorted(room_graph.get(a, set()) & set(comp))]
            problems.append(f"{package}: {', '.join(comp)} ({'; '.join(why)})")
    assert not problems, "circles between rooms: " + " | ".join(problems)


def test_nothing_imports_upward(graph: dict[str, set[str]]) -> None:
    problems = []
    for package, floors in LAYERS.items():
        floor_of = {room: k for k, rooms in enumerate(floors) for room in rooms}
        rooms = _room_edges(graph, package)
        for a, targets in rooms.items():
            for b, arrows in targets.items():
                if a not in floor_of or b not in floor_of:
                    problems.append(f"{package}.{a if a not in floor_of else b} has no floor in LAYERS "
                                    f"(give it one: {sorted(arrows)[0]})")
                elif floor_of[b] >= floor_of[a]:
                    where = "the same floor" if floor_of[b] == floor_of[a] else "a higher floor"
                    problems.append(f"{package}.{a} imports {package}.{b} on {where}: {sorted(arrows)[0]}")
    assert not problems, "imports against the floors:\n" + "\n".join(sorted(set(problems)))


def test_every_room_has_a_floor() -> None:
    modules = _modules()
    problems = []
    for package, floors in LAYERS.items():
        declared = set().union(*floors)
        present = {n[len(package) + 1:].split(".")[0] for n in modules if n.startswith(package + ".")}
        problems += [f"{package}.{room}" for room in sorted(present - declared)]
    assert not problems, f"rooms without a floor in LAYERS: {problems}"


def test_modules_are_small() -> None:
    over = []
    for path in sorted(APP.rglob("*.py")):
        rel = path.relative_to(REPO).as_posix()
        n = len(path.read_text(encoding="utf-8").splitlines())
        ceiling = TOO_LONG.get(rel, MAX_LINES)
        if n > ceiling:
            over.append(f"{rel}: {n} lines (at most {ceiling})")
    assert not over, "modules too long (split them along their seams): " + "; ".join(over)


def test_the_allow_list_only_shrinks() -> None:
    stale = []
    for rel, ceiling in TOO_LONG.items():
        path = REPO / rel
        n = len(path.read_text(encoding="utf-8").splitlines()) if path.exists() else 0
        if n <= MAX_LINES:
            stale.append(f"{rel} ({n} lines now): delete its TOO_LONG entry")
    assert not stale, "; ".join(stale)
