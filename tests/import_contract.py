"""The import contract of the layers (docs/architecture.md), checked on the source with
``ast``: every ``import`` statement counts, at module level or inside a function, under
``if TYPE_CHECKING:`` or not, and ``importlib.import_module("...")`` with a literal name.

Layers (a module belongs to the first that matches):

* front -- ``swarm_async.cli`` (the command line) and ``swarm_async.api`` (the Python API):
  may import everything;
* view -- ``swarm_async.view``: the dashboard and the live stream; imports no ``agents``,
  no ``transport`` and no front;
* scheme -- the rest of ``swarm_async``: imports no ``agents``, no ``transport``, no view,
  no front; the one exception is ``swarm_async/__init__.py``'s lazy (PEP 562) re-export of
  ``swarm_async.api``, allowed inside a function or under ``if TYPE_CHECKING:`` only;
* agents -- ``agents``: imports no view and no front;
* transport -- ``transport``: imports no ``agents``, no results-file model
  (``swarm_async.summary``, ``swarm_async.telemetry``, ``swarm_async.report``), no view and
  no front.

And no import cycle among the modules of the three packages (each edge: a module naming
another in an import; a package's ``__init__`` is its own module).

``python -m tests.import_contract [--root DIR]`` prints every violation and every cycle
and exits 1 if there is any (0 and ``import contract holds`` otherwise).
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

PACKAGES = ("swarm_async", "agents", "transport")
FRONT = ("swarm_async.cli", "swarm_async.api")
VIEW = ("swarm_async.view",)
RESULTS_MODELS = ("swarm_async.summary", "swarm_async.telemetry", "swarm_async.report")
#: (importer, imported) edges allowed only inside a function or under ``if TYPE_CHECKING:``
#: (the package's lazy PEP 562 re-exports)
LAZY_ALLOWED = {("swarm_async", "swarm_async.api")}


def _under(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def layer_of(module: str) -> str:
    if _under(module, FRONT):
        return "front"
    if _under(module, VIEW):
        return "view"
    top = module.split(".")[0]
    return "scheme" if top == "swarm_async" else top


#: what each layer must not import (module prefixes)
FORBIDDEN: dict[str, tuple[str, ...]] = {
    "front": (),
    "view": ("agents", "transport", *FRONT),
    "scheme": ("agents", "transport", *VIEW, *FRONT),
    "agents": (*VIEW, *FRONT),
    "transport": ("agents", *RESULTS_MODELS, *VIEW, *FRONT),
}


@dataclass(frozen=True)
class Import:
    """One import in ``module`` (file ``path``, ``line``) of ``target`` (resolved to a
    module of the tree when it names one)."""

    module: str
    path: Path
    line: int
    target: str
    nested: bool  # inside a function or under ``if TYPE_CHECKING:`` (not run at import)


def modules_of(root: Path) -> dict[str, Path]:
    """Module name -> file, for every ``.py`` of the three packages under ``root``."""
    found: dict[str, Path] = {}
    for package in PACKAGES:
        for file in sorted((root / package).rglob("*.py")):
            parts = list(file.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join(parts)] = file
    return found


def _type_checking(test: ast.expr) -> bool:
    """``TYPE_CHECKING`` or ``typing.TYPE_CHECKING``."""
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(module: str, file: Path) -> Iterator[tuple[int, str, bool]]:
    """(line, dotted name, nested) of every name an import in ``file`` may refer to."""
    tree = ast.parse(file.read_text(encoding="utf-8"), str(file))
    package = module if file.name == "__init__.py" else module.rpartition(".")[0]

    def visit(node: ast.AST, nested: bool) -> Iterator[tuple[int, str, bool]]:
        for child in ast.iter_child_nodes(node):
            inner = nested or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)) \
                or (isinstance(child, ast.If) and _type_checking(child.test))
            if isinstance(child, ast.Import):
                for alias in child.names:
                    yield child.lineno, alias.name, nested
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")
                    base = base[: len(base) - (child.level - 1)]
                    name = ".".join(base + ([child.module] if child.module else []))
                else:
                    name = child.module or ""
                for alias in child.names:  # a name that is no module resolves to ``name``
                    yield child.lineno, f"{name}.{alias.name}", nested
            elif (isinstance(child, ast.Call) and child.args
                  and isinstance(child.args[0], ast.Constant) and isinstance(child.args[0].value, str)
                  and ((isinstance(child.func, ast.Attribute) and child.func.attr == "import_module")
                       or (isinstance(child.func, ast.Name)
                           and child.func.id in ("import_module", "__import__")))):
                yield child.lineno, child.args[0].value, nested
            yield from visit(child, inner)

    yield from visit(tree, False)


def imports_of(root: Path) -> list[Import]:
    """Every import of a module of the tree by a module of the tree (names resolved to the
    longest module they start with; ``from pkg import sub`` counts as importing ``pkg.sub``)."""
    modules = modules_of(root)
    out: list[Import] = []
    for module, file in modules.items():
        seen: set[tuple[str, bool]] = set()
        for line, name, nested in _imports(module, file):
            target = name
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if not target or target == module or (target, nested) in seen:
                continue
            seen.add((target, nested))
            out.append(Import(module, file, line, target, nested))
    return out


def violations(root: Path, imports: list[Import] | None = None) -> list[str]:
    """Each import that breaks a layer rule, as ``file:line: module (layer) imports target``."""
    problems = []
    for imp in imports if imports is not None else imports_of(root):
        layer = layer_of(imp.module)
        if (imp.module, imp.target) in LAZY_ALLOWED and imp.nested:
            continue
        if _under(imp.target, FORBIDDEN[layer]):
            problems.append(f"{imp.path.relative_to(root)}:{imp.line}: {imp.module} ({layer}) "
                            f"imports {imp.target} ({layer_of(imp.target)})")
    return problems


def _loop(graph: dict[str, set[str]], component: list[str]) -> list[str]:
    """A shortest import path from the component's first module back to it, inside the
    component (its first module repeated at the end)."""
    start, members = component[0], set(component)
    came: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & members):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(came[path[-1]])
                    return [*reversed(path), start]
                if w not in came:
                    came[w] = v
                    nxt.append(w)
        frontier = nxt
    return [*component, start]


def cycles(root: Path, imports: list[Import] | None = None) -> list[list[str]]:
    """The import cycles: one loop (``a -> b -> a``) per strongly connected set of two or
    more modules."""
    graph: dict[str, set[str]] = {m: set() for m in modules_of(root)}
    for imp in imports if imports is not None else imports_of(root):
        if (imp.module, imp.target) in LAZY_ALLOWED and imp.nested:
            continue
        graph[imp.module].add(imp.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0

    def connect(v: str) -> None:  # Tarjan, iterative enough for this size
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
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
                found.append(_loop(graph, sorted(component)))

    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, 10 * len(graph) + 100))
    try:
        for v in sorted(graph):
            if v not in index:
                connect(v)
    finally:
        sys.setrecursionlimit(old)
    return sorted(found)


def report(root: Path) -> tuple[bool, str]:
    """(holds, the text ``python -m tests.import_contract`` prints)."""
    imports = imports_of(root)
    bad = violations(root, imports)
    loops = cycles(root, imports)
    lines = [f"layer violation: {v}" for v in bad]
    lines += [f"import cycle: {' -> '.join(c)}" for c in loops]
    n = len(modules_of(root))
    lines.append(f"{n} modules, {len(bad)} layer violations, {len(loops)} import cycles"
                 + ("; import contract holds" if not bad and not loops else ""))
    return not bad and not loops, "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.import_contract", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent,
                   help="the repository root (default: this checkout)")
    args = p.parse_args(argv)
    holds, text = report(args.root)
    print(text)
    return 0 if holds else 1


if __name__ == "__main__":
    raise SystemExit(main())
