"""Failure statuses of multiple shooting (eqs 43-45) and of the hybrid solve."""

from __future__ import annotations

import json
import time
import warnings

import numpy as np
from conftest import EXAMPLES

from solver import Status, build_problem, compile_lagrangian, solve
from solver.contract.spec import SolverOptions
from solver.formulation.problem import BoundaryKind
from solver.method.shooting import BoundaryConditions, multiple_shooting
from solver.support.control import Control


def _table1_m1():
    prob = build_problem(json.loads((EXAMPLES / "msd-m1.json").read_text()))
    lag = compile_lagrangian(prob.lagrangian, prob.jet, prob.m)
    bc = BoundaryConditions.build(
        BoundaryKind.DISCRETE, prob.m, prob.n, prob.boundary.start, prob.boundary.end
    )
    return prob, lag, bc


def test_degenerate_boundary_conditions_give_singular_jacobian() -> None:
    prob, lag, bc = _table1_m1()
    dim = 2 * prob.m * prob.n
    nodes = np.tile(np.concatenate([prob.boundary.start[0], [1.0, 1.0]]), (11, 1))
    blind = BoundaryConditions(np.zeros((dim, dim)), np.zeros((dim, dim)), np.ones(dim))
    res = multiple_shooting(lag, prob.duration, blind, nodes)
    assert res.status is Status.SINGULAR_JACOBIAN
    assert res.boundary_residual == 1.0 and res.iterations == 0


def test_wild_initial_guess_diverges_with_its_residuals() -> None:
    prob, lag, bc = _table1_m1()
    rng = np.random.default_rng(1)
    nodes = rng.normal(scale=50.0, size=(11, 2 * prob.m * prob.n))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = multiple_shooting(lag, prob.duration, bc, nodes, max_iter=30)
    # the flow from such states overflows: the Newton iteration stops at once, says so, and
    # still reports the residuals it has (the boundary residual is finite)
    assert res.status is Status.DIVERGED
    assert not np.isfinite(res.history[0]) and res.boundary_residual > 1.0


def test_time_limit_stops_the_shooting_stage() -> None:
    prob, lag, bc = _table1_m1()
    sol = solve(prob, SolverOptions(order_max=4, intervals=20, shooting=False))
    t = np.linspace(0.0, prob.duration, 21)
    guess = lag.canonical_from_jet(t, sol.trajectory.jet(t, 1)).T
    control = Control(deadline=time.monotonic())
    res = multiple_shooting(lag, prob.duration, bc, guess, control=control)
    assert res.status is Status.TIME_LIMIT and res.iterations == 0
    assert res.history[0] > 1e-10


def test_time_limit_stops_parameter_optimization_at_its_first_iteration() -> None:
    prob, _, _ = _table1_m1()
    sol = solve(prob, SolverOptions(order_max=4, intervals=20, time_limit=1e-9))
    assert sol.status is Status.TIME_LIMIT and not sol.success
    assert sol.shooting is None and sol.paramopt.iterations == 1


def test_converged_shooting_reports_small_defects() -> None:
    prob, lag, bc = _table1_m1()
    sol = solve(prob, SolverOptions(order_max=6, intervals=40))
    assert sol.status is Status.CONVERGED
    assert sol.shooting.defect <= 1e-10 and sol.shooting.boundary_residual <= 1e-10
    assert sol.shooting.history[-1] <= 1e-10 < sol.shooting.history[0]
