"""Inverse optimal control (solver.applications.inverse): synthetic subjects with known mixtures are
recovered by the residual (weak Euler-Lagrange) fit and by the bilevel d_AB fit."""

from __future__ import annotations

import numpy as np
import pytest

from solver.applications.inverse import (
    MixturePredictor,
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
from solver.expansion.projection import SampleError
from tests.fit_subjects import GEODESIC, HAND_JERK, JOINT_JERK, MCTC, specs, subject

TABLE1_MIX = [(0.8, HAND_JERK), (0.2, JOINT_JERK)]


@pytest.mark.slow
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


MCTC_MIX = [(0.5, MCTC), (0.5, HAND_JERK)]


@pytest.mark.slow
def test_residual_fit_recovers_mctc_and_hand_jerk():
    """0.5 MCTC + 0.5 msd(3) on the task of examples/mctc-h-T1-T2.json, 0.003 rad: a 0.05
    change of w moves the movement by only 0.001 rad RMS; the generalized least squares
    with the ends estimated recovers it (the unweighted residual with the end samples as
    boundary gave 0.44 / 0.56 here)."""
    t, q = subject("mctc-h-T1-T2", MCTC_MIX, noise=0.003)
    model, costs = specs("mctc-h-T1-T2", [MCTC, HAND_JERK])
    fit = residual_fit(model, costs, t, q, bootstrap=0)
    assert fit.raw_weights == pytest.approx([0.5, 0.5], abs=0.05)
    # the ends are estimated from all samples: closer to the true ends than the end samples
    t0, q0 = subject("mctc-h-T1-T2", MCTC_MIX, noise=0.0)
    assert np.abs(fit.movement.start - q0[:, 0]).max() < np.abs(q[:, 0] - q0[:, 0]).max()
    assert fit.movement.projection.order == 6  # GCV's order raised to 2 m
    # the residual (rad) is below the noise: the movement is explained
    assert 0 < fit.residual_norm < 0.003


def test_bilevel_fit_recovers_hand_and_joint_jerk_under_noise():
    t, q = subject("msd-m3", TABLE1_MIX, noise=0.003)
    model, costs = specs("msd-m3", [HAND_JERK, JOINT_JERK])
    predictor = MixturePredictor(model, costs, measure(t, q, 3))
    fit = bilevel_fit(predictor, 2, grid=3, tol=0.01, max_evals=8)
    assert fit.raw_weights == pytest.approx([0.8, 0.2], abs=0.05)
    assert [w for w, _ in fit.landscape] == [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]
    best_grid = min(d for _, d in fit.landscape)
    assert fit.distance <= best_grid
    assert fit.failed == []


def test_bilevel_fit_recovers_mctc_and_hand_jerk():
    """Subject (b) at 0.003 rad by d_AB alone, the inner solves by Newton within the
    expansion (MixturePredictor): the vertices, then Brent on [0, 1]."""
    t, q = subject("mctc-h-T1-T2", MCTC_MIX, noise=0.003)
    model, costs = specs("mctc-h-T1-T2", [MCTC, HAND_JERK])
    predictor = MixturePredictor(model, costs, measure(t, q, 3))
    fit = bilevel_fit(predictor, 2, grid=2, tol=1e-3, max_evals=12)
    assert fit.raw_weights == pytest.approx([0.5, 0.5], abs=0.05)
    assert fit.distance < min(d for _, d in fit.landscape)


def test_mixture_predictor_agrees_with_the_hybrid_solve():
    """The in-expansion optimum of 0.8 msd(3) + 0.2 joint jerk is the hybrid solve's (the
    subject without noise) to well below the noise of the tests."""
    t, q = subject("msd-m3", TABLE1_MIX, noise=0.0)
    model, costs = specs("msd-m3", [HAND_JERK, JOINT_JERK])
    predictor = MixturePredictor(model, costs, measure(t, q, 3))
    tp, qp = predictor.trajectory(np.array([0.8, 0.2]))
    predicted = np.array([np.interp(t, tp, row) for row in qp.T])
    assert np.abs(predicted - q).max() < 1e-4
    assert predictor(np.array([0.8, 0.2])) < 1e-4 < predictor(np.array([0.7, 0.3]))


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
        "type": "sum",
        "terms": [{"weight": 0.25, "cost": HAND_JERK}, {"weight": 0.75, "cost": JOINT_JERK}],
    }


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
    with pytest.raises(SampleError, match="too few samples"):
        residual_fit(model, costs, t[:8], q[:, :8], order=6)


THREE = [(0.0004, HAND_JERK), (0.0001, JOINT_JERK), (0.9995, GEODESIC)]


@pytest.mark.slow
def test_three_terms_with_the_geodesic_by_both_methods():
    """0.0004 msd(3) + 0.0001 joint jerk + 0.9995 geodesic (weighted term values on the
    solution 1.29, 0.53, 1.04: each matters), 0.003 rad: both methods recover each raw
    weight within 0.05 and, not to pass on the geodesic vertex alone, each share of effort
    (``weights``, the vertices' costs C*_k) within 0.05 too."""
    model, costs = specs("msd-m3", [c for _, c in THREE])
    truth = [w for w, _ in THREE]
    t, q = subject("msd-m3", THREE, noise=0.0)
    exact = residual_fit(model, costs, t, q, bootstrap=0)
    assert exact.raw_weights == pytest.approx(truth, rel=1e-4)
    t, q = subject("msd-m3", THREE, noise=0.003)
    noisy = residual_fit(model, costs, t, q, bootstrap=5)
    assert noisy.raw_weights == pytest.approx(truth, abs=0.05)
    assert noisy.tests == noisy.movement.projection.order + 1
    predictor = MixturePredictor(model, costs, measure(t, q, 3))
    fit = bilevel_fit(predictor, 3, grid=2, tol=1e-4, max_evals=12, start=noisy.raw_weights)
    assert fit.raw_weights == pytest.approx(truth, abs=0.05)
    min_costs = [
        predictor.funs[k](predictor.optimum(np.eye(3)[k]))[0] for k in range(3)
    ]  # C*_k: each term alone
    true_shares = effort_shares(truth, min_costs)
    assert min(true_shares) > 0.1  # every term has a real share of the effort
    assert effort_shares(noisy.raw_weights, min_costs) == pytest.approx(true_shares, abs=0.05)
    assert effort_shares(fit.raw_weights, min_costs) == pytest.approx(true_shares, abs=0.05)
