"""Forward-mode (Dual) and Taylor-mode (TaylorDual) AD against SymPy derivatives.

The test expression runs through the same path as a compiled Lagrangian: ``sympy.lambdify``
with the solver's :data:`solver.derivation.autodiff.NAMESPACE` as its module.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from solver.derivation.autodiff import NAMESPACE, Dual, TaylorDual, unsupported_functions

X, Y = sp.symbols("x y", real=True)
#: sin, cos, exp, log, sqrt, atan, tan, integer / negative / fractional powers, division
EXPR = (
    sp.sin(X) * sp.exp(Y) / (1 + X**2)
    + sp.log(2 + sp.cos(X * Y))
    + sp.sqrt(X**2 + Y**2 + 1) * sp.atan(X - 2 * Y)
    + X**3 * Y**-2
    + (X + 2) ** sp.Rational(3, 2)
    + sp.tan(X / 3) / (Y**2 + 1)
)
POINTS = np.array([[0.3, -0.7, 1.1], [0.9, 1.4, -0.6]])  # (x, y) at three batch points


def _compiled():
    return sp.lambdify([X, Y], EXPR, modules=[NAMESPACE], cse=True)


def _sym(expr: sp.Expr, x: float, y: float) -> float:
    return float(expr.subs({X: x, Y: y}).evalf(30))


def test_expression_is_supported() -> None:
    assert unsupported_functions(EXPR) == []
    assert unsupported_functions(sp.sinh(X)) == ["sinh"]


def test_plain_evaluation_matches_sympy() -> None:
    got = _compiled()(POINTS[0], POINTS[1])
    ref = [_sym(EXPR, x, y) for x, y in POINTS.T]
    np.testing.assert_allclose(got, ref, rtol=1e-13)


@pytest.mark.parametrize("second_order", [False, True])
def test_dual_gradient_and_hessian(second_order: bool) -> None:
    out = _compiled()(*Dual.variables(POINTS, second_order))
    assert isinstance(out, Dual)
    grad = [sp.diff(EXPR, v) for v in (X, Y)]
    for b, (x, y) in enumerate(POINTS.T):
        assert out.v[b] == pytest.approx(_sym(EXPR, x, y), rel=1e-13)
        for i in range(2):
            assert out.g[i, b] == pytest.approx(_sym(grad[i], x, y), rel=1e-12, abs=1e-13)
        if second_order:
            for i, vi in enumerate((X, Y)):
                for j, vj in enumerate((X, Y)):
                    ref = _sym(sp.diff(EXPR, vi, vj), x, y)
                    assert out.h[i, j, b] == pytest.approx(ref, rel=1e-11, abs=1e-12)
    if not second_order:
        assert out.h is None


def test_dual_power_with_dual_exponent_and_rpow() -> None:
    f = sp.lambdify([X, Y], X**Y + 3**X, modules=[NAMESPACE])
    x, y = 1.3, 0.7
    out = f(*Dual.variables(np.array([[x], [y]]), True))
    e = X**Y + 3**X
    assert out.v[0] == pytest.approx(_sym(e, x, y), rel=1e-14)
    for i, vi in enumerate((X, Y)):
        assert out.g[i, 0] == pytest.approx(_sym(sp.diff(e, vi), x, y), rel=1e-13)
        for j, vj in enumerate((X, Y)):
            assert out.h[i, j, 0] == pytest.approx(_sym(sp.diff(e, vi, vj), x, y), rel=1e-12)


def _series_inputs(order: int, coeffs: np.ndarray, direction_count: int = 2) -> list[TaylorDual]:
    """x(s) = sum_r coeffs[v, r] s^r with a unit tangent in direction v (constant in s)."""
    out = []
    for v in range(coeffs.shape[0]):
        c = np.zeros((order + 1, 1 + direction_count, 1))
        c[:, 0, 0] = coeffs[v, : order + 1]
        c[0, 1 + v, 0] = 1.0
        out.append(TaylorDual(c))
    return out


@pytest.mark.parametrize("order", [1, 4, 7])
def test_taylor_series_of_value_and_partials(order: int) -> None:
    """Taylor coefficients in s of F(x(s), y(s)) and of dF/dx, dF/dy along the curve."""
    coeffs = np.array(
        [
            [0.4, 0.3, -0.5, 0.2, 0.1, -0.05, 0.02, 0.01],
            [1.1, -0.2, 0.4, -0.3, 0.05, 0.02, -0.01, 0.03],
        ]
    )
    out = _compiled()(*_series_inputs(order, coeffs))
    assert isinstance(out, TaylorDual) and out.degree == order
    import mpmath as mp

    for part, expr in enumerate([EXPR, sp.diff(EXPR, X), sp.diff(EXPR, Y)]):
        f = sp.lambdify([X, Y], expr, modules="mpmath")
        with mp.workdps(40):

            def along(s, f=f):
                x = sum(mp.mpf(coeffs[0, r]) * s**r for r in range(order + 1))
                y = sum(mp.mpf(coeffs[1, r]) * s**r for r in range(order + 1))
                return f(x, y)

            series = [float(c) for c in mp.taylor(along, mp.mpf(0), order)]
        for r in range(order + 1):
            ref = series[r]
            got = out.c[r, part, 0]
            assert got == pytest.approx(ref, rel=1e-10, abs=1e-11), (part, r)
