"""The Jacobi test counts conjugate points (solver.method.certificate.conjugate_points).

Oscillators F = |q'|^2 - q^T K q with q(0) = q(T) = 0: the stationary point is q = 0 and the
points conjugate to 0 are pi / sqrt(k_i) for every eigenvalue k_i of K (each with its
multiplicity). A sign test of det Phi_QP misses an even number of them between two nodes;
the count does not.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from solver import JetSymbols, compile_lagrangian, solve_spec
from solver.method.certificate import END_TOLERANCE, conjugate_points
from solver.method.dense_output import DenseFlow
from solver.method.shooting import flow

THIRD = math.pi / 3  # the conjugate point of k = 9


def _oscillator(text: str, n: int, duration: float, **solver) -> dict:
    zero = [0.0] * n
    return solve_spec(
        {
            "model": {"type": "free", "coordinates": n},
            "cost": {"type": "expression", "lagrangian": text, "m": 1},
            "duration": duration,
            "boundary": {"type": "discrete", "start": {"q": zero}, "end": {"q": zero}},
            "solver": solver,
        }
    )


def test_isotropic_oscillator_has_a_double_conjugate_point() -> None:
    T = 1.05
    # the analytic counterpart: dq = (sin(pi t/T), 0) has int (dq'^2 - 9 dq^2) dt
    # = (T/2) ((pi/T)^2 - 9) < 0 (and the same along q2)
    assert T / 2 * ((math.pi / T) ** 2 - 9.0) == pytest.approx(-0.025188, abs=1e-6)
    result = _oscillator("dq1**2 + dq2**2 - 9*q1**2 - 9*q2**2", 2, T, order_max=1)
    cert = result["certificate"]
    assert result["status"] == "not_minimum" and cert["verdict"] == "not_minimum"
    conj = cert["conjugate_point"]
    assert conj["found"] and conj["count"] == 2 and conj["multiplicities"] == [2]
    assert abs(conj["time"] - THIRD) < 1e-6
    assert "multiplicity 2" in cert["message"]


def test_near_isotropic_oscillator_reports_both_close_conjugate_points() -> None:
    """k = 9 and 9.018009: conjugate points 1.046151 and 1.047198 inside one node interval."""
    result = _oscillator("dq1**2 + dq2**2 - 9*q1**2 - 9.018009*q2**2", 2, 1.05, order_max=1)
    conj = result["certificate"]["conjugate_point"]
    assert result["status"] == "not_minimum"
    assert conj["count"] == 2 and conj["multiplicities"] == [1, 1]
    expected = [math.pi / math.sqrt(9.018009), THIRD]
    assert expected[1] - expected[0] < 1.05 / 100  # closer than two shooting nodes
    assert np.max(np.abs(np.array(conj["times"]) - expected)) < 1e-6


@pytest.mark.parametrize(
    "text, n",
    [("dq1**2 - 9*q1**2", 1), ("dq1**2 + dq2**2 - 9*q1**2 - 9*q2**2", 2)],
)
def test_just_beyond_the_conjugate_point_is_not_a_minimum(text, n) -> None:
    result = _oscillator(text, n, THIRD + 1e-6)
    assert result["status"] == "not_minimum"
    assert abs(result["certificate"]["conjugate_point"]["time"] - THIRD) < 1e-9


def test_conjugate_point_at_the_end_is_undetermined() -> None:
    result = _oscillator("dq1**2 - 9*q1**2", 1, THIRD, order_max=1)
    cert = result["certificate"]
    assert cert["verdict"] == "undetermined" and result["status"] == "converged"
    assert "the end t = T" in cert["message"] and "is a conjugate point" in cert["message"]
    assert abs(cert["conjugate_point"]["time"] - THIRD) < END_TOLERANCE * THIRD


def test_before_the_conjugate_point_is_a_minimum() -> None:
    result = _oscillator("dq1**2 + dq2**2 - 9*q1**2 - 9*q2**2", 2, 1.0, order_max=1)
    cert = result["certificate"]
    assert cert["verdict"] == "minimum" and cert["conjugate_point"]["count"] == 0


@pytest.mark.parametrize("intervals, substeps", [(100, 1), (20, 4)])
def test_clamped_beam_conjugate_points_of_a_fourth_order_problem(intervals, substeps) -> None:
    """m = 2, F = q''^2 - q^2, q and q' fixed at 0: conjugate points where cosh(x) cos(x) = 1."""
    jet = JetSymbols(1, 2)
    lag = compile_lagrangian(jet.q[2][0] ** 2 - jet.q[0][0] ** 2, jet, 2)
    T = 16.0
    t = np.linspace(0.0, T, intervals + 1)
    dense = DenseFlow(lag, t, np.zeros((intervals + 1, 4)), substeps)
    _, phi, _, _ = flow(lag, dense.t_old, dense.dt, dense.y_old, 1, True)
    found = conjugate_points(lag, dense.t_old, dense.dt, dense.y_old, phi, T)
    roots = [
        brentq(lambda x: math.cosh(x) * math.cos(x) - 1.0, a, b)
        for a, b in ((4.0, 5.0), (7.0, 8.5), (10.0, 11.5), (14.0, 14.5))
    ]
    assert found.multiplicities == (1, 1, 1, 1)
    assert np.max(np.abs(np.array(found.times) - roots)) < 1e-9
