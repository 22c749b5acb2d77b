"""The solver is pure numerics: no service imports, no environment, writes only to cache_dir."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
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


@pytest.mark.slow
def test_solver_runs_without_service_packages_and_writes_only_cache_dir(tmp_path) -> None:
    spec = table1_spec(1, order_max=4, intervals=100)
    cache = tmp_path / "cache"
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(spec), str(cache)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["success"] is True
    assert abs(out["cost"] / exact_cost(1) - 1) < 1e-8
    assert out["service_loaded"] == []
    for path in out["writes"]:
        assert str(Path(path).resolve()).startswith(str(cache.resolve())), path
    # the solve: the derivation record of the spec's model and cost (solver.derivation.cache)
    # and the job of the background compilation of its kernels (solver.derivation.kernels)
    written = sorted({Path(p).name.split("_")[0] for p in out["writes"] if Path(p) != cache})
    assert written == ["armoptdrv", "armoptjob"], out["writes"]
    # the background process: the generated module, the two Lagrangian-independent libraries
    # (solver.derivation.libraries.canonical and .taylor), numba's __pycache__, its lock and
    # the marker of kernels ready; it removed the job
    end = time.monotonic() + 540
    while not list(cache.glob("armoptready_*")) and time.monotonic() < end:
        time.sleep(0.5)
    names = sorted(p.name.split("_")[0] for p in cache.iterdir())
    assert names == [
        "",
        "armopt",
        "armoptdrv",
        "armoptlib",
        "armoptlib",
        "armoptlock",
        "armoptready",
    ], names
    assert (cache / "__pycache__").is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache"]


def test_solver_source_reads_no_environment() -> None:
    """Except where the per-user cache lives (ARMOPT_CACHE_DIR, the platform's cache home)."""
    sources = sorted((ROOT / "solver").rglob("*.py"))
    assert len(sources) >= 10
    for path in sources:
        if path == ROOT / "solver" / "support" / "cachedir.py":
            continue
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
