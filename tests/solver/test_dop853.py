"""The copied DOP853 tableau satisfies the Runge-Kutta order conditions it must."""

from __future__ import annotations

import math

import numpy as np

from solver.method import dop853


def test_consistency_and_quadrature_order_conditions() -> None:
    A, B, C = dop853.A, dop853.B, dop853.C
    assert A.shape == (12, 12) and B.shape == (12,) and C.shape == (12,)
    assert np.allclose(np.triu(A), 0.0)
    np.testing.assert_allclose(A.sum(axis=1), C, atol=1e-14)
    for k in range(8):  # sum b_i c_i^k = 1 / (k + 1), k < 8
        assert abs(B @ C**k - 1.0 / (k + 1)) < 1e-14


def test_eighth_order_on_the_exponential() -> None:
    """One step of y' = y: the error is h^9 / 9! (and halving h divides it by ~512)."""

    def step(h: float) -> float:
        k = np.zeros(12)
        for i in range(12):
            k[i] = 1.0 + h * (dop853.A[i, :i] @ k[:i])
        return 1.0 + h * (dop853.B @ k)

    errors = [abs(step(h) - math.exp(h)) for h in (0.4, 0.2)]
    assert 2**8 < errors[0] / errors[1] < 2**10
