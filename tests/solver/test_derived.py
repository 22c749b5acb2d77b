"""The derivation cache (solver.derivation.cache): a cached solve needs no SymPy and gives the same
result; a tampered, foreign or stale record is never loaded."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from collections import OrderedDict

import numpy as np
import pytest
import sympy as sp
from conftest import table1_spec

from solver import build_problem
from solver.contract.spec import ProblemSpec
from solver.derivation import cache as derived
from solver.derivation.kernels import expression_key

SCRIPT = r"""
import json, sys
import solver
result = solver.solve_spec(json.loads(sys.argv[1]), cache_dir=sys.argv[2])
print(json.dumps({"coefficients": result["coefficients"]["values"], "cost": result["cost"],
                  "emax": result["emax"], "hand": result["analysis"]["hand"],
                  "sympy": "sympy" in sys.modules}))
"""


def _solve_in_new_process(spec: dict, cache: str) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(spec), cache],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_cached_solve_is_identical_and_imports_no_sympy(tmp_path) -> None:
    spec = table1_spec(2, order_max=6, intervals=50)
    cache = str(tmp_path / "cache")
    first = _solve_in_new_process(spec, cache)  # derives (SymPy), compiles, writes
    assert first["sympy"] is True
    assert len(list((tmp_path / "cache").glob("armoptdrv_*.json"))) == 1
    again = _solve_in_new_process(spec, cache)
    assert again["sympy"] is False
    np.testing.assert_allclose(again["coefficients"], first["coefficients"], rtol=1e-12, atol=0)
    np.testing.assert_allclose(again["hand"], first["hand"], rtol=1e-12, atol=0)
    assert again["cost"] == pytest.approx(first["cost"], rel=1e-12)
    assert again["emax"] == pytest.approx(first["emax"], rel=1e-12)


def _jsons(spec: dict) -> tuple[str, str]:
    s = ProblemSpec.of(spec)
    return s.model.model_dump_json(), s.cost.model_dump_json()


@pytest.fixture
def derivations(monkeypatch) -> list[tuple[str, str]]:
    """An empty in-process memo; the list of (model, cost) pairs derived with SymPy."""
    monkeypatch.setattr(derived, "_MEMO", OrderedDict())
    calls: list[tuple[str, str]] = []
    inner = derived._derived

    def counted(model_json: str, cost_json: str) -> derived.Record:
        calls.append((model_json, cost_json))
        return inner(model_json, cost_json)

    monkeypatch.setattr(derived, "_derived", counted)
    return calls


def _forget(monkeypatch) -> None:
    monkeypatch.setattr(derived, "_MEMO", OrderedDict())


def test_a_record_is_loaded_as_derived(tmp_path, derivations, monkeypatch) -> None:
    cache = str(tmp_path)
    model, cost = _jsons(table1_spec(1))
    fresh = derived.derive(model, cost, cache)
    _forget(monkeypatch)
    loaded = derived.derive(model, cost, cache)
    assert len(derivations) == 1 and loaded is not fresh
    assert loaded == fresh
    d = loaded.derivation
    assert expression_key(d.expr, d.n, d.m) == d.key
    lag = derived.lagrangian(model, cost)
    assert sp.srepr(d.expr) == sp.srepr(lag.expr) and d.jet == lag.jet


def _record(tmp_path):
    (path,) = tmp_path.glob("armoptdrv_*.json")
    return path


def test_a_tampered_record_is_derived_again(tmp_path, derivations, monkeypatch) -> None:
    cache = str(tmp_path)
    model, cost = _jsons(table1_spec(1))
    fresh = derived.derive(model, cost, cache)
    path = _record(tmp_path)
    path.write_text(path.read_text().replace('"n": 2', '"n": 3'))
    _forget(monkeypatch)
    assert derived.derive(model, cost, cache) == fresh
    assert len(derivations) == 2
    # the good record replaces the tampered file (same content-addressed name)
    assert _record(tmp_path) == path and '"n": 2' in path.read_text()


def test_a_foreign_record_is_not_loaded(tmp_path, derivations, monkeypatch) -> None:
    """The record of another model and cost, under the name of this one's key (its content
    hashing to the name): the key on its first line does not match."""
    cache = str(tmp_path)
    model, cost = _jsons(table1_spec(1))
    other_model, other_cost = _jsons(table1_spec(2))
    derived.derive(other_model, other_cost, cache)
    text = _record(tmp_path).read_text()
    _record(tmp_path).unlink()
    key = derived.record_key(model, cost)
    digest = hashlib.sha256(text.encode()).hexdigest()
    (tmp_path / f"armoptdrv_{key[:32]}_{digest[:32]}.json").write_text(text)
    _forget(monkeypatch)
    record = derived.derive(model, cost, cache)
    assert record.derivation.m == 1
    assert derivations[-1] == (model, cost)


def test_a_record_is_keyed_by_every_parameter_and_the_sources(
    tmp_path, derivations, monkeypatch
) -> None:
    cache = str(tmp_path)
    spec = table1_spec(1)
    derived.derive(*_jsons(spec), cache)
    longer = json.loads(json.dumps(spec))
    longer["model"]["l2"] = 0.33
    _forget(monkeypatch)
    derived.derive(*_jsons(longer), cache)
    assert len(derivations) == 2  # a model parameter
    _forget(monkeypatch)
    monkeypatch.setattr(derived, "_sources_key", lambda: "an edited solver/formulation/costs.py")
    derived.derive(*_jsons(spec), cache)
    assert len(derivations) == 3  # the solver's sources
    assert len(list(tmp_path.glob("armoptdrv_*.json"))) == 3


def test_an_untrusted_directory_is_neither_read_nor_written(tmp_path, derivations) -> None:
    cache = tmp_path / "shared"
    cache.mkdir()
    cache.chmod(0o775)
    derived.derive(*_jsons(table1_spec(1)), str(cache))
    assert list(cache.iterdir()) == []


def test_a_problem_from_a_record_has_its_lagrangian_on_first_use() -> None:
    spec = table1_spec(2)
    problem = build_problem(spec)
    assert problem.derivation is not None and problem.n == 2 and problem.m == 2
    lag = derived.lagrangian(*_jsons(spec))
    assert sp.srepr(problem.lagrangian) == sp.srepr(lag.expr) and problem.jet == lag.jet
