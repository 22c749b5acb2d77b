"""Euler-Lagrange machinery (eq. 2, eqs 24-27) on the Table-1 minimum-jerk Lagrangian."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from conftest import analytic_jet

from solver import compile_lagrangian
from solver.contract.spec import MsdSpec, Planar2Spec
from solver.derivation.kernels import expression_key as _expression_key
from solver.formulation.costs import build_lagrangian

ARM = Planar2Spec(type="planar2", l1=0.30, l2=0.32)
TIMES = np.linspace(0.0, 1.0, 9)


@pytest.fixture(scope="module")
def lag():
    return build_lagrangian(ARM, MsdSpec(type="msd", m=3))


@pytest.fixture(scope="module")
def compiled(lag):
    """The automatic-differentiation path (the numba backend is checked against it in
    test_compiled.py)."""
    return compile_lagrangian(lag.expr, lag.jet, lag.m, backend="dual")


@pytest.fixture(scope="module")
def exact_jet():
    return analytic_jet(TIMES, 3, 6)


def test_rhs_jacobian_matches_finite_differences(compiled, exact_jet) -> None:
    y = compiled.canonical_from_jet(TIMES[2:5], exact_jet[:5, :, 2:5])
    rng = np.random.default_rng(1)
    y = y * (1 + 0.05 * rng.normal(size=y.shape))
    t = TIMES[2:5]
    g, jac, _ = compiled.rhs(t, y, True)
    assert jac.shape == (12, 12, 3)
    # per-row tolerance: relative to the row's Jacobian entries, plus the cancellation noise
    # of the difference quotient (|G_i| eps / h)
    row_jac = np.max(np.abs(jac), axis=1)  # (12, 3)
    for j in range(12):
        h = 1e-6 * max(1.0, float(np.max(np.abs(y[j]))))
        yp, ym = y.copy(), y.copy()
        yp[j] += h
        ym[j] -= h
        fd = (compiled.rhs(t, yp, False)[0] - compiled.rhs(t, ym, False)[0]) / (2 * h)
        tol = 1e-6 * row_jac + 1e-13 * np.abs(g) / h + 1e-9
        assert np.all(np.abs(jac[:, j] - fd) <= tol), (j, np.max(np.abs(jac[:, j] - fd) - tol))
    # without the Jacobian the right-hand side is the same
    np.testing.assert_allclose(compiled.rhs(t, y, False)[0], g, rtol=1e-14)


def test_residual_of_analytic_minimum_jerk_vanishes(compiled, exact_jet) -> None:
    """theta* (eqs 49-57) solves eq. 2; a perturbation of size 1e-6 does not."""
    e = compiled.residual(TIMES, exact_jet)
    assert e.shape == (2, TIMES.size)
    # the residual's terms are ~1e7 (P_1 ~ 1e3 times derivatives); rounding leaves ~1e-8
    assert np.max(np.sum(np.abs(e), axis=0)) < 5e-8
    pert = exact_jet.copy()
    psi = np.sin(np.pi * TIMES) ** 2
    pert[4] += 1e-6 * psi  # q'''' perturbed: enters E linearly through the leading term
    e_p = compiled.residual(TIMES, pert)
    assert np.max(np.sum(np.abs(e_p), axis=0)) > 1e-3 * 1e-6 * 1e3


def test_residual_of_perturbed_trajectory_is_large(compiled, exact_jet) -> None:
    """A consistent perturbation q + d psi (psi = sin(pi t)^4, all derivatives exact)."""
    d = 1e-6
    k = np.array([0.0, 2.0, 4.0])  # sin^4 x = 3/8 - cos(2x)/2 + cos(4x)/8
    amp = np.array([3 / 8, -1 / 2, 1 / 8])
    pert = exact_jet.copy()
    for r in range(7):
        w = (k * np.pi) ** r
        psi_r = np.sum(
            amp[:, None] * w[:, None] * np.cos(np.outer(k * np.pi, TIMES) + r * np.pi / 2), axis=0
        )
        pert[r] += d * psi_r
    base = np.max(np.sum(np.abs(compiled.residual(TIMES, exact_jet)), axis=0))
    got = np.max(np.sum(np.abs(compiled.residual(TIMES, pert)), axis=0))
    assert got > 1e3 * base
    assert got > 1e-4


def test_canonical_round_trip(compiled, exact_jet) -> None:
    y = compiled.canonical_from_jet(TIMES, exact_jet[:6])
    assert y.shape == (12, TIMES.size)
    back = compiled.jet_from_canonical(TIMES, y)
    assert back.shape == (7, 2, TIMES.size)
    # on an extremal (E = 0) the whole jet up to q^(6) is recovered
    for r in range(7):
        np.testing.assert_allclose(
            back[r], exact_jet[r], rtol=1e-9, atol=1e-9 * np.max(np.abs(exact_jet[r]))
        )
    # on any jet, q .. q^(5) are recovered and canonical_from_jet inverts jet_from_canonical
    rng = np.random.default_rng(3)
    other = exact_jet[:6] * (1 + 0.1 * rng.normal(size=exact_jet[:6].shape))
    y2 = compiled.canonical_from_jet(TIMES, other)
    back2 = compiled.jet_from_canonical(TIMES, y2)
    for r in range(6):
        np.testing.assert_allclose(
            back2[r], other[r], rtol=1e-9, atol=1e-9 * np.max(np.abs(other[r]))
        )
    np.testing.assert_allclose(
        compiled.canonical_from_jet(TIMES, back2), y2, rtol=1e-10, atol=1e-10 * np.max(np.abs(y2))
    )


def test_derivation_is_cached(lag, compiled) -> None:
    start = time.perf_counter()
    again = compile_lagrangian(lag.expr, lag.jet, lag.m, backend="dual")
    elapsed = time.perf_counter() - start
    assert again is compiled
    assert elapsed < 0.5
    numba = compile_lagrangian(lag.expr, lag.jet, lag.m)
    start = time.perf_counter()
    assert compile_lagrangian(lag.expr, lag.jet, lag.m) is numba
    assert time.perf_counter() - start < 0.5


def test_cache_dir_is_never_executed_from(tmp_path, record_writes) -> None:
    """A file planted in the cache directory under the name the old disk cache used is
    never executed: the source is regenerated in the process."""
    fresh = build_lagrangian(
        Planar2Spec(type="planar2", l1=0.3017, l2=0.3203), MsdSpec(type="msd", m=2)
    )
    cache = tmp_path / "cache"
    cache.mkdir()
    marker = tmp_path / "executed"
    key = _expression_key(fresh.expr, fresh.jet.n, fresh.m)
    (cache / f"lagrangian-{key}.py").write_text(
        f"open({str(marker)!r}, 'w').close()\ndef _lambdifygenerated(*a):\n    return 0.0\n"
    )
    record_writes.clear()
    compiled = compile_lagrangian(fresh.expr, fresh.jet, fresh.m, cache_dir=str(cache))
    assert not marker.exists()
    assert "_lambdifygenerated" in compiled.source and "executed" not in compiled.source
    jet = np.random.default_rng(1).normal(size=(3, 2, 4))
    assert np.all(compiled.value(np.zeros(4), jet) > 0)  # a squared derivative, not the plant
    # what is written is the numba backend's generated module (and numba's cache), in cache_dir
    kernels = sorted(cache.glob("armopt_*.py"))
    assert len(kernels) == 1 and compiled.key in kernels[0].read_text().splitlines()[0]
    for path in record_writes:
        assert os.path.abspath(path).startswith(str(cache)), path


def test_cache_dir_is_filled_even_if_compiled_in_memory(lag, tmp_path) -> None:
    """Kernels compiled in memory are still left in a cache directory asked for later."""
    compile_lagrangian(lag.expr, lag.jet, lag.m)
    cache = tmp_path / "cache2"
    compile_lagrangian(lag.expr, lag.jet, lag.m, cache_dir=str(cache))
    assert len(list(cache.glob("armopt_*.py"))) == 1
