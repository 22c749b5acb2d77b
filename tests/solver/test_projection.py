"""Projection of sampled data (solver.expansion.projection): eqs 5, 13, 17-20, order rule eq. 21."""

from __future__ import annotations

import numpy as np
import pytest

from solver.analysis.kinematics import hand_path_coefficients
from solver.expansion.basis import Expansion, FourierBasis, JacobiBasis, boundary_polynomial
from solver.expansion.projection import (
    SampleError,
    project_hand_path,
    project_trajectory,
    rest_end_values,
)

RNG = np.random.default_rng(20061)
T = 1.3


def _discrete(coef: np.ndarray, m: int, t: np.ndarray) -> np.ndarray:
    """q(t) of eq. 5 with ends q0 = (0.1, -0.2), qf = (1.0, 0.4), at rest."""
    n = coef.shape[0]
    start = np.zeros((m, n))
    end = np.zeros((m, n))
    start[0], end[0] = [0.1, -0.2], [1.0, 0.4]
    exp = Expansion(JacobiBasis(m, coef.shape[1] - 1), boundary_polynomial(start, end, T), T)
    return exp.jet(t, coef, 0)[0]


@pytest.mark.parametrize("m", [1, 3])
def test_recovers_jacobi_coefficients_from_irregular_samples(m: int) -> None:
    coef = RNG.normal(size=(2, 7)) * 0.1
    t = np.sort(np.concatenate([[0.0, T], RNG.uniform(0, T, 60)]))
    out = project_trajectory(t, _discrete(coef, m, t), basis="jacobi", m=m, order=6)
    np.testing.assert_allclose(out.values, coef, atol=1e-10)
    assert out.signature == f"jacobi/m{m}/N6/n2/v1"
    assert len(out.vector) == 14 and out.rms_residual < 1e-10


def test_threshold_rule_eq21_finds_the_generating_order() -> None:
    coef = np.zeros((2, 6))
    coef[:, :5] = RNG.normal(size=(2, 5)) * 0.1  # order 4 exactly
    t = np.linspace(0, T, 80)
    out = project_trajectory(t, _discrete(coef, 3, t), m=3)
    assert out.order == 4
    assert out.order_rule["met"] and out.order_rule["change"] < 1e-4
    np.testing.assert_allclose(out.values, coef[:, :5], atol=1e-9)


def test_dense_samples_give_the_projection_eq13() -> None:
    def q(t: np.ndarray) -> np.ndarray:
        tau = t / T
        return np.vstack([np.sin(3 * tau) * tau**2 + 0.3 * tau, np.exp(tau) - 1])

    t = np.linspace(0, T, 4001)
    start = np.zeros((2, 2))
    end = np.zeros((2, 2))
    start[0], end[0] = q(np.array([0.0]))[:, 0], q(np.array([T]))[:, 0]
    exp = Expansion(JacobiBasis(2, 8), boundary_polynomial(start, end, T), T)
    reference = exp.project(q)
    out = project_trajectory(t, q(t), m=2, order=8)
    np.testing.assert_allclose(out.values, reference, atol=2e-4)


def test_fourier_coefficients_and_noise() -> None:
    coef = RNG.normal(size=(1, 6)) * 0.2  # 3 harmonics
    t = np.linspace(0, T, 200)
    tau = t / T
    q = 0.5 + (2 * np.pi) * tau + coef @ FourierBasis(3).matrix(tau, 0).T
    out = project_trajectory(t, q, basis="fourier", order=3)
    np.testing.assert_allclose(out.values, coef, atol=1e-10)
    assert out.signature == "fourier/m3/N3/n1/v1"

    noisy = q + RNG.normal(scale=1e-3, size=q.shape)
    eq21 = project_trajectory(t, noisy, basis="fourier", order_max=8, rule="threshold")
    assert eq21.order_rule["met"] is False and eq21.order == 8  # noise never settles
    auto = project_trajectory(t, noisy, basis="fourier", order_max=8)
    # the residual reaches the noise level before order_max; the noise level is estimated
    assert auto.order_rule["rule"] == "noise" and 3 <= auto.order < 8
    assert auto.order_rule["noise"] == pytest.approx(1e-3, rel=0.15)
    np.testing.assert_allclose(np.asarray(auto.values)[:, :6], coef, atol=2e-2)
    fixed = project_trajectory(t, noisy, basis="fourier", order=3)
    np.testing.assert_allclose(fixed.values, coef, atol=2e-2)  # 1/(2 pi k) scaling amplifies noise


def test_hand_path_matches_the_stored_fit() -> None:
    x = np.linspace(0.0, 0.3, 50)
    y = 0.4 + 0.05 * np.sin(np.pi * x / 0.3)
    for frame in ("xy", "chord"):
        stored = hand_path_coefficients(np.vstack([x, y]), 10, frame=frame)
        out = project_hand_path(x, y, order=10, frame=frame)
        np.testing.assert_allclose(out.values[0], stored["coefficients"], atol=1e-15)
    assert out.kind == "hand_chord" and out.signature == "jacobi/m1/N10/n1/v1/chord"
    auto = project_hand_path(x, y)
    assert auto.order_rule["rule"] == "threshold" and auto.order_rule["met"]


@pytest.mark.parametrize(
    ("t", "q", "message"),
    [
        ([0.0, 0.2, 0.1, 0.3, 0.4, 0.5], [[0.0] * 6], "strictly increasing"),
        ([0.0, 0.1, 0.2, 0.3, 0.4, 0.5], [[0.0, 1.0, float("nan"), 0.0, 0.0, 0.0]], "values[0][2]"),
        ([0.0, 0.1, 0.2], [[0.0, 1.0, 2.0]], "too few samples for order 6"),
        ([0.0, 0.1, 0.2], [[0.0, 1.0]], "one value per time"),
    ],
)
def test_bad_samples_say_why(t: list, q: list, message: str) -> None:
    with pytest.raises(SampleError, match=message.replace("[", r"\[").replace("]", r"\]")):
        project_trajectory(t, q, order=6)


def test_bad_hand_path() -> None:
    with pytest.raises(SampleError, match="monotone"):
        project_hand_path([0.0, 0.2, 0.1, 0.3], [0.0, 0.1, 0.1, 0.0], order=1, frame="xy")


def test_rest_end_values_are_exact_on_an_expansion_and_average_the_noise() -> None:
    """A movement at rest that the basis represents (the eq. 118 minimum-jerk part plus two
    basis functions) gives its ends to rounding, at irregular samples; with noise of
    0.003 rad the ends come from all samples, not the two end samples: their error over 40
    seeds is about a third of the end samples' (measured 0.0010 vs 0.0031)."""
    rng = np.random.default_rng(3)
    t = np.sort(np.r_[0.0, rng.uniform(0.0, 1.3, 118), 1.3])
    q0, qT = np.array([0.2, -0.4]), np.array([1.1, 0.3])
    expansion = Expansion(
        JacobiBasis(3, 2),
        boundary_polynomial(
            np.vstack([q0, np.zeros((2, 2))]), np.vstack([qT, np.zeros((2, 2))]), 1.3
        ),
        1.3,
    )
    q = expansion.jet(t, np.array([[0.05, -0.02, 0.01], [0.0, 0.03, 0.0]]), 0)[0]
    start, end, order = rest_end_values(t, q, m=3, order=2)
    assert np.max(np.abs(start - q0)) < 1e-12 and np.max(np.abs(end - qT)) < 1e-12
    assert order == 2
    errors, ends = [], []
    for seed in range(40):
        noisy = q + 0.003 * np.random.default_rng(seed).standard_normal(q.shape)
        start, end, _ = rest_end_values(t, noisy, m=3)
        errors += [*(start - q0), *(end - qT)]
        ends += [*(noisy[:, 0] - q0), *(noisy[:, -1] - qT)]
    rms, rms_ends = np.sqrt(np.mean(np.square(errors))), np.sqrt(np.mean(np.square(ends)))
    assert rms_ends == pytest.approx(0.003, rel=0.2)
    assert rms < 0.5 * rms_ends, (rms, rms_ends)
    with pytest.raises(SampleError, match="too few samples"):
        rest_end_values(t[:5], q[:, :5], m=3, order=2)
