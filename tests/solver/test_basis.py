"""Basis functions of sec. 2.1: Jacobi basis (eqs 6-14), boundary polynomial (Appendix A,
eqs 116-118 and eq. 3 for any m), Fourier expansion (eqs 17-20) and d_AB (eq. 22)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import polynomial as P
from scipy.special import eval_jacobi

from solver.expansion.basis import (
    Expansion,
    FourierBasis,
    JacobiBasis,
    boundary_polynomial,
    distance,
    gauss_legendre,
)

RNG_SEED = 20060401


# --- eqs 10-12 -------------------------------------------------------------------------


@pytest.mark.parametrize("m", [1, 2, 3, 4])
@pytest.mark.parametrize("order", [0, 1, 5, 20, 60])
def test_orthogonality_eq12(m: int, order: int) -> None:
    """int_0^1 phi_i phi_j dtau = delta_ij / 2 (eq. 12), exactly by Gauss-Legendre."""
    basis = JacobiBasis(m, order)
    # phi_i phi_j has degree <= 2 (order + 2m): order + 2m + 1 points integrate it exactly
    tau, w = gauss_legendre(order + 2 * m + 8)
    phi = basis.matrix(tau)
    gram = (phi * w[:, None]).T @ phi
    assert gram.shape == (order + 1, order + 1)
    np.testing.assert_allclose(gram, 0.5 * np.eye(order + 1), rtol=0, atol=1e-12)


def test_gauss_legendre_on_unit_interval() -> None:
    tau, w = gauss_legendre(7)
    assert np.all((tau > 0) & (tau < 1))
    for k in range(14):  # exact up to degree 2*7 - 1
        assert np.dot(w, tau**k) == pytest.approx(1.0 / (k + 1), rel=1e-14)


@pytest.mark.parametrize("m", [1, 2, 3])
def test_basis_is_eq10_with_eq9_eq11_normalization(m: int) -> None:
    """phi_k = h_k^(-1/2) 2^(2m) tau^m (1 - tau)^m P_k^(2m,2m)(2 tau - 1), h_k from eq. 9."""
    a = 2 * m
    order = 12
    tau = np.linspace(0.0, 1.0, 37)
    got = JacobiBasis(m, order).matrix(tau)
    for k in range(order + 1):
        h = (
            2.0 ** (2 * a + 1)
            / (2 * k + 2 * a + 1)
            * math.gamma(k + a + 1) ** 2
            / (math.factorial(k) * math.gamma(k + 2 * a + 1))
        )
        ref = h**-0.5 * 4.0**m * tau**m * (1 - tau) ** m * eval_jacobi(k, a, a, 2 * tau - 1)
        np.testing.assert_allclose(got[:, k], ref, rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("m", [1, 2, 4])
def test_normalization_is_exact_to_rounding(m: int) -> None:
    """C_k = h_k^(-1/2) (eq. 9) to one ulp up to order 120 against 40-digit arithmetic (the
    log-gamma form loses 1e-13 there)."""
    import mpmath

    a = 2 * m
    with mpmath.workdps(40):
        ref = [
            float(
                1
                / mpmath.sqrt(
                    mpmath.mpf(2) ** (2 * a + 1)
                    / (2 * k + 2 * a + 1)
                    * mpmath.factorial(k + a) ** 2
                    / (mpmath.factorial(k) * mpmath.factorial(k + 2 * a))
                )
            )
            for k in range(121)
        ]
    np.testing.assert_allclose(JacobiBasis(m, 120).normalization(), ref, rtol=3e-16, atol=0)


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_homogeneous_boundary_conditions(m: int) -> None:
    """phi and its first m - 1 derivatives vanish at both ends, for random coefficients."""
    rng = np.random.default_rng(RNG_SEED + m)
    n, order, duration = 3, 25, 1.7
    exp = Expansion(JacobiBasis(m, order), np.zeros((2 * m, n)), duration)
    coeffs = rng.normal(size=(n, order + 1))
    jet = exp.jet(np.array([0.0, duration]), coeffs, m)
    np.testing.assert_allclose(jet[:m], 0.0, rtol=0, atol=1e-12)
    # ... and the m-th derivative does not (the condition is not vacuous)
    assert np.min(np.abs(jet[m])) > 1e-3


@pytest.mark.parametrize("m", [1, 2, 3])
def test_derivatives_against_finite_differences(m: int) -> None:
    """d^r phi / dtau^r for r = 1..2m (and 2m + 1) against 4th-order central differences of
    the (r - 1)-th derivative."""
    basis = JacobiBasis(m, 9)
    tau = np.linspace(0.03, 0.97, 23)
    h = 1e-4
    for r in range(1, 2 * m + 2):
        lower = [basis.matrix(tau + s * h, r - 1) for s in (-2, -1, 1, 2)]
        fd = (lower[0] - 8 * lower[1] + 8 * lower[2] - lower[3]) / (12 * h)
        exact = basis.matrix(tau, r)
        scale = np.max(np.abs(exact))
        assert scale > 0
        np.testing.assert_allclose(exact, fd, rtol=0, atol=1e-7 * scale)


def test_high_derivatives_vanish_beyond_polynomial_degree() -> None:
    """phi_k^(m) is a polynomial of degree k + 2m: its (N + 2m + 1)-th derivative is zero."""
    basis = JacobiBasis(2, 3)
    tau = np.linspace(0, 1, 9)
    assert np.max(np.abs(basis.matrix(tau, 3 + 4))) > 1.0
    np.testing.assert_allclose(basis.matrix(tau, 3 + 4 + 1), 0.0, atol=1e-6)


# --- Appendix A, eqs 116-118, and eq. 3 for any m -----------------------------------------


def _random_ends(rng: np.random.Generator, m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.normal(size=(m, n)), rng.normal(size=(m, n))


def test_boundary_polynomial_eq116() -> None:
    rng = np.random.default_rng(RNG_SEED)
    start, end = _random_ends(rng, 1, 4)
    p = boundary_polynomial(start, end, 2.3)
    np.testing.assert_allclose(p, np.stack([start[0], end[0] - start[0]]), atol=1e-14)


def test_boundary_polynomial_eq117() -> None:
    rng = np.random.default_rng(RNG_SEED + 1)
    (q0, dq0), (qf, dqf) = _random_ends(rng, 2, 3)
    T = 1.7
    p = boundary_polynomial(np.stack([q0, dq0]), np.stack([qf, dqf]), T)
    ref = np.stack(
        [
            q0,
            dq0 * T,
            3 * (qf - q0) - T * (2 * dq0 + dqf),
            -2 * (qf - q0) + T * (dq0 + dqf),
        ]
    )
    np.testing.assert_allclose(p, ref, rtol=1e-13, atol=1e-13)


def test_boundary_polynomial_eq118() -> None:
    rng = np.random.default_rng(RNG_SEED + 2)
    (q0, dq0, ddq0), (qf, dqf, ddqf) = _random_ends(rng, 3, 3)
    T = 0.8
    d = qf - q0
    p = boundary_polynomial(np.stack([q0, dq0, ddq0]), np.stack([qf, dqf, ddqf]), T)
    ref = np.stack(
        [
            q0,
            dq0 * T,
            0.5 * ddq0 * T**2,
            0.5 * (20 * d - 4 * (2 * dqf + 3 * dq0) * T + (ddqf - 3 * ddq0) * T**2),
            0.5 * (-30 * d + 2 * (7 * dqf + 8 * dq0) * T - (2 * ddqf - 3 * ddq0) * T**2),
            0.5 * (12 * d - 6 * (dqf + dq0) * T + (ddqf - ddq0) * T**2),
        ]
    )
    np.testing.assert_allclose(p, ref, rtol=1e-12, atol=1e-12)


def test_boundary_polynomial_rest_to_rest_minimum_jerk() -> None:
    """Eq. 118 at rest: q0 + dq (10 tau^3 - 15 tau^4 + 6 tau^5) (DESIGN section 6)."""
    q0 = np.array([0.0, 0.5235987755982988])
    qf = np.array([2.0943951023931953, 1.0471975511965976])
    start = np.zeros((3, 2))
    end = np.zeros((3, 2))
    start[0], end[0] = q0, qf
    p = boundary_polynomial(start, end, 1.0)
    ref = np.zeros((6, 2))
    ref[0] = q0
    ref[3:] = np.outer([10.0, -15.0, 6.0], qf - q0)
    np.testing.assert_allclose(p, ref, rtol=0, atol=1e-13)


@pytest.mark.parametrize("m", [4, 5])
def test_boundary_polynomial_satisfies_eq3(m: int) -> None:
    """For m = 4, 5 with nonzero end derivatives: d^j/dt^j p(t/T) = q^(j) at t = 0, T."""
    rng = np.random.default_rng(RNG_SEED + m)
    start, end = _random_ends(rng, m, 2)
    T = 1.3
    p = boundary_polynomial(start, end, T)
    assert p.shape == (2 * m, 2)
    for j in range(m):
        dp = P.polyder(p, j, axis=0) if j else p
        at0 = P.polyval(0.0, dp) / T**j
        at1 = P.polyval(1.0, dp) / T**j
        np.testing.assert_allclose(at0, start[j], rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(at1, end[j], rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("m", [2, 3, 4])
def test_expansion_meets_boundary_values_for_any_coefficients(m: int) -> None:
    """Eq. 5 = boundary polynomial + Jacobi series satisfies eq. 3 in physical time."""
    rng = np.random.default_rng(RNG_SEED + 10 * m)
    start, end = _random_ends(rng, m, 2)
    T = 0.9
    exp = Expansion(JacobiBasis(m, 15), boundary_polynomial(start, end, T), T)
    jet = exp.jet(np.array([0.0, T]), rng.normal(size=(2, 16)), m - 1)
    np.testing.assert_allclose(jet[:, :, 0], start, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(jet[:, :, 1], end, rtol=1e-10, atol=1e-10)


# --- eq. 17 --------------------------------------------------------------------------------


def _fourier_expansion(n: int = 2, order: int = 6, T: float = 1.3) -> Expansion:
    q0 = np.array([0.2, -1.0])[:n]
    qf = np.array([0.2 + 2 * np.pi, 0.5])[:n]
    return Expansion(FourierBasis(order), np.stack([q0, qf - q0]), T)


def test_fourier_boundary_values_and_periodic_derivatives() -> None:
    rng = np.random.default_rng(RNG_SEED + 17)
    exp = _fourier_expansion()
    T = exp.duration
    coeffs = rng.normal(size=(2, 12))
    jet = exp.jet(np.array([0.0, T]), coeffs, 6)
    np.testing.assert_allclose(jet[0, :, 0], exp.particular[0], atol=1e-13)
    np.testing.assert_allclose(jet[0, :, 1], exp.particular[0] + exp.particular[1], atol=1e-12)
    np.testing.assert_allclose(jet[1:, :, 0], jet[1:, :, 1], rtol=1e-11, atol=1e-9)
    assert np.min(np.abs(jet[1:, :, 0])) > 1e-6  # the derivatives are not trivially zero


def test_fourier_matches_eq17_and_derivatives() -> None:
    order = 4
    basis = FourierBasis(order)
    tau = np.linspace(0, 1, 29)
    k = np.arange(1, order + 1)
    w = 2 * np.pi * k
    ref = np.empty((tau.size, 2 * order))
    ref[:, 0::2] = np.sin(np.outer(tau, w)) / w
    ref[:, 1::2] = (1 - np.cos(np.outer(tau, w))) / w
    np.testing.assert_allclose(basis.matrix(tau), ref, atol=1e-14)
    h = 1e-4
    for r in range(1, 5):
        lower = [basis.matrix(tau + s * h, r - 1) for s in (-2, -1, 1, 2)]
        fd = (lower[0] - 8 * lower[1] + 8 * lower[2] - lower[3]) / (12 * h)
        exact = basis.matrix(tau, r)
        np.testing.assert_allclose(exact, fd, atol=1e-7 * np.max(np.abs(exact)))


# --- projection, eqs 13-14 and 18-20 -------------------------------------------------------


@pytest.mark.parametrize("m", [1, 3])
def test_jacobi_projection_round_trip(m: int) -> None:
    rng = np.random.default_rng(RNG_SEED + 13 * m)
    start, end = _random_ends(rng, m, 2)
    T = 1.4
    order = 12
    exp = Expansion(JacobiBasis(m, order), boundary_polynomial(start, end, T), T)
    coeffs = rng.normal(size=(2, order + 1)) / (1 + np.arange(order + 1))
    traj = lambda t: exp.jet(t, coeffs, 0)[0]  # noqa: E731
    np.testing.assert_allclose(exp.project(traj), coeffs, rtol=0, atol=1e-10)
    # projecting at a higher order returns the same leading coefficients and zeros
    wide = exp.project(traj, order + 5)
    np.testing.assert_allclose(wide[:, : order + 1], coeffs, atol=1e-10)
    np.testing.assert_allclose(wide[:, order + 1 :], 0.0, atol=1e-10)


def test_fourier_projection_round_trip() -> None:
    rng = np.random.default_rng(RNG_SEED + 18)
    exp = _fourier_expansion(order=7)
    coeffs = rng.normal(size=(2, 14))
    traj = lambda t: exp.jet(t, coeffs, 0)[0]  # noqa: E731
    np.testing.assert_allclose(exp.project(traj), coeffs, rtol=0, atol=1e-10)
    low = exp.project(traj, 3)
    np.testing.assert_allclose(low, coeffs[:, :6], atol=1e-10)


def test_fourier_projection_is_eq18_19() -> None:
    """a_k = 2 int R cos, b_k = 2 int R sin with R = T q' - (qf - q0) (eqs 18-20)."""
    rng = np.random.default_rng(RNG_SEED + 19)
    exp = _fourier_expansion(n=1, order=5, T=2.0)
    T = exp.duration
    coeffs = rng.normal(size=(1, 10))
    tau = np.arange(512) / 512
    dq = exp.jet(tau * T, coeffs, 1)[1][0]
    r = T * dq - exp.particular[1, 0]
    k = np.arange(1, 6)
    a = 2 * np.mean(r[:, None] * np.cos(2 * np.pi * np.outer(tau, k)), axis=0)
    b = 2 * np.mean(r[:, None] * np.sin(2 * np.pi * np.outer(tau, k)), axis=0)
    np.testing.assert_allclose(a, coeffs[0, 0::2], atol=1e-12)
    np.testing.assert_allclose(b, coeffs[0, 1::2], atol=1e-12)


# --- eq. 22 --------------------------------------------------------------------------------


def test_distance_eq22() -> None:
    assert distance([0.0, 0.0], [3.0, 4.0]) == 5.0
    ua = np.array([[1.0, 2.0, 3.0], [0.5, -1.0, 0.0]])
    ub = np.array([[1.0, 0.0, 3.0], [0.5, -1.0, 1.0]])
    assert distance(ua, ub) == pytest.approx(math.sqrt(5.0), rel=1e-15)
    assert distance(ua, ua) == 0.0
    assert distance(ua, ub) == distance(ub, ua)


def test_distance_shape_mismatch_raises() -> None:
    with pytest.raises(ValueError, match="shape"):
        distance(np.zeros((2, 3)), np.zeros((2, 4)))
    with pytest.raises(ValueError):
        distance(np.zeros(6), np.zeros((2, 3)))
