"""Inverse optimal control (solver.inverse): synthetic subjects with known mixtures are
recovered by the residual (weak Euler-Lagrange) fit and by the bilevel d_AB fit."""

from __future__ import annotations

import numpy as np
import pytest

from solver import solve_spec
from solver.inverse import (
    bilevel_fit,
    effort_shares,
    joint_rms,
    measure,
    mixture_cost,
    predicted_distance,
    residual_fit,
    simplex_grid,
    simplex_projection,
)
from solver.projection import SampleError
from tests.fit_subjects import GEODESIC, HAND_JERK, JOINT_JERK, MCTC, specs, subject, task

TABLE1_MIX = [(0.8, HAND_JERK), (0.2, JOINT_JERK)]


def test_residual_fit_is_exact_on_noise_free_samples():
    t, q = subject("msd-m3", TABLE1_MIX, noise=0.0)
    model, costs = specs("msd-m3", [HAND_JERK, JOINT_JERK])
    fit = residual_fit(model, costs, t, q, bootstrap=0)
    assert fit.raw_weights == pytest.approx([0.8, 0.2], abs=1e-3)
    assert fit.residual_norm < 1e-3


def test_residual_fit_recovers_hand_and_joint_jerk_under_noise():
    """0.8 msd(3) + 0.2 joint jerk, Table 1's arm and boundary, 120 of 1001 samples, 0.003
    rad noise: each raw weight within 0.05; the bootstrap spread covers the error."""
    t, q = subject("msd-m3", TABLE1_MIX, noise=0.003)
    model, costs = specs("msd-m3", [HAND_JERK, JOINT_JERK])
    fit = residual_fit(model, costs, t, q)
    assert fit.raw_weights == pytest.approx([0.8, 0.2], abs=0.05)
    assert sum(fit.raw_weights) == pytest.approx(1.0, abs=1e-12)
    assert 0 < fit.uncertainty[0] < 0.05
    assert fit.movement.projection.order_rule["rule"] == "gcv"
    # the projection of noisy samples leaves the noise: residual rms near 0.003 rad
    assert fit.movement.projection.rms_residual == pytest.approx(0.003, rel=0.3)


def test_residual_fit_recovers_mctc_and_hand_jerk():
    """0.5 MCTC + 0.5 msd(3) on the task of examples/mctc-h-T1-T2.json (noise 0.001 rad;
    at 0.003 rad the residual fit is biased, see the README)."""
    t, q = subject("mctc-h-T1-T2", [(0.5, MCTC), (0.5, HAND_JERK)], noise=0.001)
    model, costs = specs("mctc-h-T1-T2", [MCTC, HAND_JERK])
    fit = residual_fit(model, costs, t, q, bootstrap=0)
    assert fit.raw_weights == pytest.approx([0.5, 0.5], abs=0.05)


def _objective(task_name, terms, movement):
    def objective(w):
        spec = task(task_name)
        spec["cost"] = mixture_cost(terms, w)
        spec["output"] = {"samples": 401}
        result = solve_spec(spec)
        if not result["success"]:
            return None
        return predicted_distance(movement, result["trajectory"]["t"], result["trajectory"]["q"])
    return objective


def test_bilevel_fit_recovers_hand_and_joint_jerk_under_noise():
    t, q = subject("msd-m3", TABLE1_MIX, noise=0.003)
    movement = measure(t, q, 3)
    fit = bilevel_fit(_objective("msd-m3", [HAND_JERK, JOINT_JERK], movement), 2, grid=3,
                      tol=0.01, max_evals=8)
    assert fit.raw_weights == pytest.approx([0.8, 0.2], abs=0.05)
    assert [w for w, _ in fit.landscape] == [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]
    best_grid = min(d for _, d in fit.landscape)
    assert fit.distance <= best_grid
    assert fit.failed == []


def test_bilevel_fit_reports_failed_points_and_uses_the_rest():
    calls = []

    def objective(w):
        calls.append(w)
        return None if w[0] == 1.0 else float((w[0] - 0.3) ** 2)

    fit = bilevel_fit(objective, 2, grid=5, tol=1e-4)
    assert fit.failed == [[1.0, 0.0]]
    assert fit.raw_weights == pytest.approx([0.3, 0.7], abs=1e-3)


def test_simplex_grid_and_projection():
    grid = simplex_grid(3, 4)
    assert len(grid) == 10  # C(3 + 2, 2)
    assert all(np.all(w >= 0) and w.sum() == pytest.approx(1.0) for w in grid)
    assert simplex_projection(np.array([0.7, 0.7])) == pytest.approx([0.5, 0.5])
    assert simplex_projection(np.array([2.0, -1.0, 0.0])) == pytest.approx([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="grid"):
        simplex_grid(2, 1)


def test_effort_shares_and_mixture_cost():
    # raw weights 0.8 / 0.2 on costs of minimum 1 and 12: shares 0.8 / 2.4 of 3.2
    assert effort_shares([0.8, 0.2], [1.0, 12.0]) == pytest.approx([0.25, 0.75])
    assert mixture_cost([HAND_JERK, JOINT_JERK], [0.0, 1.0]) == JOINT_JERK
    assert mixture_cost([HAND_JERK, JOINT_JERK], [0.25, 0.75]) == {
        "type": "sum", "terms": [{"weight": 0.25, "cost": HAND_JERK},
                                 {"weight": 0.75, "cost": JOINT_JERK}]}


def test_joint_rms_of_the_measured_movement_itself_is_its_noise():
    t, q = subject("msd-m3", TABLE1_MIX, noise=0.0)
    movement = measure(t, q, 3)
    assert joint_rms(movement, t, q.T) == pytest.approx(0.0, abs=1e-15)
    assert predicted_distance(movement, t, q.T) == pytest.approx(0.0, abs=1e-9)


def test_bad_input_names_the_problem():
    model, costs = specs("msd-m3", [HAND_JERK, JOINT_JERK])
    t, q = subject("msd-m3", TABLE1_MIX, noise=0.0)
    with pytest.raises(ValueError, match="terms"):
        residual_fit(model, costs[:1], t, q)
    with pytest.raises(SampleError, match="strictly increasing"):
        residual_fit(model, costs, t[::-1], q)
    with pytest.raises(ValueError, match="tests"):
        residual_fit(model, costs, t, q, tests=0)


THREE = [(0.0004, HAND_JERK), (0.0001, JOINT_JERK), (0.9995, GEODESIC)]


def test_residual_fit_of_three_terms_with_the_geodesic():
    """0.0004 msd(3) + 0.0001 joint jerk + 0.9995 geodesic (weighted term values on the
    solution 1.29, 0.53, 1.04: each matters): exact without noise; at 0.003 rad each raw
    weight within 0.05 (the jerk terms' small raw weights are then biased low, see the
    README's failure modes)."""
    model, costs = specs("msd-m3", [c for _, c in THREE])
    t, q = subject("msd-m3", THREE, noise=0.0)
    exact = residual_fit(model, costs, t, q, bootstrap=0)
    assert exact.raw_weights == pytest.approx([w for w, _ in THREE], rel=1e-4)
    assert exact.tests == 2  # n L >= K: 2 coordinates x 2 test functions for 3 terms
    t, q = subject("msd-m3", THREE, noise=0.003)
    noisy = residual_fit(model, costs, t, q, bootstrap=10)
    assert noisy.raw_weights == pytest.approx([w for w, _ in THREE], abs=0.05)
