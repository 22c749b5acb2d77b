"""Verdicts that see the integrand, tolerances relative to the amplitude, a readable E_max.

References are computed here independently: the bump Lagrangians ``q'^2 + a g(t) q^2``
(g a narrow Gaussian) by SciPy's DOP853 on three pieces that resolve the bump, the
oscillator by its closed form.
"""

from __future__ import annotations

import io
import math
import re
from contextlib import redirect_stdout

import numpy as np
import pytest
from conftest import EXAMPLES
from scipy.integrate import solve_ivp

from solver import JetSymbols, compile_lagrangian, solve_spec
from solver.reproduce import reproduce

#: Table 1 of the paper, multiple-shooting E_max for m = 1, 2, 3.
TABLE1_SHOOTING_EMAX = {1: 6.3e-14, 2: 3.8e-12, 3: 1.5e-8}


def _free(text: str, q0: float, qf: float, duration: float, **solver) -> dict:
    return {
        "model": {"type": "free", "coordinates": 1},
        "cost": {"type": "expression", "lagrangian": text, "m": 1},
        "duration": duration,
        "boundary": {"type": "discrete", "start": {"q": [q0]}, "end": {"q": [qf]}},
        "solver": solver,
    }


def _bump(a: float, center: float, width: float) -> str:
    return f"dq1**2 + {a}*exp(-((t-{center})/{width})**2)*q1**2"


def _bump_cost(a: float, center: float, width: float) -> float:
    """C of q'^2 + a g q^2, q(0) = 0, q(1) = 1: u'' = a g u, u(0) = 0, u'(0) = 1 and
    q = u / u(1), so C = [q q']_0^1 = u'(1) / u(1)."""

    def rhs(t, y):
        return [y[1], a * math.exp(-(((t - center) / width) ** 2)) * y[0]]

    y = np.array([0.0, 1.0])
    for lo, hi in (
        (0.0, center - 12 * width),
        (center - 12 * width, center + 12 * width),
        (center + 12 * width, 1.0),
    ):
        y = solve_ivp(rhs, (lo, hi), y, method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
    return float(y[1] / y[0])


def test_explicit_time_dependence_is_known() -> None:
    jet = JetSymbols(1, 1)
    assert not compile_lagrangian(jet.q[1][0] ** 2, jet, 1).explicit_time
    assert compile_lagrangian(jet.q[1][0] ** 2 * (1 + jet.t), jet, 1).explicit_time


def test_a_bump_between_the_samples_is_no_confident_success() -> None:
    """Every sample point of 4 intervals misses the bump: C = 1.0 was called a minimum."""
    exact = _bump_cost(20000, 0.5137, 0.0002)
    assert exact == pytest.approx(1.67528483306, abs=1e-10)
    result = solve_spec(_free(_bump(20000, 0.5137, 0.0002), 0.0, 1.0, 1.0, intervals=4))
    assert abs(result["cost"] - 1.0) > 0.5  # the bump was seen
    if result["success"]:
        assert abs(result["cost"] - exact) < 1e-8
    else:
        assert result["status"] == "too_coarse" and "integration is too coarse" in result["message"]


def test_strictly_convex_bump_is_a_minimum_at_default_options() -> None:
    exact = _bump_cost(9000, 0.3725, 0.0005)
    result = solve_spec(_free(_bump(9000, 0.3725, 0.0005), 0.0, 1.0, 1.0))
    assert result["success"] and result["status"] == "converged", result["message"]
    assert result["certificate"]["verdict"] == "minimum"
    assert result["cost"] == pytest.approx(exact, rel=1e-10)
    po = result["stages"]["paramopt"]
    # the optimizer's quadrature misses the bump; its error estimate says so
    assert po["quadrature_error"] > 1e-3


def test_large_amplitude_oscillator_meets_a_relative_tolerance() -> None:
    """q(0) = 0, q(T) = 3e3 just before the conjugate point pi/3: q = A sin(3t)/sin(3T)
    reaches 1e7, and C = A^2 k cot(kT)."""
    A, k, T = 3e3, 3.0, math.pi / 3 - 1e-4
    exact = A**2 * k / math.tan(k * T)
    result = solve_spec(_free("dq1**2 - 9*q1**2", 0.0, A, T))
    assert result["success"] and result["status"] == "converged", result["message"]
    assert result["cost"] == pytest.approx(exact, rel=1e-9)  # -9.0e10
    assert result["certificate"]["verdict"] == "minimum"
    sh = result["stages"]["shooting"]
    assert sh["integration_error"] > 1e-10  # rejected by the absolute tolerance of old
    assert sh["integration_error"] <= 1e-10 * (A / math.sin(k * T)) / (2 * math.pi)


def test_emax_keys() -> None:
    result = solve_spec(_free("dq1**2 - 9*q1**2", 0.0, 1.0, 0.5))
    sh = result["stages"]["shooting"]
    assert result["emax"] == sh["emax"] == sh["emax_flow"] < 1e-12
    assert 0.0 < sh["relative_residual_floor"] and 0.0 < sh["relative_residual"] < 1e-3


@pytest.mark.slow
def test_reproduce_prints_table1_shooting_emax_of_the_paper() -> None:
    out = io.StringIO()
    with redirect_stdout(out):
        reproduce(EXAMPLES, only="msd-")
    text = out.getvalue()
    assert "E_max: eq. 58" in text and "relative residual:" in text
    for m, paper in TABLE1_SHOOTING_EMAX.items():
        row = re.search(rf"^\s+msd-m{m}\s+(.*)$", text, re.MULTILINE)
        assert row, text
        emax = float(row.group(1).split()[4])  # N, C, E_max, C, E_max
        assert paper / 100 <= emax <= paper * 100, (m, emax)
