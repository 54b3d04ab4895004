"""The import graph of ``service`` and ``offline`` has no cycle, and ``service`` never imports
``offline`` (the serving install does not need it).

The graph is read from the source with :mod:`ast`, not by importing anything, so an import
inside a function (a lazy one) counts as much as one at the top of the module: a cycle that
only a function-level import closes is still a cycle, only hidden until that function runs.

The rule, kept simple on purpose:

- a node per module: every ``.py`` file under ``service/`` and ``offline/``; a package is
  its ``__init__.py``, named after the package (``service.api``);
- an edge from module A to every project module named by an import statement anywhere in A
  (module level, in functions, under ``if TYPE_CHECKING:``, in ``try``/``except``):
  ``import X`` and ``import X as Y`` give the edge A → X; ``from X import Y`` gives A → X.Y
  when ``X.Y`` is a module of the project, else A → X (Y is then a name defined in X);
  relative imports are resolved against A's package first;
- nothing else is an edge: the parent packages an import loads implicitly (``import a.b``
  runs ``a/__init__.py``) are not, nor are ``importlib.import_module`` strings;
- a cycle is a strongly connected component of more than one module, or a module importing
  itself.
"""

from __future__ import annotations

import ast
from collections import deque
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("service", "offline")


def project_modules(root: Path, packages: tuple[str, ...]) -> dict[str, tuple[Path, bool]]:
    """Module name → (its file, whether it is a package's ``__init__``)."""
    modules: dict[str, tuple[Path, bool]] = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            if is_package:
                parts = parts[:-1]
            modules[".".join(parts)] = (path, is_package)
    return modules


def imported_names(name: str, path: Path, is_package: bool, known: set[str]) -> set[str]:
    """Every module name ``name``'s imports point at by the rule above (project or not)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = name if is_package else name.rpartition(".")[0]
    targets: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for alias in node.names:
                submodule = f"{source}.{alias.name}"
                targets.add(submodule if submodule in known else source)
    return targets


def import_graph(
    root: Path = REPO_ROOT, packages: tuple[str, ...] = PACKAGES
) -> dict[str, set[str]]:
    """Module → the project modules it imports (the edges of the rule above)."""
    modules = project_modules(root, packages)
    known = set(modules)
    return {
        name: imported_names(name, path, is_package, known) & known
        for name, (path, is_package) in modules.items()
    }


def cyclic_components(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module or a self-loop (Tarjan's
    algorithm, iterative), each sorted, in sorted order."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1 or node in graph[node]:
                    found.append(sorted(component))
    return sorted(found)


def a_cycle(graph: dict[str, set[str]], component: list[str]) -> list[str]:
    """One shortest cycle through the component's first module, as a path back to it."""
    start = component[0]
    members = set(component)
    previous: dict[str, str] = {}
    queue = deque([start])
    while queue:
        node = queue.popleft()
        for child in sorted(graph[node] & members):
            if child == start:
                path = [node]
                while path[-1] != start:
                    path.append(previous[path[-1]])
                return [start, *reversed(path[:-1]), start]  # [start, start]: a self-loop
            if child not in previous:
                previous[child] = node
                queue.append(child)
    raise AssertionError(f"{component} is not cyclic")


def describe(graph: dict[str, set[str]], components: list[list[str]]) -> str:
    return "\n".join(
        f"import cycle among {', '.join(c)}: {' -> '.join(a_cycle(graph, c))}" for c in components
    )


def test_the_project_has_no_import_cycle() -> None:
    graph = import_graph()
    cycles = cyclic_components(graph)
    assert not cycles, describe(graph, cycles)


def test_service_never_imports_offline() -> None:
    modules = project_modules(REPO_ROOT, PACKAGES)
    known = set(modules)
    offenders = {
        name: sorted(t for t in imported_names(name, path, is_package, known)
                     if t == "offline" or t.startswith("offline."))
        for name, (path, is_package) in modules.items()
        if name == "service" or name.startswith("service.")
    }  # fmt: skip
    offenders = {name: targets for name, targets in offenders.items() if targets}
    assert not offenders, f"service modules importing offline: {offenders}"


def test_the_graph_sees_lazy_imports_and_submodules() -> None:
    graph = import_graph()
    assert len(graph) > 50
    assert "service.api.routers.grasp" in graph["service.api.app"]  # from pkg import submodule
    assert "offline.plot" in graph["offline.cli"]  # imported inside a function
    assert "service.store.db" in graph["offline.cli"]  # `from service.store import db`


def _tree(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_the_rule_finds_hidden_and_relative_cycles(tmp_path: Path) -> None:
    _tree(
        tmp_path,
        {
            "pkg/__init__.py": "",
            "pkg/a.py": "from pkg.b import thing\n",
            "pkg/b.py": "def f():\n    from . import a\n",  # lazy and relative: still a cycle
            "pkg/c.py": "import pkg.c\n",  # a self-loop
            "pkg/d.py": "from pkg import e\n",  # pkg.e is a module: the edge is d -> pkg.e
            "pkg/e.py": "from pkg import name\n",  # a name: e -> pkg, no cycle with d
            "pkg/sub/__init__.py": "from .f import g\n",  # a package and its submodule
            "pkg/sub/f.py": "import pkg.sub\n",
        },
    )
    graph = import_graph(tmp_path, ("pkg",))
    assert graph["pkg.d"] == {"pkg.e"} and graph["pkg.e"] == {"pkg"}
    cycles = cyclic_components(graph)
    assert cycles == [["pkg.a", "pkg.b"], ["pkg.c"], ["pkg.sub", "pkg.sub.f"]]
    message = describe(graph, cycles)
    assert "pkg.a -> pkg.b -> pkg.a" in message
    assert "pkg.c -> pkg.c" in message
    assert "pkg.sub -> pkg.sub.f -> pkg.sub" in message
