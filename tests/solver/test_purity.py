"""The solver is pure numerics: no service imports, no environment, writes only to cache_dir."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from conftest import ROOT, exact_cost, table1_spec

SCRIPT = r"""
import json, os, sys
for name in ("fastapi", "celery", "sqlalchemy", "service", "redis", "kombu", "alembic"):
    sys.modules[name] = None  # any import of these now raises ImportError
writes = []
def hook(event, args):
    if event == "open" and isinstance(args[0], str):
        mode, flags = args[1], args[2]
        if (mode and any(c in mode for c in "wax+")) or (mode is None and flags & 3):
            writes.append(args[0])
    elif event in ("os.rename", "os.mkdir", "os.remove"):
        writes.extend(a for a in args[:2] if isinstance(a, str))
spec = json.loads(sys.argv[1]); cache = sys.argv[2]
import solver
sys.addaudithook(hook)
result = solver.solve_spec(spec, cache_dir=cache)
print(json.dumps({"success": result["success"], "cost": result["cost"], "writes": writes,
                  "service_loaded": [m for m in sys.modules if m.split(".")[0] in
                                     ("fastapi", "celery", "sqlalchemy", "service")
                                     and sys.modules[m] is not None]}))
"""


def test_solver_runs_without_service_packages_and_writes_only_cache_dir(tmp_path) -> None:
    spec = table1_spec(1, order_max=4, intervals=100)
    cache = tmp_path / "cache"
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(spec), str(cache)],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["success"] is True
    assert abs(out["cost"] / exact_cost(1) - 1) < 1e-8
    assert out["service_loaded"] == []
    for path in out["writes"]:
        assert str(Path(path).resolve()).startswith(str(cache.resolve())), path
    # the numba backend's generated module, the derivation record of the spec's model and
    # cost (solver.derivation.cache), the two Lagrangian-independent libraries (solver.derivation.libraries.canonical,
    # solver.derivation.libraries.taylor) and numba's __pycache__
    assert out["writes"], "the fresh process writes the compiled kernels into cache_dir"
    names = sorted(p.name for p in cache.iterdir())
    assert len(names) == 5 and names[0] == "__pycache__", names
    assert names[1].startswith("armopt_") and names[2].startswith("armoptdrv_"), names
    assert names[2].endswith(".json"), names
    assert names[3].startswith("armoptlib_") and names[4].startswith("armoptlib_"), names
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache"]


def test_solver_source_reads_no_environment() -> None:
    sources = sorted((ROOT / "solver").rglob("*.py"))
    assert len(sources) >= 10
    for path in sources:
        text = path.read_text()
        for word in ("os.environ", "getenv", "environ["):
            assert word not in text, f"{path.relative_to(ROOT)} uses {word}"


def test_import_solver_loads_no_optimizer_or_special_functions() -> None:
    """A cold start imports only what a solve needs: ``scipy.optimize`` (BFGS, brentq, the
    inverse kinematics), ``scipy.special``, ``scipy.integrate`` and ``sympy`` (derivations,
    solver.support.lazy) load where they are used."""
    code = (
        "import sys, solver; print(sorted(m for m in ('scipy.optimize', 'scipy.special', "
        "'scipy.integrate', 'scipy.stats', 'sympy') if m in sys.modules))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
