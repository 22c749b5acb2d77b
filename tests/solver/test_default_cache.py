"""The per-user kernel cache by default, ``--no-cache``, the first solve of a Lagrangian by
Dual numbers while its kernels compile in the background, and one BLAS thread per solve."""

from __future__ import annotations

import copy
import json
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import EXAMPLES, ROOT, table1_spec
from threadpoolctl import threadpool_info, threadpool_limits

from solver import Control, build_problem, compile_lagrangian, solve_spec
from solver.derivation import kernels
from solver.derivation.kernels import using_cache_dir
from solver.support.cachedir import platform_cache_dir, user_cache_dir

ARMOPT = [sys.executable, "-c", "import sys; from solver.cli import main; sys.exit(main())"]


def _environment(home: Path, **extra: str) -> dict[str, str]:
    """This process's environment with another home and no ARMOPT_CACHE_DIR (the session's
    cache of tests/conftest.py): the CLI falls back to the per-user cache of ``home``."""
    env = {k: v for k, v in os.environ.items() if k not in ("ARMOPT_CACHE_DIR", "XDG_CACHE_HOME")}
    return {**env, "HOME": str(home), "PYTHONPATH": str(ROOT), **extra}


def _armopt(spec: Path, env: dict[str, str], *args: str) -> tuple[str, dict]:
    out = spec.with_suffix(".result.json")
    proc = subprocess.run(
        [*ARMOPT, "solve", str(spec), "-o", str(out), *args],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=spec.parent,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout, json.loads(out.read_text())


def _spec(tmp_path: Path, l1: float) -> Path:
    """msd m = 1 on Table 1's arm with upper arm ``l1``: a Lagrangian no other test solves."""
    spec = json.loads((EXAMPLES / "msd-m1.json").read_text())
    spec["model"]["l1"] = l1
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    return path


def _wait_for(pattern: str, directory: Path, seconds: float = 540.0) -> list[Path]:
    end = time.monotonic() + seconds
    while not (found := list(directory.glob(pattern))) and time.monotonic() < end:
        time.sleep(0.5)
    return found


def test_platform_cache_dir_follows_xdg_and_armopt_cache_dir(monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    assert platform_cache_dir() == str(tmp_path / ".cache" / "armopt")
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")
    assert platform_cache_dir() == str(tmp_path / ".cache" / "armopt")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert platform_cache_dir() == str(tmp_path / "xdg" / "armopt")
    monkeypatch.setenv("ARMOPT_CACHE_DIR", str(tmp_path / "moved"))
    assert user_cache_dir() == str(tmp_path / "moved")
    monkeypatch.setenv("ARMOPT_CACHE_DIR", "")
    assert user_cache_dir() is None


@pytest.mark.slow
def test_a_second_armopt_solve_loads_from_the_default_cache(tmp_path) -> None:
    spec = _spec(tmp_path, 0.3013)
    home = tmp_path / "home"
    home.mkdir()
    env = _environment(home, XDG_CACHE_HOME=str(tmp_path / "xdg"))
    text, first = _armopt(spec, env)
    cache = tmp_path / "xdg" / "armopt"
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700 and not (home / ".cache").exists()
    assert len(list(cache.glob("armoptdrv_*.json"))) == 1  # the derivation record
    # a Lagrangian this cache has never seen: solved by Dual numbers, compiled meanwhile
    assert first["backend"] == "dual" and "derivatives by Dual numbers" in text
    assert first["success"] and first["stages"]["shooting"]["emax_flow"] < 1e-9
    assert _wait_for("armoptready_*.txt", cache), "the background compilation left no kernels"
    text, second = _armopt(spec, env)
    assert second["backend"] == "numba" and "Dual numbers" not in text
    assert len(list(cache.glob("armopt_*.py"))) == 1 and len(list(cache.glob("armoptlib_*"))) == 2
    # one result whichever path evaluated F's derivatives
    assert second["cost"] == pytest.approx(first["cost"], rel=1e-12)
    np.testing.assert_allclose(
        second["coefficients"]["values"], first["coefficients"]["values"], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(second["trajectory"]["q"], first["trajectory"]["q"], atol=1e-12)


@pytest.mark.slow
def test_no_cache_writes_nothing(tmp_path) -> None:
    spec = _spec(tmp_path, 0.3011)
    home = tmp_path / "home"
    home.mkdir()
    moved = tmp_path / "moved"
    env = _environment(home, XDG_CACHE_HOME=str(tmp_path / "xdg"), ARMOPT_CACHE_DIR=str(moved))
    text, result = _armopt(spec, env, "--no-cache")
    assert result["success"] and result["backend"] == "dual"
    assert not moved.exists() and not (tmp_path / "xdg").exists()
    assert list(home.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home", "spec.json", "spec.result.json"]
    # ARMOPT_CACHE_DIR moves the cache: there the same solve leaves its record
    _armopt(spec, env)
    assert len(list(moved.glob("armoptdrv_*.json"))) == 1 and not (tmp_path / "xdg").exists()


@pytest.mark.parametrize(
    ("name", "field", "value"), [("msd-m2", "l1", 0.3021), ("mctc-v-T1-T4", "m1", 1.917)]
)
def test_dual_and_numba_solves_agree_to_1e_12(name: str, field: str, value: float) -> None:
    """Without a cache a Lagrangian's first solve in a process runs on Dual numbers, the
    second on the kernels compiled in memory: the same result."""
    spec = json.loads((EXAMPLES / f"{name}.json").read_text())
    spec["model"][field] = value  # a Lagrangian no other test solves
    spec["solver"] = {"order_max": 8, "intervals": 60}
    with using_cache_dir(None):
        first = solve_spec(copy.deepcopy(spec))
        second = solve_spec(copy.deepcopy(spec))
    assert (first.backend, second.backend) == ("dual", "numba")
    assert first.success and second.success
    assert second.cost == pytest.approx(first.cost, rel=1e-12)
    assert second.stages.paramopt.cost == pytest.approx(first.stages.paramopt.cost, rel=1e-12)
    a, b = np.asarray(first.coefficients.values), np.asarray(second.coefficients.values)
    assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b))
    np.testing.assert_allclose(first.trajectory.q, second.trajectory.q, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_lazy_compilation_answers_by_dual_numbers_until_the_kernels_are_ready(tmp_path) -> None:
    spec = table1_spec(2)
    spec["model"]["l2"] = 0.3207
    problem = build_problem(spec)
    cache = str(tmp_path / "cache")
    lazy = compile_lagrangian(problem.lagrangian, problem.jet, 2, cache, backend="lazy")
    assert lazy.kernels is None and not kernels.kernels_ready(lazy.key, cache)
    assert kernels.compiling(lazy.key, cache)
    worker = kernels.background_process(cache)
    assert worker is not None and worker.wait(timeout=540) == 0
    assert kernels.kernels_ready(lazy.key, cache)
    ready = compile_lagrangian(problem.lagrangian, problem.jet, 2, cache, backend="lazy")
    assert ready.kernels is not None and ready.kernels.module.__file__.startswith(cache)
    assert not list(Path(cache).glob("armoptjob_*"))  # the job file is removed
    t = np.linspace(0.1, 0.9, 7)
    jet = np.random.default_rng(1).normal(size=(3, 2, 7))
    d_lazy, d_ready = lazy.derivatives(t, jet, True), ready.derivatives(t, jet, True)
    np.testing.assert_allclose(d_ready.g, d_lazy.g, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d_ready.hessian, d_lazy.hessian, rtol=1e-12, atol=1e-12)


def test_a_solve_runs_on_one_blas_thread_and_restores_the_limits() -> None:
    seen: list[int] = []

    def progress(_: dict) -> None:
        seen.extend(lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas")

    with threadpool_limits(limits=2, user_api="blas"):
        solve_spec(table1_spec(1, order_max=4, intervals=20), control=Control(progress=progress))
        after = [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]
    assert seen and set(seen) == {1}
    assert set(after) == {2}
