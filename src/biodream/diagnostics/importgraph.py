"""The import graph of the biodream package, read from the source (nothing is imported).

``python -m biodream.diagnostics.importgraph`` prints each module with the biodream modules it
imports (at the top or inside a function), then any import cycle and any import against the
layers (:data:`LAYERS`); ``tests/project/test_layout.py`` asserts there is neither.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, known: set[str]) -> set[str]:
    """The biodream modules ``path`` imports anywhere in its body (``TYPE_CHECKING``
    blocks excluded: they never run)."""
    me = module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    tree = ast.parse(path.read_text(), str(path))
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for b in node.body for n in ast.walk(b))
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for n in names:
            while n and n not in known:
                n = n.rpartition(".")[0]
            if n and n != me:
                found.add(n)
    return found


def graph() -> dict[str, set[str]]:
    """Module → the biodream modules it imports."""
    files = sorted(PACKAGE.rglob("*.py"))
    known = {module_name(p) for p in files}
    return {module_name(p): imports_of(p, known) for p in files}


LEAVES = ("biodream", "biodream.run.safe_io", "biodream.run.provenance")
"""Modules every layer may import: the package root (its top imports only the standard
library), the file primitives and provenance (standard library only)."""

LAYERS = (
    "worlds",
    "core",
    "variants",
    "run",
    "interop",
    "diagnostics",
    "experiments",
    "api",
    "cli",
    "__main__",
)
"""The layers, lowest first: a module imports only from its own layer, from lower ones and
from :data:`LEAVES`."""


def layer_of(module: str) -> int:
    """The index in :data:`LAYERS` of a module (``biodream.core.phases`` → 1)."""
    return LAYERS.index(module.split(".")[1])


def layer_violations(g: dict[str, set[str]]) -> list[str]:
    """Every import from a higher layer, as ``importer -> imported``, sorted."""
    out = []
    for m, deps in g.items():
        if m in LEAVES:
            continue
        for d in deps:
            if d not in LEAVES and layer_of(d) > layer_of(m):
                out.append(f"{m} -> {d}")
    return sorted(out)


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected group of more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(g.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return sorted(out)


def main() -> int:
    g = graph()
    for m in sorted(g):
        print(f"{m}: {', '.join(sorted(g[m])) or '-'}")
    found = cycles(g)
    for c in found:
        print("cycle: " + " <-> ".join(c))
    against = layer_violations(g)
    for v in against:
        print("against the layers: " + v)
    print(
        f"{len(g)} modules, {sum(map(len, g.values()))} imports, {len(found)} cycle(s), "
        f"{len(against)} import(s) against the layers"
    )
    return 1 if found or against else 0


if __name__ == "__main__":
    sys.exit(main())
