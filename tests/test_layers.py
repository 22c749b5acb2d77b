"""The layer rule: every module imports only its own layer or the layers below it.

The layers are the subpackages of ``solver`` and ``service`` (docs/design.md section 2). The
rule is read from the code's imports at any depth (lazy imports inside functions too), so a
module placed in the wrong subpackage, or an import that runs back up, fails here by name.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Layer of each subpackage (a top-level module of the package is its top layer) and the
#: layers it may import; ``solver`` never imports ``service``.
SOLVER_BELOW: dict[str, set[str]] = {
    "support": set(),
    "contract": {"support"},
    "formulation": {"support", "contract"},
    "expansion": {"support", "contract"},
    "measurement": {"support", "contract"},
    "derivation": {"support", "contract", "formulation", "expansion"},
    "method": {"support", "contract", "formulation", "expansion", "derivation"},
    "analysis": {"support", "contract", "formulation", "expansion", "derivation", "method"},
    "applications": {
        "support",
        "contract",
        "formulation",
        "expansion",
        "measurement",
        "derivation",
        "method",
    },
}
SERVICE_BELOW: dict[str, set[str]] = {
    "core": set(),
    "domain": {"core"},
    "worker": {"core", "domain"},
    "api": {"core", "domain", "worker"},
    "client": set(),
}
#: What each package's layers may import of the other package ("*": anything).
FOREIGN = {"solver": set(), "service": {"solver"}}


def _module(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Every first-party module that ``path`` imports, at any depth of its code."""
    name = _module(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module or ""
            out.add(target)
            out.update(f"{target}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {m for m in out if m.split(".")[0] in FOREIGN}


def _layer(module: str) -> tuple[str, str | None]:
    """``(package, layer)``; layer ``None`` for the package's top (its own modules)."""
    parts = module.split(".")
    below = SOLVER_BELOW if parts[0] == "solver" else SERVICE_BELOW
    if len(parts) > 1 and parts[1] in below:
        return parts[0], parts[1]
    return parts[0], None


def _existing(module: str) -> bool:
    path = ROOT.joinpath(*module.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _violations(package: str) -> list[str]:
    below = SOLVER_BELOW if package == "solver" else SERVICE_BELOW
    found = []
    for path in sorted((ROOT / package).rglob("*.py")):
        here = _module(path)
        pkg, layer = _layer(here)
        for target in sorted(_imports(path)):
            if not _existing(target):
                continue  # a name imported from a module, counted with the module itself
            tpkg, tlayer = _layer(target)
            if tpkg != pkg:
                if tpkg not in FOREIGN[pkg]:
                    found.append(f"{here} -> {target}: {pkg} never imports {tpkg}")
                elif layer == "client":
                    found.append(f"{here} -> {target}: the client imports nothing of the server")
                continue
            if layer is None or tlayer == layer:
                continue
            if tlayer is None or tlayer not in below[layer]:
                found.append(f"{here} -> {target}: layer {layer} may import {sorted(below[layer])}")
    return found


@pytest.mark.parametrize("package", ["solver", "service"])
def test_imports_run_down_the_layers(package: str) -> None:
    assert _violations(package) == []


@pytest.mark.parametrize("package", ["solver", "service"])
def test_every_module_is_in_a_layer_or_the_top(package: str) -> None:
    """Only the entry points stay at a package's top; everything else is in a layer."""
    below = SOLVER_BELOW if package == "solver" else SERVICE_BELOW
    top = {
        "solver": {"__init__", "pipeline", "catalog", "reproduce", "cli"},
        "service": {"__init__", "__main__", "cli"},
    }[package]
    loose = {p.stem for p in (ROOT / package).glob("*.py")} - top
    folders = {p.name for p in (ROOT / package).iterdir() if (p / "__init__.py").is_file()}
    assert loose == set()
    assert folders <= set(below)


def test_the_rule_catches_an_import_up_a_layer() -> None:
    """The checker itself: a contract module importing the method is reported."""
    probe = ROOT / "solver" / "contract" / "_layer_probe.py"
    probe.write_text("from solver.method import hybrid\n")
    try:
        found = _violations("solver")
    finally:
        probe.unlink()
    rule = "layer contract may import ['support']"
    assert found == [
        f"solver.contract._layer_probe -> solver.method: {rule}",
        f"solver.contract._layer_probe -> solver.method.hybrid: {rule}",
    ]


@pytest.mark.parametrize("package", ["solver", "service"])
def test_the_design_document_names_every_module(package: str) -> None:
    """docs/design.md section 2 lists each module under its layer, so it cannot drift."""
    design = (ROOT / "docs/design.md").read_text()
    layout = design[design.index("## 2. Layout") : design.index("## 3.")]
    missing = sorted(
        str(path.relative_to(ROOT))
        for path in (ROOT / package).rglob("*.py")
        if path.name != "__init__.py" and f"{path.stem}.py" not in layout
    )
    assert missing == []


def test_the_design_document_names_every_route() -> None:
    """Every path of the app's OpenAPI document is in the route table of docs/design.md."""
    from service.api import create_app

    design = (ROOT / "docs/design.md").read_text()
    paths = create_app().openapi()["paths"]
    assert sorted(p for p in paths if f"`{p}`" not in design) == []


def test_the_api_reference_names_every_solver_module() -> None:
    """docs/reference/solver-layers.md renders each module of the solver's layers."""
    reference = (ROOT / "docs/reference/solver-layers.md").read_text()
    missing = sorted(
        _module(path)
        for path in (ROOT / "solver").rglob("*.py")
        if path.name != "__init__.py"
        and "libraries" not in path.parts
        and f"::: {_module(path)}\n" not in reference
    )
    assert missing == []
