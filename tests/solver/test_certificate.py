"""Second-variation certificate (solver.method.certificate) on the oscillator F = q'^2 - k^2 q^2.

q(0) = 0, q(T) = 1: the stationary solution is sin(kt)/sin(kT) with cost k cot(kT); the
first point conjugate to 0 is pi/k. For T < pi/k it is the minimum; for T > pi/k the cost
is unbounded below (a variation sin(pi t/T) has negative second variation).
"""

from __future__ import annotations

import numpy as np
import pytest

from solver import Boundary, JetSymbols, Problem, Status, compile_lagrangian, solve, solve_spec
from solver.contract.spec import SolverOptions
from solver.expansion.basis import Expansion, JacobiBasis, boundary_polynomial
from solver.formulation.problem import BoundaryKind
from solver.method.certificate import certify
from solver.method.hybrid import FlowTrajectory
from solver.method.integration_error import integration_error
from solver.method.shooting import BoundaryConditions, multiple_shooting

K = 5.0


def _oscillator(duration: float) -> Problem:
    jet = JetSymbols(1, 1)
    lagrangian = jet.q[1][0] ** 2 - K**2 * jet.q[0][0] ** 2
    return Problem(
        lagrangian,
        jet,
        1,
        duration,
        Boundary.discrete([[0.0]], [[1.0]]),
        f"oscillator T={duration}",
    )


@pytest.mark.slow
def test_oscillator_below_the_conjugate_point_is_a_certified_minimum() -> None:
    sol = solve(_oscillator(0.5), SolverOptions(order_max=10, intervals=50))
    assert sol.status is Status.CONVERGED and sol.success, sol.message
    assert sol.cost == pytest.approx(K / np.tan(K * 0.5), rel=1e-10)  # k cot(kT) = -6.69324...
    cert = sol.certificate
    assert cert.verdict == "minimum"
    assert cert.legendre_holds and cert.legendre_min_eigenvalue == pytest.approx(2.0, rel=1e-12)
    assert not cert.conjugate_found and cert.conjugate_time is None
    assert cert.hessian_min_eigenvalue > 0 and cert.hessian_order == sol.paramopt.order
    assert cert.message.startswith("a strict local minimum") and cert.seconds < sol.seconds["total"]


def test_oscillator_beyond_the_conjugate_point_stops_parameter_optimization() -> None:
    sol = solve(_oscillator(1.0), SolverOptions(order_max=10, intervals=50))
    assert sol.status is Status.UNBOUNDED and not sol.success
    assert "unbounded below" in sol.message and "eigenvalue" in sol.message
    assert sol.shooting is None and sol.paramopt.iterations < 50
    # Newton stops at its first step on the indefinite Hessian, already below the stationary
    # value k cot(kT) = -1.479, and the message carries the cost found beyond it
    assert sol.cost < K / np.tan(K * 1.0) - 1.0
    assert "falls to" in sol.message


def test_oscillator_stationary_point_beyond_pi_over_k_has_its_conjugate_point() -> None:
    T, p = 1.0, 50
    prob = _oscillator(T)
    lag = compile_lagrangian(prob.lagrangian, prob.jet, prob.m)
    t = np.linspace(0.0, T, p + 1)
    exact = np.stack([np.sin(K * t), 2.0 * K * np.cos(K * t)]) / np.sin(K * T)  # (q, P = 2 q')
    bc = BoundaryConditions.build(
        BoundaryKind.DISCRETE, 1, 1, prob.boundary.start, prob.boundary.end
    )
    sh = multiple_shooting(lag, T, bc, (exact * 1.01).T, substeps=2)
    assert sh.status is Status.CONVERGED
    assert sh.cost == pytest.approx(K / np.tan(K * T), rel=1e-10)
    traj = FlowTrajectory(lag, t, sh.nodes, 2)
    err = integration_error(lag, t, bc, sh.nodes, substeps=2, cost=sh.cost)
    expansion = Expansion(
        JacobiBasis(1, 10), boundary_polynomial(prob.boundary.start, prob.boundary.end, T), T
    )
    cert = certify(lag, BoundaryKind.DISCRETE, traj, err.phi, expansion)
    assert cert.verdict == "not_minimum"
    assert cert.conjugate_found and cert.conjugate_time == pytest.approx(np.pi / K, abs=1e-9)
    assert cert.legendre_holds  # W = 2 everywhere: the Jacobi condition is what fails
    assert cert.hessian_min_eigenvalue < 0
    assert "conjugate point at t = 0.628318530" in cert.message


@pytest.mark.parametrize(
    "m, duration, start, end, integral",
    [
        (3, 0.8, [0.1, 0.35], [-0.2, 0.4], 720.0),  # int (s''')^2 of 10t^3 - 15t^4 + 6t^5
        (2, 1.3, [0.25, 0.2], [-0.1, 0.45], 12.0),  # int (s'')^2 of 3t^2 - 2t^3
    ],
)
@pytest.mark.slow
def test_held_out_msd_cases_are_certified_minima_at_the_analytic_cost(
    m, duration, start, end, integral
) -> None:
    """Other arm, durations and targets than Table 1: the hand moves on the straight line with
    the polynomial profile of the rest-to-rest MSD problem, C = integral |x_f - x_0|^2 /
    T^(2m-1)."""
    spec = {
        "model": {"type": "planar2", "l1": 0.33, "l2": 0.29},
        "cost": {"type": "msd", "m": m},
        "duration": duration,
        "boundary": {"type": "discrete", "start": {"hand": start}, "end": {"hand": end}},
        "solver": {"order_max": 12, "intervals": 60},
    }
    result = solve_spec(spec)
    exact = (
        integral * float(np.sum((np.array(end) - np.array(start)) ** 2)) / duration ** (2 * m - 1)
    )
    assert result["success"], result["message"]
    assert result["cost"] == pytest.approx(exact, rel=1e-9)
    assert result["certificate"]["verdict"] == "minimum"
    assert (
        result["certificate"]["legendre"]["holds"]
        and not result["certificate"]["conjugate_point"]["found"]
    )
