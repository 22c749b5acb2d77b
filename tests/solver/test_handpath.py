"""Hand-path features (solver.expansion.handpath): eq. 13 as an
integral, the chord frame, footnote 1."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from solver.analysis.kinematics import hand_path_coefficients
from solver.expansion.basis import JacobiBasis
from solver.expansion.handpath import chord_frame, paper_frame, path_coefficients
from solver.expansion.projection import SampleError, project_hand_path

ORDER = 8


def _w(lam: np.ndarray) -> np.ndarray:
    """A deviation that is not in the span of order 8 (so truncation matters)."""
    return 0.04 * np.sin(np.pi * lam) * np.exp(lam) + 0.01 * np.sin(5 * np.pi * lam)


def _eq13_by_quad(order: int) -> np.ndarray:
    """c_k = 2 int_0^1 w phi_k dlambda by adaptive quadrature (an independent method)."""
    basis = JacobiBasis(1, order)
    return np.array(
        [
            2
            * quad(
                lambda s, k=k: float(_w(np.array([s]))[0] * basis.matrix(np.array([s]))[0, k]),
                0,
                1,
                limit=200,
                epsabs=1e-14,
            )[0]
            for k in range(order + 1)
        ]
    )


def _path(samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A path along x at time-uniform samples, at rest at both ends (lambda = smoothstep):
    positions, velocities (d/dt) and times."""
    t = np.linspace(0.0, 1.0, samples)
    lam = 10 * t**3 - 15 * t**4 + 6 * t**5
    dlam = 30 * t**2 - 60 * t**3 + 30 * t**4
    x = np.vstack([0.1 + 0.3 * lam, 0.4 + 0.1 * lam + _w(lam)])
    h = 1e-7
    dw = (_w(lam + h) - _w(lam - h)) / (2 * h)
    dx = np.vstack([0.3 * dlam, (0.1 + dw) * dlam])
    return x, dx, t


def test_eq13_is_an_integral_not_a_fit_of_clustered_samples() -> None:
    reference = _eq13_by_quad(ORDER)
    x, dx, t = _path(20001)
    frame = paper_frame(x[:, 0], x[:, -1])
    polyline = path_coefficients(x, ORDER, frame)
    np.testing.assert_allclose(polyline, reference, atol=5e-9)
    # a least-squares fit on the same samples (clustered at the at-rest ends) is not eq. 13
    lam, w = frame.coordinates(x)
    fit, *_ = np.linalg.lstsq(JacobiBasis(1, ORDER).matrix(lam), w, rcond=None)
    assert np.max(np.abs(fit - reference)) > 1e-5
    # computed movements: 101 samples with velocities, cubic Hermite in time
    x, dx, t = _path(101)
    hermite = path_coefficients(x, ORDER, frame, t=t, velocities=dx)
    np.testing.assert_allclose(hermite, reference, atol=2e-7)
    assert np.max(np.abs(path_coefficients(x, ORDER, frame) - reference)) > 1e-6
    # orthogonality (eq. 12): the leading coefficients do not depend on the order
    np.testing.assert_allclose(
        path_coefficients(x, 20, frame)[: ORDER + 1],
        path_coefficients(x, ORDER, frame),
        atol=1e-15,
    )


def test_chord_frame_is_invariant_under_rotations_and_translations() -> None:
    x, _, _ = _path(401)
    out = hand_path_coefficients(x, ORDER, frame="chord")
    angle = 0.7
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    moved = rot @ x + np.array([[0.05], [-0.2]])
    again = hand_path_coefficients(moved, ORDER, frame="chord")
    np.testing.assert_allclose(again["coefficients"], out["coefficients"], atol=1e-14)
    assert again["length"] == pytest.approx(np.hypot(0.3, 0.1))
    xy_form = hand_path_coefficients(moved, ORDER)["coefficients"]
    assert np.max(np.abs(np.subtract(xy_form, out["coefficients"]))) > 1e-3


def test_chord_frame_needs_no_monotone_lambda() -> None:
    """Jitter along the chord near the at-rest ends makes lambda step back; the line
    integral cancels the back-and-forth, so the coefficients move by about w' times the
    jitter (1e-3 m here) only, while the 'xy' form refuses the samples."""
    x, _, _ = _path(201)
    clean = path_coefficients(x, ORDER, chord_frame(x[:, 0], x[:, -1]))
    frame = chord_frame(x[:, 0], x[:, -1])
    along = (x[:, -1] - x[:, 0]) / frame.length
    jitter = np.zeros(x.shape[1])
    rest = np.r_[1:20, x.shape[1] - 20 : x.shape[1] - 1]
    jitter[rest] = np.random.default_rng(3).normal(scale=1e-3, size=rest.size)
    noisy = x + along[:, None] * jitter
    lam, _ = frame.coordinates(noisy)
    assert np.any(np.diff(lam) < 0)
    projected = project_hand_path(*noisy, order=ORDER)
    assert projected.kind == "hand_chord"
    np.testing.assert_allclose(projected.values[0], clean, atol=1e-5)  # jitter: 1e-3
    with pytest.raises(SampleError, match="strictly monotone in the 'xy' frame"):
        project_hand_path(*noisy, order=ORDER, frame="xy")


def test_footnote1_interchanges_the_axes_only_when_x0_equals_xf() -> None:
    assert paper_frame([0.0, 0.3], [0.2, 0.6]).abscissa == "x"  # |dy| > |dx|: still x
    assert paper_frame([0.0, 0.3], [0.0, 0.6]).abscissa == "y"
    assert paper_frame([5.55e-17, 0.3], [0.0, 0.6]).abscissa == "y"  # rounding of FK
    with pytest.raises(ValueError, match="same point"):
        chord_frame([0.1, 0.2], [0.1, 0.2])


def test_signatures_of_the_two_forms_differ() -> None:
    x, _, _ = _path(101)
    chord = project_hand_path(*x, order=10)
    paper = project_hand_path(*x, order=10, frame="xy")
    assert paper.signature == "jacobi/m1/N10/n1/v1" and paper.kind == "hand_path"
    assert chord.signature == "jacobi/m1/N10/n1/v1/chord" and chord.kind == "hand_chord"
    assert chord.as_dict()["frame"]["frame"] == "chord" and paper.abscissa == "x"
