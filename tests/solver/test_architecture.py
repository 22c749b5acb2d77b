"""The solver's modules depend on each other one way: no import circle."""

from __future__ import annotations

import ast
from pathlib import Path

SOLVER = Path(__file__).resolve().parents[2] / "solver"


def _module(path: Path) -> str:
    parts = path.relative_to(SOLVER.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, name: str) -> set[str]:
    """Every solver module ``path`` imports, at any depth of its code (lazy imports too)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module or ""
            candidates = [target, *(f"{target}.{a.name}" for a in node.names)]
        elif isinstance(node, ast.Import):
            candidates = [a.name for a in node.names]
        else:
            continue
        out.update(c for c in candidates if c.split(".")[0] == "solver")
    return out


def test_no_import_circle_in_solver() -> None:
    modules = {_module(p): p for p in SOLVER.rglob("*.py")}
    graph = {
        name: {m for m in _imports(p, name) if m in modules and m != name}
        for name, p in modules.items()
    }
    # the package __init__ files re-export; the circle rule is about the modules themselves
    graph = {k: {m for m in v if not modules[m].name == "__init__.py"} for k, v in graph.items()}
    assert "solver.pipeline" not in graph["solver.applications.redundancy"]
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in graph[node]:
            if state.get(nxt) == 1:
                raise AssertionError("import circle: " + " -> ".join([*path, node, nxt]))
            if nxt not in state:
                visit(nxt, [*path, node])
        state[node] = 2

    for name in graph:
        if name not in state:
            visit(name, [])
    assert len(graph) >= 20


def test_every_document_the_code_names_exists() -> None:
    """A ``*.md`` named in the code (``docs/design.md section 6``) is in the repository."""
    import re

    root = SOLVER.parent
    named: dict[str, set[str]] = {}
    for folder in ("solver", "service", "tests", "migrations", "web", "bench"):
        for path in (root / folder).rglob("*"):
            if path.suffix in (".py", ".js", ".html") and path.is_file():
                for name in re.findall(r"[A-Za-z0-9_./-]+\.md\b", path.read_text()):
                    named.setdefault(name, set()).add(str(path.relative_to(root)))
    assert "docs/design.md" in named
    missing = {name: where for name, where in named.items() if not (root / name).is_file()}
    assert missing == {}
