"""Integration error, a flow-independent E_max, time limits, validation, Newton stops."""

from __future__ import annotations

import copy
import json
import time
import warnings

import numpy as np
import pytest
from conftest import EXAMPLES
from test_coarse_grids import MCTC

from solver import Status, build_problem, solve, solve_spec, validate_spec
from solver.cli import main
from solver.contract.spec import LIMITS, SolverOptions
from solver.formulation.problem import BoundaryKind
from solver.method.hybrid import FlowTrajectory, NodeJetTrajectory, emax, relative_residual
from solver.method.integration_error import integration_error, refinement
from solver.method.shooting import BoundaryConditions, flow, multiple_shooting, rising_residual
from solver.support.control import Control


def _mctc(intervals: int, **solver) -> tuple:
    spec = copy.deepcopy(MCTC)
    spec["solver"] = {"order_max": 8, "intervals": intervals, **solver}
    prob = build_problem(spec)
    return prob, solve(prob, SolverOptions(**spec["solver"]))


@pytest.fixture(scope="module")
def fine():
    return _mctc(100)


def _shoot(prob, lag, intervals: int, substeps: int):
    """Converged discrete shooting solution on a given grid (no refinement)."""
    po = solve(prob, SolverOptions(order_max=8, intervals=intervals, shooting=False))
    t = np.linspace(0.0, prob.duration, intervals + 1)
    guess = lag.canonical_from_jet(t, po.trajectory.jet(t, 2 * prob.m - 1)).T
    bc = BoundaryConditions.build(
        BoundaryKind.DISCRETE, prob.m, prob.n, prob.boundary.start, prob.boundary.end
    )
    sh = multiple_shooting(lag, prob.duration, bc, guess, substeps=substeps)
    assert sh.status is Status.CONVERGED
    return t, bc, sh


# --- integration error --------------------------------------------------------------


def test_integration_error_estimates_the_error_of_a_coarse_grid(fine) -> None:
    prob, ref = fine
    t, bc, sh = _shoot(prob, ref.lagrangian, 2, 1)
    est = integration_error(ref.lagrangian, t, bc, sh.nodes, substeps=1, cost=sh.cost)
    true_q = np.max(np.abs(sh.nodes[:, : prob.n].T - ref.trajectory(t)))
    # the case: 2 intervals give max |dtheta| ~ 0.02 rad and a cost 3.5 % low
    assert 0.01 < true_q < 0.05
    assert true_q / 2 < est.q < 2 * true_q
    assert abs(sh.cost - ref.cost) / 2 < est.cost < 2 * abs(sh.cost - ref.cost)
    assert ref.shooting.integration_error < 1e-10 and ref.shooting.cost_error < 1e-10 * ref.cost


def test_coarse_grid_is_refined_to_the_fine_cost(fine) -> None:
    _, ref = fine
    _, sol = _mctc(2)
    assert sol.status is Status.CONVERGED
    assert sol.cost == pytest.approx(ref.cost, rel=1e-10)  # not 184.53 (3.5 % low)
    first = sol.shooting.refinements[0]
    assert (first["substeps"], first["intervals"]) == (1, 2)
    assert first["integration_error"] > 0.01 and first["cost_error"] > 1.0
    assert sol.shooting.substeps > 1 and sol.shooting.integration_error <= 1e-10


def test_too_coarse_when_the_grid_cannot_be_refined(monkeypatch) -> None:
    monkeypatch.setitem(LIMITS, "substeps", 2)
    monkeypatch.setitem(LIMITS, "intervals", 3)
    _, sol = _mctc(2)
    assert sol.status is Status.TOO_COARSE and not sol.success
    assert "integration is too coarse" in sol.message and "3 intervals x 2 substeps" in sol.message
    assert sol.certificate is None and sol.shooting.integration_error > 1e-6


def _grid(substeps: int, intervals: int) -> dict[str, int]:
    return {"substeps": substeps, "intervals": intervals, "max_substeps": 16, "max_intervals": 400}


def test_refinement_grows_substeps_then_intervals() -> None:
    assert refinement(1e-3, 1e-10, **_grid(1, 10)) == (10, 10)  # 1.25 * 1e7^(1/8) = 9.9
    assert refinement(1e-9, 1e-10, **_grid(16, 10)) == (16, 20)
    assert refinement(1e-9, 1e-10, **_grid(16, 400)) is None


# --- E_max on the node jets ------------------------------------------------------------


def _node_emax(prob, sol) -> float:
    """Eq. 58 on the solution's node jets (the numerator of its relative residual)."""
    tr = sol.trajectory
    return emax(
        sol.lagrangian,
        NodeJetTrajectory(sol.lagrangian, tr.times, tr.nodes, prob.boundary),
        sol.emax_times,
    )


def test_emax_rises_for_perturbed_nodes(fine) -> None:
    prob, sol = fine
    tr = sol.trajectory
    node = NodeJetTrajectory(sol.lagrangian, tr.times, tr.nodes, prob.boundary)
    assert (
        sol.shooting.relative_residual,
        sol.shooting.relative_residual_floor,
    ) == relative_residual(sol.lagrangian, node, tr, sol.emax_times)
    assert sol.emax == sol.shooting.emax == sol.emax_of(tr)  # eq. 58 on the shooting solution
    rng = np.random.default_rng(0)
    nodes = tr.nodes * (1.0 + 1e-3 * rng.standard_normal(tr.nodes.shape))
    perturbed = NodeJetTrajectory(sol.lagrangian, tr.times, nodes, prob.boundary)
    assert emax(sol.lagrangian, perturbed, sol.emax_times) > 1e3 * _node_emax(prob, sol)
    # the flow from the perturbed nodes satisfies eq. 2 in every interval: blind
    assert sol.emax_of(FlowTrajectory(sol.lagrangian, tr.times, nodes, 1)) < 1e-6


def test_emax_rises_for_a_flow_that_misses_its_end_conditions(fine) -> None:
    prob, sol = fine
    tr, lag = sol.trajectory, sol.lagrangian
    nodes = [tr.nodes[0] + np.r_[np.zeros(lag.m * lag.n), 1e-3 * np.ones(lag.m * lag.n)]]
    h = np.diff(tr.times)
    for k in range(len(h)):  # one continuous flow from a wrong initial momentum
        y, _, _, _ = flow(lag, tr.times[k : k + 1], h[k], nodes[-1][:, None], 1, False)
        nodes.append(y[:, 0])
    nodes = np.array(nodes)
    miss = np.max(np.abs(nodes[-1, : lag.m * lag.n] - prob.boundary.end.reshape(-1)))
    assert miss > 1e-3
    assert sol.emax_of(FlowTrajectory(lag, tr.times, nodes, 1)) < 1e-6  # the flow-based value
    wrong = NodeJetTrajectory(lag, tr.times, nodes, prob.boundary)
    assert emax(lag, wrong, sol.emax_times) > 1e3 * _node_emax(prob, sol)


def test_emax_rises_for_too_coarse_integration(fine) -> None:
    prob, sol = fine
    lag = sol.lagrangian
    t, _, sh = _shoot(prob, lag, 3, 1)  # the discrete solution of a 3-interval grid
    coarse = emax(lag, NodeJetTrajectory(lag, t, sh.nodes, prob.boundary), np.linspace(0, 1, 7))
    assert coarse > 1e3 * _node_emax(prob, sol)
    # while on its own flow E_max stays at round-off, as it did before
    assert emax(lag, FlowTrajectory(lag, t, sh.nodes, 1), np.linspace(0, 1, 7)) < 1e-6


# --- time limit and cancel -------------------------------------------------------------


def test_time_limit_during_parameter_optimization() -> None:
    spec = json.loads((EXAMPLES / "msd-m3.json").read_text())
    # the paper's successive BFGS: Newton can reach order 40 within the limit on a quiet machine
    spec["solver"] = {"order_max": 40, "time_limit": 0.5, "paramopt": "bfgs"}
    prob = build_problem(spec)
    solve(prob, SolverOptions(order_max=2, shooting=False))  # compile outside the measurement
    sol = solve(prob, SolverOptions(**spec["solver"]))
    assert sol.status is Status.TIME_LIMIT and not sol.success
    assert sol.seconds["total"] < 1.5 and sol.paramopt.order < 40


def test_cancel_is_polled_every_iteration() -> None:
    prob = build_problem(json.loads((EXAMPLES / "msd-m3.json").read_text()))
    calls = []

    def stop() -> bool:
        calls.append(1)
        return len(calls) > 3

    sol = solve(prob, SolverOptions(order_max=20), control=Control(should_stop=stop))
    assert (
        sol.status is Status.CANCELLED and sol.paramopt.iterations == 4 and sol.paramopt.order == 0
    )


def test_time_limit_bounds_redundancy_screening() -> None:
    spec = json.loads((EXAMPLES / "redundancy-1-2.json").read_text())
    # warm, the whole screening (29 solves) takes about 0.4 s here: limit it to 0.1 s
    spec["solver"] = dict(spec.get("solver", {}), time_limit=0.1)
    solve_spec({**spec, "solver": dict(spec["solver"], time_limit=0.01)})  # compile (numba) first
    started = time.monotonic()
    result = solve_spec(spec)
    assert result["status"] == "time_limit" and not result["success"]
    assert time.monotonic() - started < 1.0
    assert result["redundancy"]["evaluations"] < spec["boundary"]["redundancy"].get(
        "alpha_points", 36
    )


# --- validation ------------------------------------------------------------------------


def _msd_spec(q0, qf) -> dict:
    return {
        "model": {"type": "planar2"},
        "cost": {"type": "msd", "m": 3},
        "duration": 1.0,
        "boundary": {"type": "discrete", "start": {"q": q0}, "end": {"q": qf}},
    }


@pytest.mark.parametrize(
    "spec, field",
    [
        (_msd_spec([0.3, 0.0], [1.0, 1.0]), "boundary.start.q"),
        (_msd_spec([0.3, 1.0], [1.0, np.pi]), "boundary.end.q"),
        (
            {
                "model": {"type": "arm4"},
                "cost": {"type": "geodesic"},
                "duration": 1.0,
                "boundary": {
                    "type": "discrete",
                    "start": {"q": [0.0, 0.0, 0.0, 0.0]},
                    "end": {"q": [1.0, -0.3, 0.4, 0.8]},
                },
            },
            "boundary.start.q",
        ),
    ],
)
def test_singular_postures_are_refused_naming_the_field(tmp_path, capsys, spec, field) -> None:
    with pytest.raises(ValueError, match=f"^{field}: .* is singular"):
        validate_spec(spec)
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    assert main(["solve", str(path)]) == 2
    assert f"{field}: " in capsys.readouterr().err


def test_m1_rhythmic_is_refused_with_the_reason() -> None:
    spec = {
        "model": {"type": "planar2"},
        "cost": {"type": "geodesic"},
        "duration": 1.0,
        "boundary": {
            "type": "rhythmic",
            "start": {"q": [0.0, 1.0]},
            "end": {"q": [2 * np.pi, 1.0]},
        },
    }
    with pytest.raises(
        ValueError, match="^boundary.type: a rhythmic movement needs a cost with m >= 2"
    ):
        validate_spec(spec)


# --- Newton that knows when to stop -------------------------------------------------------


def test_rising_residual() -> None:
    assert rising_residual([1.0, 0.1, 0.2, 0.3]) == ""  # two rises
    assert rising_residual([1.0, 0.1, 0.2, 0.3, 0.4]).startswith(
        "the residual rose in 3 successive"
    )
    assert rising_residual([0.1, 0.2, 0.3, 0.4]).endswith("from 0.1 to 0.4 (best 0.1)")
    assert rising_residual([1.0, 0.1, 0.2, 0.1, 0.3]) == ""


def test_newton_stops_early_on_a_rising_residual(fine) -> None:
    prob, sol = fine
    lag = sol.lagrangian
    t = sol.trajectory.times[::10]
    guess = sol.trajectory.states(t).T
    bc = BoundaryConditions.build(
        BoundaryKind.DISCRETE, prob.m, prob.n, prob.boundary.start, prob.boundary.end
    )
    rng = np.random.default_rng(1)
    wild = guess + rng.standard_normal(guess.shape) * np.maximum(1.0, np.abs(guess))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = multiple_shooting(lag, prob.duration, bc, wild, substeps=1, max_iter=200)
    assert res.status is Status.DIVERGED and res.iterations < 10
    assert res.reason.startswith("the residual rose in 3 successive Newton steps")
    h = res.history
    assert len(h) == res.iterations + 1 and h[-1] > h[-2] > h[-3] > h[-4] >= min(h)
