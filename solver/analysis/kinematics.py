"""Analyses of a computed movement: speed, curvature, power law, hand-path features.

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np

from solver.expansion.handpath import Frame, path_coefficients, path_frame

__all__ = ["speed", "curvature", "power_law", "hand_path_coefficients"]


def speed(dx: np.ndarray) -> np.ndarray:
    """Hand speed ``v = sqrt(x'^2 + y'^2)`` (eq. 81); ``dx`` shape (dim, K) -> (K,)."""
    return cast("np.ndarray", np.sqrt(np.sum(dx**2, axis=0)))


def curvature(dx: np.ndarray, ddx: np.ndarray) -> np.ndarray:
    """Signed planar curvature ``(x' y'' - y' x'') / v^3`` (eq. 82); shapes (2, K) -> (K,).

    NaN where the hand is at rest (``v = 0``), where curvature is undefined.
    """
    v = speed(dx)
    out = np.full(v.shape, np.nan)
    moving = v > 0
    out[moving] = (dx[0] * ddx[1] - dx[1] * ddx[0])[moving] / v[moving] ** 3
    return out


def power_law(v: np.ndarray, kappa: np.ndarray) -> tuple[float, float]:
    """Fit ``v = g kappa^(-beta)`` (eq. 83): returns ``(beta, g)``.

    ``beta`` is minus the slope of the unweighted least-squares line of ``log v`` on
    ``log |kappa|`` (docs/design.md section 6); samples with zero curvature are left out.
    """
    keep = np.isfinite(kappa) & (np.abs(kappa) > 0) & (v > 0)
    slope, intercept = np.polyfit(np.log(np.abs(kappa[keep])), np.log(v[keep]), 1)
    return float(-slope), float(np.exp(intercept))


def hand_path_coefficients(
    x: np.ndarray,
    order: int = 10,
    *,
    frame: Frame = "xy",
    t: np.ndarray | None = None,
    dx: np.ndarray | None = None,
) -> dict[str, Any]:
    """Hand path expanded in the m = 1 scheme (eq. 72), for d_AB (eq. 73).

    Parameters
    ----------
    x : ndarray, shape (2, K)
        Hand positions along the movement, K >= 2.
    order : int
        Expansion order N.
    frame : "xy" or "chord"
        "xy": the paper's ``y(x)`` with ``lambda = (x - x_0)/(x_f - x_0)``, the axes
        interchanged only when ``x_0 = x_f`` (footnote 1); "chord": ``lambda`` along the
        start-to-end chord, the expanded function the deviation normal to it
        (:mod:`solver.expansion.handpath`).
    t, dx : ndarray, shapes (K,) and (2, K), optional
        Sample times and hand velocities (a computed movement): the path between samples
        is then the cubic Hermite interpolant instead of the polyline.

    Returns
    -------
    dict
        ``{"frame", "order": N, "coefficients": [c_0 .. c_N], "start", "end", "length"}``
        plus ``"abscissa": "x" | "y"`` in the "xy" frame.

    Notes
    -----
    ``c_k = 2 int_0^1 w(lambda) phi_k^(1)(lambda) dlambda`` (eq. 13 with m = 1) by
    Gauss-Legendre quadrature along the interpolant
    (:func:`solver.expansion.handpath.path_coefficients`),
    not a least-squares fit. A straight path is the null vector.
    """
    x = np.asarray(x, dtype=float)
    path = path_frame(frame, x[:, 0], x[:, -1])
    coef = path_coefficients(x, order, path, t=t, velocities=dx)
    return {**path.describe(), "order": order, "coefficients": coef.tolist()}
