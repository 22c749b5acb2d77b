"""Hand kinematics, speed, curvature and power law (eqs 81-83) of the analysis block."""

from __future__ import annotations

import numpy as np

from solver.analysis.kinematics import curvature, power_law, speed
from solver.contract.spec import ProblemSpec
from solver.formulation.models import planar2
from solver.pipeline import hand_kinematics

SPEC = ProblemSpec.model_validate(
    {
        "model": {"type": "planar2", "l1": 0.30, "l2": 0.32},
        "cost": {"type": "msd", "m": 3},
        "boundary": {"type": "discrete", "start": {"q": [0.0, 0.5]}, "end": {"q": [1.0, 1.0]}},
    }
)


def _q(t: np.ndarray) -> np.ndarray:
    return np.array([0.3 + 0.8 * np.sin(2.0 * t), 1.1 - 0.4 * t**2 + 0.2 * np.cos(3.0 * t)])


def test_hand_kinematics_is_the_chain_rule_of_forward_kinematics() -> None:
    t = np.linspace(0.0, 1.0, 7)
    q, dq = _q(t), np.array([1.6 * np.cos(2.0 * t), -0.8 * t - 0.6 * np.sin(3.0 * t)])
    ddq = np.array([-3.2 * np.sin(2.0 * t), -0.8 - 1.8 * np.cos(3.0 * t)])
    x, dx, ddx = hand_kinematics(SPEC, np.stack([q, dq, ddq]))
    h = 1e-4
    fk = lambda s: planar2.forward_kinematics(_q(s), SPEC.model)  # noqa: E731
    np.testing.assert_allclose(x, fk(t), atol=1e-14)
    np.testing.assert_allclose(dx, (fk(t + h) - fk(t - h)) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(ddx, (fk(t + h) - 2 * fk(t) + fk(t - h)) / h**2, atol=1e-5)


def test_ellipse_at_constant_angular_speed_follows_the_one_third_power_law() -> None:
    a, b = 0.15, 0.1
    phi = np.linspace(0.0, 2 * np.pi, 1000, endpoint=False)
    w = 2 * np.pi
    dx = np.array([-a * w * np.sin(phi), b * w * np.cos(phi)])
    ddx = np.array([-a * w**2 * np.cos(phi), -b * w**2 * np.sin(phi)])
    kappa = curvature(dx, ddx)
    np.testing.assert_allclose(
        kappa, a * b / (a**2 * np.sin(phi) ** 2 + b**2 * np.cos(phi) ** 2) ** 1.5
    )
    beta, gain = power_law(speed(dx), kappa)
    assert abs(beta - 1.0 / 3.0) < 1e-12
    assert abs(gain - w * (a * b) ** (1.0 / 3.0)) < 1e-12


def test_curvature_is_undefined_at_rest() -> None:
    k = curvature(np.zeros((2, 3)), np.ones((2, 3)))
    assert np.all(np.isnan(k))
