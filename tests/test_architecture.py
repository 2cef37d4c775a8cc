"""The code's shape, read from its source with `ast` (nothing is imported, no third-party
tool): no import circle among the modules of controller/ or of server/; server's rooms
import only their own and lower ones (the layers of docs/architecture.md, "Folders");
controller/ imports nothing of server/; no product module over 600 lines; no module named
test_* outside tests/; an import inside a function says why (`# lazy: ...`); everything
imports `tribo.…`, never a bare `controller`, `server` or `migrations`.

Each failure names the files. An import inside a function counts as an import here: a
lazy import that dodges a circle is still a circle.
"""

from __future__ import annotations

import ast
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"controller": "tribo.controller", "server": "tribo.server",
           "migrations": "tribo.migrations"}
"""The repository's folders and their import names (setup.py maps them under `tribo`)."""
PRODUCT = ("controller", "server", "migrations", "tribo")
"""The folders of product code (setup.py too): the size and lazy-import rules are theirs."""
SKIPPED_DIRS = {"node_modules", "__pycache__", "build", "dist", "data", "runs",
                "test-output"}
"""Folders that hold no source of ours (besides hidden ones and *.egg-info)."""

LAYERS: tuple[tuple[str, ...], ...] = (
    ("values", "auth", "bridge"),
    ("storage", "control"),
    ("results",),
    ("headless", "console"),
    ("report", "live", "view"),
    ("api",),
    ("cli",),
)
"""server's rooms, lowest first. A module imports its own room and the rooms of lower
layers; never a higher layer, nor another room of its own layer (those stay independent).
docs/architecture.md ("Folders and layers") says what each room is."""
MAX_LINES = 600

LAZY = re.compile(r"#\s*lazy:\s*\S")


@dataclass(frozen=True)
class Import:
    module: str
    """The module imported (of ours: the deepest one the statement names)."""
    line: int
    in_function: bool


@dataclass(frozen=True)
class Source:
    path: Path
    module: str | None
    """Its import name (None: not under a folder of FOLDERS)."""

    @property
    def rel(self) -> str:
        return self.path.relative_to(ROOT).as_posix()


def _skipped(part: str) -> bool:
    return part.startswith(".") or part in SKIPPED_DIRS or part.endswith(".egg-info")


@cache
def sources() -> tuple[Source, ...]:
    """Every Python file of the repository (tests, benchmarks, setup.py included)."""
    found = []
    for folder, dirs, files in os.walk(ROOT):
        dirs[:] = sorted(d for d in dirs if not _skipped(d))
        for name in sorted(files):
            if name.endswith(".py"):
                path = Path(folder) / name
                found.append(Source(path, _module_name(path.relative_to(ROOT))))
    return tuple(found)


def _module_name(rel: Path) -> str | None:
    package = FOLDERS.get(rel.parts[0]) if len(rel.parts) > 1 else None
    if package is None:
        return None
    parts = [package, *rel.parts[1:-1]]
    if rel.stem != "__init__":
        parts.append(rel.stem)
    return ".".join(parts)


@cache
def tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


@cache
def modules() -> dict[str, Source]:
    return {s.module: s for s in sources() if s.module is not None}


def _function_nodes(module: ast.Module) -> set[int]:
    """The ids of the import statements inside a function (or a lambda)."""
    inside = set()
    for node in ast.walk(module):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            inside.update(id(n) for n in ast.walk(node)
                          if isinstance(n, ast.Import | ast.ImportFrom))
    return inside


def _ours(name: str) -> str | None:
    """The deepest module of ours that `name` is or lies in."""
    known = modules()
    while name:
        if name in known:
            return name
        name = name.rpartition(".")[0]
    return None


def imports(source: Source) -> list[Import]:
    """The imports of modules of ours in `source`, each statement's named modules."""
    module = tree(source.path)
    inside = _function_nodes(module)
    found = []
    for node in ast.walk(module):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names = [f"{node.module}.{alias.name}" for alias in node.names]
        else:
            continue
        for name in names:
            target = _ours(name)
            if target is not None:
                found.append(Import(target, node.lineno, id(node) in inside))
    return found


def _room(module: str) -> str | None:
    """The room of a module of server/ (its first folder), None for the package itself."""
    parts = module.split(".")
    return parts[2] if parts[:2] == ["tribo", "server"] and len(parts) > 2 else None


def _rank(room: str) -> int | None:
    return next((i for i, layer in enumerate(LAYERS) if room in layer), None)


def _layer_breach(room: str, other: str | None) -> str | None:
    """Why room `room` may not import room `other` (None: it may)."""
    if other is None or other == room or _rank(other) is None:
        return None
    if _rank(other) > _rank(room):
        return f"{other}: a higher layer"
    if _rank(other) == _rank(room):
        return f"{other}: another room of its layer"
    return None


# --- import circles ---------------------------------------------------------------------

def _graph(package: str) -> dict[str, set[str]]:
    graph = {name: set() for name in modules() if name.startswith(package + ".")
             or name == package}
    for name in graph:
        graph[name] = {i.module for i in imports(modules()[name])
                       if i.module in graph and i.module != name}
    return graph


def _circles(graph: dict[str, set[str]]) -> Iterator[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, successors = work[-1]
            for succ in successors:
                if succ not in index:
                    index[succ] = low[succ] = len(index)
                    stack.append(succ)
                    on_stack.add(succ)
                    work.append((succ, iter(sorted(graph[succ]))))
                    break
                if succ in on_stack:
                    low[node] = min(low[node], index[succ])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        yield sorted(component)


def _one_cycle(graph: dict[str, set[str]], members: list[str]) -> list[str]:
    """A shortest circle through the first member, within the component: for the message."""
    inside = set(members)
    start = members[0]
    paths = {start: [start]}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for succ in sorted(graph[node] & inside):
                if succ == start:
                    return paths[node] + [start]
                if succ not in paths:
                    paths[succ] = paths[node] + [succ]
                    following.append(succ)
        frontier = following
    return members


def test_no_import_circle_among_the_modules_of_controller_or_server():
    found = []
    for package in ("tribo.controller", "tribo.server"):
        graph = _graph(package)
        for members in _circles(graph):
            files = [modules()[m].rel for m in members]
            cycle = " -> ".join(modules()[m].rel for m in _one_cycle(graph, members))
            found.append(f"{', '.join(files)} import each other (e.g. {cycle})")
    assert not found, "import circles:\n" + "\n".join(found)


# --- layers -----------------------------------------------------------------------------

def test_every_server_module_is_in_a_room_of_the_layers():
    loose = [s.rel for s in sources() if s.module and s.module.startswith("tribo.server.")
             and (_room(s.module) is None or _rank(_room(s.module)) is None)]
    stray = sorted({r for layer in LAYERS for r in layer} - {
        _room(s.module) for s in sources() if s.module and _room(s.module)})
    assert not loose, ("server modules outside the rooms of LAYERS (put them in a room, or "
                       f"add the room to LAYERS and docs/architecture.md): {loose}")
    assert not stray, f"rooms in LAYERS that server/ does not have: {stray}"


def test_the_layers_are_those_docs_architecture_md_states():
    """The table of "Folders and layers", top layer first: its rooms, layer by layer."""
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    section = text.split("## Folders and layers", 1)[1].split("\n## ", 1)[0]
    rows = [line.split("|")[2] for line in section.splitlines()
            if re.match(r"\| \d", line)]
    stated = [sorted(re.findall(r"`(\w+)/`", row)) for row in reversed(rows)]
    assert stated == [sorted(layer) for layer in LAYERS], (
        f"docs/architecture.md states the layers {stated}, this test {LAYERS}")


def test_server_rooms_import_only_their_own_and_lower_rooms():
    wrong = []
    for source in sources():
        room = _room(source.module or "")
        if room is None or _rank(room) is None:
            continue
        for imp in imports(source):
            breach = _layer_breach(room, _room(imp.module))
            if breach:
                wrong.append(f"{source.rel}:{imp.line} ({room}) imports {imp.module} "
                             f"({breach})")
    assert not wrong, "imports against the layers:\n" + "\n".join(wrong)


def test_controller_imports_nothing_of_server():
    wrong = [f"{s.rel}:{i.line} imports {i.module}" for s in sources()
             if s.module and s.module.startswith("tribo.controller") for i in imports(s)
             if i.module.startswith("tribo.server")]
    assert not wrong, "the control system reaches into the server:\n" + "\n".join(wrong)


# --- files ------------------------------------------------------------------------------

def _product() -> list[Source]:
    return [s for s in sources() if s.rel.split("/")[0] in PRODUCT or s.rel == "setup.py"]


def test_no_product_module_is_over_600_lines():
    long = [f"{s.rel}: {n} lines" for s in _product()
            if (n := len(s.path.read_text(encoding="utf-8").splitlines())) > MAX_LINES]
    assert not long, f"product modules over {MAX_LINES} lines (split them):\n" + "\n".join(long)


def test_no_module_outside_tests_is_named_like_a_test():
    named = [s.rel for s in sources()
             if s.path.name.startswith("test_") and s.rel.split("/")[0] != "tests"]
    assert not named, f"modules named test_* outside tests/ (pytest's name): {named}"


def _lazy_lines(lines: list[str], node: ast.stmt, body: list[ast.stmt]) -> bool:
    """Whether import `node` says why: `# lazy: ...` on one of its lines, on the line above
    it, or above the block of imports it ends (only blank lines between them)."""
    position = body.index(node)
    while True:
        first, last = node.lineno, node.end_lineno or node.lineno
        if any(LAZY.search(lines[n - 1]) for n in range(first - 1 if first > 1 else 1,
                                                          last + 1)):
            return True
        if position == 0 or not isinstance(body[position - 1], ast.Import | ast.ImportFrom):
            return False
        above = body[position - 1]
        if any(lines[n - 1].strip() for n in range((above.end_lineno or above.lineno) + 1,
                                                   first)):
            return False  # something but blank lines between: another block
        position -= 1
        node = above


def test_every_import_inside_a_function_says_why():
    silent = []
    for source in _product():
        lines = source.path.read_text(encoding="utf-8").splitlines()
        module = tree(source.path)
        inside = _function_nodes(module)
        for node in ast.walk(module):
            for field in ("body", "orelse", "finalbody"):
                body = getattr(node, field, None)
                if not isinstance(body, list):
                    continue
                for stmt in body:
                    if (isinstance(stmt, ast.Import | ast.ImportFrom) and id(stmt) in inside
                            and not _lazy_lines(lines, stmt, body)):
                        silent.append(f"{source.rel}:{stmt.lineno}: "
                                      f"{lines[stmt.lineno - 1].strip()}")
    assert not silent, ("imports inside a function without `# lazy: <why>` on their line or "
                        "the line above (allowed for start-up time only, never to dodge an "
                        "import circle):\n" + "\n".join(silent))


def test_everything_imports_tribo():
    bare = []
    for source in sources():
        for node in ast.walk(tree(source.path)):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names = [node.module]
            else:
                continue
            bare += [f"{source.rel}:{node.lineno}: {name}" for name in names
                     if name.split(".")[0] in FOLDERS]
    assert not bare, ("bare imports of the repository's folders (import tribo.controller, "
                      "tribo.server, tribo.migrations):\n" + "\n".join(bare))


# --- the checks themselves --------------------------------------------------------------

def test_the_checks_find_what_they_look_for():
    """Each rule above judges real files; here the judges, on made-up cases."""
    assert _layer_breach("api", "storage") is None and _layer_breach("cli", "cli") is None
    assert _layer_breach("storage", "api") == "api: a higher layer"
    assert _layer_breach("report", "live") == "live: another room of its layer"
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert list(_circles(graph)) == [["a", "b", "c"]]
    assert _one_cycle(graph, ["a", "b", "c"]) == ["a", "b", "c", "a"]
    lines = ["def f():", "    # lazy: numpy only when asked", "    import numpy", "",
             "    import scipy", "    x = 1", "    import json"]
    body = ast.parse("\n".join(lines)).body[0].body
    assert [_lazy_lines(lines, stmt, body) for stmt in body
            if isinstance(stmt, ast.Import)] == [True, True, False]
