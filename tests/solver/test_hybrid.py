"""The hybrid method on the test problems of sec. 2.4 (Table 1), with analytic answers,
and every termination status of :func:`solver.method.hybrid.solve`."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import EXAMPLES, THETA0, THETAF, analytic_jet, analytic_theta, exact_cost, table1_spec

from solver import Boundary, JetSymbols, Problem, Status, build_problem, solve
from solver.contract.spec import SolverOptions
from solver.contract.status import MESSAGES, Stage
from solver.method.hybrid import Trajectory, final_status
from solver.support.control import Control

#: Per-m options: small enough for the time budget, fine enough for the accuracy checks
#: (the shooting integration error is ~h^8: m = 1 needs h = T/100 for 1e-9 in theta).
OPTIONS = {
    1: dict(order_max=6, intervals=100),
    2: dict(order_max=8, intervals=60),
    3: dict(order_max=12, intervals=60),
    4: dict(order_max=20, intervals=100),
}
#: max |theta - theta*| bound (the brief's 1e-9 for every m).
THETA_TOL = {1: 1e-9, 2: 1e-9, 3: 1e-9, 4: 1e-9}


@pytest.fixture(scope="module", params=[1, 2, 3, 4], ids=lambda m: f"m{m}")
def table1(request):
    m = request.param
    spec = table1_spec(m, **OPTIONS[m])
    sol = solve(build_problem(spec), SolverOptions(**OPTIONS[m]))
    return m, sol


def test_examples_are_table1() -> None:
    for m in (1, 2, 3):
        spec = json.loads((EXAMPLES / f"msd-m{m}.json").read_text())
        assert spec["cost"] == {"type": "msd", "m": m}
        assert spec["model"] == {"type": "planar2", "l1": 0.30, "l2": 0.32}
        assert spec["duration"] == 1.0
        assert spec["boundary"]["start"]["q"] == pytest.approx(list(THETA0), abs=1e-15)
        assert spec["boundary"]["end"]["q"] == pytest.approx(list(THETAF), abs=1e-15)


def test_exact_costs_printed_in_table1() -> None:
    """C*_1 = 1.10644, C*_2 = 13.2773, C*_3 = 796.636 (DESIGN section 6: not 796.646)."""
    assert round(exact_cost(1), 5) == 1.10644
    assert round(exact_cost(2), 4) == 13.2773
    assert round(exact_cost(3), 3) == 796.636
    assert exact_cost(3) / exact_cost(1) == pytest.approx(720.0, rel=1e-14)
    assert exact_cost(4) / exact_cost(1) == pytest.approx(100800.0, rel=1e-14)


def test_converged_with_exact_cost(table1) -> None:
    m, sol = table1
    assert sol.status is Status.CONVERGED and sol.success, sol.message
    assert sol.cost == pytest.approx(exact_cost(m), rel=1e-6)
    assert sol.shooting.cost == sol.cost
    assert sol.shooting.defect < 1e-9


def test_shooting_emax_small_and_paramopt_emax_large(table1) -> None:
    m, sol = table1
    # on the flow itself E vanishes to round-off (kept as emax_flow) ...
    if m <= 3:
        assert sol.shooting.emax_flow <= 1e-8
    else:
        # for m = 4 the terms of E are ~1e12: even theta* rounded to double has E ~ 1e-4
        t = np.linspace(0, 1, 11)
        floor = np.max(np.sum(np.abs(sol.lagrangian.residual(t, analytic_jet(t, 4, 8))), axis=0))
        assert sol.shooting.emax_flow <= 10 * floor
    # ... it is the reported E_max (eq. 58 on the shooting solution, Table 1); the node jets'
    # relative residual is independent of the flow: a converged solution sits at its floor
    assert sol.emax == sol.shooting.emax == sol.shooting.emax_flow
    sh = sol.shooting
    assert sh.relative_residual_floor / 10 < sh.relative_residual < 10 * sh.relative_residual_floor
    assert sol.paramopt.emax >= 1e2 * sol.emax
    assert sol.paramopt.cost >= sol.cost * (1 - 1e-9)


def test_trajectory_matches_analytic_joint_solution(table1) -> None:
    m, sol = table1
    t = np.linspace(0.0, 1.0, 1001)
    err = np.max(np.abs(sol.trajectory(t) - analytic_theta(t, m)))
    assert err <= THETA_TOL[m]


class _Perturbed(Trajectory):
    """q(t) + d psi(t), psi = sin(pi t / T)^4 = 3/8 - cos(2 pi t/T)/2 + cos(4 pi t/T)/8."""

    def __init__(self, base: Trajectory, duration: float, d: float) -> None:
        self.base, self.T, self.d = base, duration, d

    def jet(self, t, upto):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = self.base.jet(t, upto).copy()
        for r in range(upto + 1):
            psi = 0.0
            for k, a in ((0, 3 / 8), (2, -1 / 2), (4, 1 / 8)):
                w = k * np.pi / self.T
                psi = psi + a * w**r * np.cos(w * t + r * np.pi / 2)
            out[r] += self.d * psi
        return out


def test_emax_detects_a_perturbed_trajectory(table1) -> None:
    m, sol = table1
    pert = _Perturbed(sol.trajectory, sol.problem.duration, 1e-6)
    # psi is exact: with d = 0 the wrapper reproduces the solution's E_max
    assert _Perturbed(sol.trajectory, 1.0, 0.0).jet(np.array([0.3]), 2 * m) == pytest.approx(
        sol.trajectory.jet(np.array([0.3]), 2 * m)
    )
    assert sol.emax_of(pert) >= 1e3 * sol.shooting.emax_flow
    assert sol.emax_of(sol.trajectory) == pytest.approx(
        sol.shooting.emax_flow, rel=1e-12, abs=1e-300
    )


# --- statuses --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def m1_problem():
    return build_problem(table1_spec(1, order_max=3, intervals=20))


def test_max_iterations(m1_problem) -> None:
    sol = solve(m1_problem, SolverOptions(order_max=3, intervals=20, newton_max_iter=1, tol=1e-15))
    assert sol.status is Status.MAX_ITERATIONS and not sol.success
    assert sol.message == "not converged: multiple shooting reached its Newton iteration limit"
    assert sol.shooting.iterations == 1
    hist = sol.shooting.history
    assert len(hist) == 2 and hist[1] < hist[0] and hist[1] > 1e-15


def test_cancelled(m1_problem) -> None:
    calls = []

    def stop() -> bool:
        calls.append(1)
        return True

    options = SolverOptions(order_max=3, intervals=20)
    sol = solve(m1_problem, options, control=Control(should_stop=stop))
    assert calls
    assert sol.status is Status.CANCELLED and not sol.success
    assert sol.shooting is None
    assert sol.message == "cancelled before convergence"


def test_paramopt_only(m1_problem) -> None:
    sol = solve(m1_problem, SolverOptions(order_max=3, intervals=20, shooting=False))
    assert sol.status is Status.PARAMOPT_ONLY and not sol.success
    assert sol.shooting is None
    assert sol.cost == sol.paramopt.cost
    assert sol.cost >= exact_cost(1) * (1 - 1e-9)
    assert sol.emax == sol.paramopt.emax and sol.emax > 1e-3


def _one_coordinate_problem(expr_of, n: int) -> Problem:
    jet = JetSymbols(n, 2)
    start = np.zeros((1, n))
    end = np.ones((1, n))
    return Problem(expr_of(jet), jet, 1, 1.0, Boundary.discrete(start, end), "bad")


def test_not_quadratic_raises() -> None:
    problem = _one_coordinate_problem(lambda j: j.q[1][0] ** 4, 1)
    with pytest.raises(ValueError, match="not quadratic"):
        solve(problem, SolverOptions(order_max=2, intervals=4))


def test_singular_hessian_raises() -> None:
    problem = _one_coordinate_problem(lambda j: j.q[1][0] ** 2, 2)
    with pytest.raises(ValueError, match="singular"):
        solve(problem, SolverOptions(order_max=2, intervals=4))


def test_quadratic_one_dimensional_problem_is_exact() -> None:
    """F = q'^2 (m = 1): the minimizer is the straight line, cost (qf - q0)^2 / T."""
    jet = JetSymbols(1, 2)
    problem = Problem(jet.q[1][0] ** 2, jet, 1, 2.0, Boundary.discrete([[0.5]], [[2.0]]), "line")
    sol = solve(problem, SolverOptions(order_max=3, intervals=8))
    assert sol.success
    assert sol.cost == pytest.approx(1.5**2 / 2.0, rel=1e-12)
    t = np.linspace(0, 2, 11)
    np.testing.assert_allclose(sol.trajectory(t)[0], 0.5 + 0.75 * t, atol=1e-12)


def test_deterministic(m1_problem) -> None:
    opts = SolverOptions(order_max=3, intervals=20)
    a, b = solve(m1_problem, opts), solve(m1_problem, opts)
    assert a.cost == b.cost and a.emax == b.emax and a.status == b.status
    assert a.paramopt.cost == b.paramopt.cost
    np.testing.assert_array_equal(a.coefficients(6), b.coefficients(6))
    t = np.linspace(0, 1, 33)
    np.testing.assert_array_equal(a.trajectory(t), b.trajectory(t))


@pytest.mark.parametrize(
    ("shooting", "c_shoot", "c_param", "expected"),
    [
        ("converged", 796.636, 806.093, Status.CONVERGED),
        ("converged", 796.636, 796.636 * (1 + 1e-12), Status.CONVERGED),
        ("converged", 810.0, 806.093, Status.NOT_MINIMUM),
        ("max_iterations", 810.0, 806.093, Status.MAX_ITERATIONS),
        ("diverged", float("nan"), 806.093, Status.DIVERGED),
    ],
)
def test_final_status_flags_a_stationary_point_above_the_feasible_cost(
    shooting: str, c_shoot: float, c_param: float, expected: Status
) -> None:
    assert final_status(Status[shooting.upper()], c_shoot, c_param) is expected
    assert (
        MESSAGES[Stage.SOLVE][expected].startswith("the shooting solution is a stationary point")
    ) == (expected is Status.NOT_MINIMUM)
