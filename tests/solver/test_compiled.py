"""The compiled (numba) backend against the automatic-differentiation reference.

Every example Lagrangian family is evaluated by both backends at the same points: F, its
gradient and Hessian (parameter optimization), the canonical right-hand side G, its
Jacobian and the Jacobian-times-sensitivities product (multiple shooting), and Taylor mode
(the gradient series along a jet, the momenta with the EL residual of eq. 2, the jets of
canonical states: the tape of solver.derivation.libraries.taylor against TaylorDual). They must
agree
to 1e-12 relative to the size of each array. The cross-process cache is checked for what
it loads: only files whose content hashes to their name, from a directory only we can
write.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import EXAMPLES, ROOT

from solver import build_problem, compile_lagrangian
from solver.derivation import kernels as backend
from solver.method.hybrid import _particular
from solver.method.paramopt import make_expansion_factory

CASES = ["msd-m3", "msd-m1", "mctc-v-T1-T4", "geodesic-w1-2-4", "ellipse-eps0.5", "cloverleaf"]

RTOL = 1e-12


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def _both(name: str):
    problem = build_problem(json.loads((EXAMPLES / f"{name}.json").read_text()))
    fast = compile_lagrangian(problem.lagrangian, problem.jet, problem.m)
    ref = compile_lagrangian(problem.lagrangian, problem.jet, problem.m, backend="dual")
    return problem, fast, ref


def _jets(problem, count: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Jets q..q^(2m-1) of a perturbed boundary-polynomial trajectory (realistic states)."""
    m, T = problem.m, problem.duration
    make = make_expansion_factory(problem.boundary.kind.value, m, _particular(problem), T)
    expansion = make(6)
    rng = np.random.default_rng(3)
    coefficients = 0.05 * rng.standard_normal((problem.n, expansion.basis.size))
    t = np.linspace(0.02, 0.98, count) * T
    return t, expansion.jet(t, coefficients, 2 * m - 1)


@pytest.mark.parametrize("name", CASES)
def test_numba_backend_matches_dual_numbers(name) -> None:
    problem, fast, ref = _both(name)
    assert fast.kernels is not None and ref.kernels is None
    t, jet = _jets(problem)
    a = fast.derivatives(t, jet[: problem.m + 1], True)
    b = ref.derivatives(t, jet[: problem.m + 1], True)
    for x, y in ((a.v, b.v), (a.g, b.g), (a.h, b.h)):
        assert _rel(x, y) <= RTOL
    y_state = ref.canonical_from_jet(t, jet)
    g1, j1, f1 = fast.rhs(t, y_state, True)
    g2, j2, f2 = ref.rhs(t, y_state, True)
    assert _rel(g1, g2) <= RTOL and _rel(j1, j2) <= RTOL and _rel(f1, f2) <= RTOL
    g0, none, _ = fast.rhs(t, y_state, False)
    assert none is None and _rel(g0, g2) <= RTOL
    pi = np.random.default_rng(4).standard_normal((y_state.shape[0], 5, t.size))
    _, k1, _ = fast.rhs_tangent(t, y_state, pi)
    _, k2, _ = ref.rhs_tangent(t, y_state, pi)
    assert _rel(k1, k2) <= RTOL
    # the product is the Jacobian applied to the directions
    assert _rel(k1, np.einsum("abk,bsk->ask", j2, pi)) <= RTOL
    _taylor_mode_agrees(fast, ref, t, jet, y_state)


def _taylor_mode_agrees(fast, ref, t, jet, y_state) -> None:
    """Taylor mode (the tape of solver.derivation.libraries.taylor vs TaylorDual): gradient series
    along a jet
    of order 2m, the momenta with the EL residual (eq. 2), jets of canonical states."""
    m = fast.m
    full = np.concatenate([jet, np.random.default_rng(5).standard_normal((2, *jet.shape[1:]))])
    full = full[: 2 * m + 1]
    assert _rel(fast.gradient_series(t, full), ref.gradient_series(t, full)) <= RTOL
    p1, p2 = fast.momenta(t, full), ref.momenta(t, full)
    for k in range(m + 1):  # each momentum on its own scale (E = P_0 is small)
        assert _rel(p1[k], p2[k]) <= RTOL
    assert _rel(fast.jet_from_canonical(t, y_state), ref.jet_from_canonical(t, y_state)) <= RTOL
    assert _rel(fast.canonical_from_jet(t, jet), y_state) <= RTOL


def test_taylor_tape_covers_every_supported_function() -> None:
    """tan, exp, log, atan, tanh, sqrt, negative, rational and symbolic powers, explicit t."""
    import sympy as sp

    from solver.formulation.problem import JetSymbols

    jet = JetSymbols(2, 2)
    (a, b), (da, db) = jet.q[0], jet.q[1]
    t = jet.t
    expr = (
        (da**2 + db**2) * (2 + sp.tan(a / 3))
        + sp.exp(a * db / 4)
        + sp.log(2 + sp.cos(b))
        + sp.atan(a * b) * da**2
        + sp.tanh(da - b)
        + sp.sqrt(3 + a**2) * db**2
        + 1 / (2 + b**2)
        + (1 + a**2) ** sp.Rational(3, 2)
        + (2 + sp.sin(t)) ** (1 + b / 5)
        + sp.pi * t * a
    )
    fast = compile_lagrangian(expr, jet, 1)
    ref = compile_lagrangian(expr, jet, 1, backend="dual")
    assert fast.kernels is not None and ref.kernels is None
    rng = np.random.default_rng(6)
    tt = np.linspace(0.1, 0.9, 17)
    full = 0.4 * rng.standard_normal((3, 2, tt.size))
    assert _rel(fast.gradient_series(tt, full), ref.gradient_series(tt, full)) <= RTOL
    y_state = ref.canonical_from_jet(tt, full[:2])
    _taylor_mode_agrees(fast, ref, tt, full[:2], y_state)


def test_one_compiled_signature_per_lagrangian() -> None:
    """Every call shape reuses the one compiled entry point (no recompilation per call)."""
    problem, fast, _ = _both("msd-m3")
    t, jet = _jets(problem, 7)
    y = compile_lagrangian(
        problem.lagrangian, problem.jet, problem.m, backend="dual"
    ).canonical_from_jet(t, jet)
    fast.rhs(t, y, True)
    fast.rhs(t[:3], y[:, :3], False)
    fast.derivatives(t, jet[:4], False)
    kernels = fast.kernels
    fast.momenta(t, np.concatenate([jet, jet[:1]]))
    for function in (
        kernels.module.fgh,
        kernels.lib.highest,
        kernels.lib.rhs,
        kernels.taylor.gradient_series,
    ):
        assert len(function.signatures) == 1, function


def test_expression_key_is_computed_once(monkeypatch) -> None:
    problem = build_problem(json.loads((EXAMPLES / "msd-m3.json").read_text()))
    key = backend.expression_key(problem.lagrangian, problem.n, problem.m)
    monkeypatch.setattr(backend.sp, "srepr", lambda *_: pytest.fail("srepr called again"))
    assert backend.expression_key(problem.lagrangian, problem.n, problem.m) == key
    assert compile_lagrangian(problem.lagrangian, problem.jet, problem.m).key == key


def test_kernels_of_another_library_version_are_never_loaded(monkeypatch) -> None:
    """A cached module's tape is written for one version of the Taylor interpreter: the key
    of a Lagrangian changes with the libraries' sources."""
    problem = build_problem(json.loads((EXAMPLES / "msd-m1.json").read_text()))
    key = backend.expression_key.__wrapped__(problem.lagrangian, problem.n, problem.m)
    monkeypatch.setattr(
        backend, "_libraries_key", lambda: "an edited solver/derivation/libraries/taylor.py"
    )
    assert backend.expression_key.__wrapped__(problem.lagrangian, problem.n, problem.m) != key


SCRIPT = r"""
import json, sys, time
import solver
from solver.derivation import kernels as compiled
spec = json.loads(sys.argv[1])
problem = solver.build_problem(spec)
start = time.perf_counter()
lag = solver.compile_lagrangian(problem.lagrangian, problem.jet, problem.m, sys.argv[2])
print(json.dumps({"seconds": time.perf_counter() - start, "file": lag.kernels.module.__file__
                  if hasattr(lag.kernels.module, "__file__") else None, "key": lag.key}))
"""


def _fresh_process(spec: dict, cache: str) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(spec), cache],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_cache_across_processes_loads_only_verified_files(tmp_path) -> None:
    # a Lagrangian no other test compiles
    spec = json.loads((EXAMPLES / "msd-m1.json").read_text())
    spec["model"]["l1"] = 0.3019
    cache = tmp_path / "cache"
    first = _fresh_process(spec, str(cache))
    assert first["file"] and os.path.dirname(first["file"]) == str(cache)
    assert (cache / "__pycache__").is_dir()  # numba's machine code, beside the source
    second = _fresh_process(spec, str(cache))
    assert second["file"] == first["file"] and second["key"] == first["key"]
    # a file whose content no longer hashes to its name is never imported: regenerated
    path = first["file"]
    with open(path, "a", encoding="utf-8") as fh:
        fh.write("\nraise SystemExit('tampered file executed')\n")
    third = _fresh_process(spec, str(cache))  # exits non-zero if the tampered code ran
    assert third["file"] == path and "tampered" not in open(path, encoding="utf-8").read()
    assert backend._verified(path, third["key"]) is not None
    assert len(list(cache.glob("armopt_*.py"))) == 1


def test_untrusted_cache_directory_is_not_loaded_from(tmp_path) -> None:
    problem = build_problem(json.loads((EXAMPLES / "msd-m1.json").read_text()))
    cache = tmp_path / "shared"
    cache.mkdir()
    os.chmod(cache, 0o777)  # writable by others: nothing is loaded from or written to it
    key = backend.expression_key(problem.lagrangian, problem.n, problem.m)
    kernels = backend.load_kernels(
        problem.lagrangian, problem.jet.flat(1), problem.jet.t, 2, 1, str(cache)
    )
    assert list(cache.iterdir()) == []
    assert kernels.key == key and not hasattr(kernels.module, "__file__")
