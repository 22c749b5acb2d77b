"""Redundancy resolution at the final target (sec. 2.7.1):
solver.applications.redundancy.resolve."""

from __future__ import annotations

import copy
import functools

import numpy as np
import pytest

from solver.applications.redundancy import (
    Resolution,
    admissible_postures,
    resolve,
    screening_options,
    validate_redundancy,
)
from solver.contract.spec import ProblemSpec, SolverOptions
from solver.formulation.models import arm4
from solver.pipeline import redundancy_document
from solver.support.control import Control

THETA1 = [np.pi / 2, -np.pi / 4, np.pi / 4, np.pi / 12]  # Table 7 start configurations
THETA2 = [np.pi / 3, -np.pi / 12, np.pi / 8, np.pi / 4]
TARGET = arm4.forward_kinematics(np.array(THETA2)).tolist()


def _spec(hand=TARGET, *, gravity_weight=0.0, **redundancy) -> dict:
    return {
        "label": "pointing theta1 -> x(theta2)",
        "model": {"type": "arm4"},
        "cost": {"type": "geodesic", "gravity_weight": gravity_weight},
        "duration": 1.0,
        "boundary": {
            "type": "discrete",
            "start": {"q": THETA1},
            "end": {"hand": list(hand)},
            "redundancy": {"alpha_points": 12, "refine": 2, **redundancy},
        },
        "solver": {"order_max": 6, "intervals": 40, "tol": 1e-12},
    }


@functools.cache
def _resolved() -> Resolution:
    return resolve(_spec())


def test_optimal_cost_is_below_every_grid_cost():
    out = _resolved()
    result = redundancy_document(out)
    assert result.success, result.message
    costs = np.array([c for _, c in out.cost_vs_alpha])
    assert len(costs) == out.evaluations >= 12 * out.admissible_fraction
    assert np.all(np.isfinite(costs))
    assert result.cost <= costs.min() * (1.0 + 1e-9)
    assert np.all(result.cost <= costs * (1.0 + 1e-9))
    assert result.redundancy is not None and result.redundancy.alpha_star == out.alpha_star
    # alpha_star is the best evaluated angle, and refinement improved on the plain grid.
    alphas = np.array([a for a, _ in out.cost_vs_alpha])
    assert out.alpha_star == pytest.approx(alphas[np.argmin(costs)])
    grid = np.isclose(np.mod(alphas * 12 / (2 * np.pi) + 0.5, 1.0), 0.5, atol=1e-9)
    assert costs.min() < costs[grid].min()


def test_final_posture_reaches_the_target_and_is_admissible():
    out = _resolved()
    q_final = np.array(out.q_final)
    assert np.max(np.abs(arm4.forward_kinematics(q_final) - TARGET)) < 1e-9
    assert arm4.admissible(q_final)
    result = redundancy_document(out)
    assert np.allclose(result.boundary.end[0], q_final, atol=0, rtol=0)
    q_T = np.array(result.trajectory.q)[-1]
    assert np.max(np.abs(arm4.forward_kinematics(q_T) - TARGET)) < 1e-9
    assert np.allclose(np.array(result.trajectory.q)[0], THETA1, atol=1e-12)
    assert result.stages.shooting is not None and result.stages.shooting.emax_flow <= 1e-12
    assert result.certificate is not None and result.certificate.verdict == "minimum"


def test_free_final_posture_beats_the_prescribed_one():
    """theta2 itself reaches the target, so the optimum over the circle is no costlier."""
    from solver import solve_spec

    spec = _spec()
    del spec["boundary"]["redundancy"]
    spec["boundary"]["end"] = {"q": THETA2}
    fixed = solve_spec(spec)
    assert fixed.success
    assert _resolved().solution.cost <= fixed.cost


def test_grid_and_screening_options():
    opts = screening_options(SolverOptions(order_max=20, bfgs_max_iter=2000, time_limit=5.0))
    assert (opts.order_max, opts.shooting, opts.time_limit) == (6, False, None)
    q, ok = admissible_postures(
        np.array(TARGET),
        np.linspace(0, 2 * np.pi, 24, endpoint=False),
        arm4.TABLE6,
        -np.pi / 2,
        np.pi / 2,
    )
    assert q.shape == (4, 24) and ok.dtype == bool and 0 < ok.sum() < 24
    assert np.max(np.abs(arm4.forward_kinematics(q) - np.array(TARGET)[:, None])) < 1e-9


def test_accepts_a_problem_spec_and_reports_progress():
    events = []
    spec = ProblemSpec.model_validate(_spec(alpha_points=6, refine=0))
    out = resolve(spec, control=Control(progress=events.append))
    assert len(events) == out.evaluations == len(out.cost_vs_alpha)
    assert {e["stage"] for e in events} == {"redundancy"}


def test_cancel_stops_the_search():
    out = resolve(_spec(), control=Control(should_stop=lambda: True))
    assert out.cancelled and out.evaluations == 0
    result = redundancy_document(out)
    assert result.status == "cancelled" and not result.success


def test_validate_checks_without_solving():
    assert validate_redundancy(_spec()).boundary.redundancy.alpha_points == 12
    with pytest.raises(ValueError, match="not reachable"):
        validate_redundancy(_spec([0.0, 0.0, 1.0]))


@pytest.mark.parametrize("hand", [[0.0, 0.0, 1.0], [0.7, 0.0, 0.0], [0.0, 0.01, 0.0]])
def test_unreachable_target_is_rejected(hand):
    with pytest.raises(ValueError, match="not reachable"):
        resolve(_spec(hand))


def test_empty_admissible_range_is_rejected():
    with pytest.raises(ValueError, match="no admissible final posture"):
        resolve(_spec(zeta_ext=3.0, zeta_int=3.1))
    # The hand at full reach: the elbow is stretched (phi = 0), never admissible (eq. 115).
    with pytest.raises(ValueError, match="no admissible final posture"):
        resolve(_spec([0.0, 0.62, 0.0]))


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda s: s["boundary"].update(end={"q": THETA2}), "boundary.end.hand"),
        (lambda s: s["boundary"].update(start={"hand": TARGET}), "boundary.start.q"),
        (lambda s: s["boundary"].pop("redundancy"), "boundary"),
        (lambda s: s["boundary"]["redundancy"].update(zeta_ext=1.0, zeta_int=0.5), "zeta_ext"),
    ],
)
def test_not_a_redundancy_spec(edit, field):
    spec = copy.deepcopy(_spec())
    edit(spec)
    with pytest.raises(ValueError, match=field):
        resolve(spec)


def test_costs_not_defined_on_arm4_are_rejected():
    spec = _spec()
    spec["cost"] = {"type": "path_jerk"}
    with pytest.raises(ValueError, match="cost"):
        validate_redundancy(spec)


def test_other_models_are_rejected():
    spec = {
        "model": {"type": "planar2"},
        "cost": {"type": "msd", "m": 3},
        "boundary": {
            "type": "discrete",
            "start": {"q": [0.0, 0.5]},
            "end": {"hand": [0.1, 0.4]},
            "redundancy": {},
        },
    }
    with pytest.raises(ValueError, match="arm4"):
        resolve(spec)
