"""Analyses of a computed movement: speed, curvature, power law, hand-path features.

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
"""

from __future__ import annotations

import numpy as np

from .basis import JacobiBasis

__all__ = ["speed", "curvature", "power_law", "hand_path_coefficients"]


def speed(dx: np.ndarray) -> np.ndarray:
    """Hand speed ``v = sqrt(x'^2 + y'^2)`` (eq. 81); ``dx`` shape (dim, K) -> (K,)."""
    return np.sqrt(np.sum(dx**2, axis=0))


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


def hand_path_coefficients(x: np.ndarray, order: int = 10) -> dict:
    """Hand path ``y(x)`` expanded in the m = 1 scheme (eq. 72), for d_AB (eq. 73).

    Parameters
    ----------
    x : ndarray, shape (2, K)
        Hand positions along the movement, K >= order + 2, monotone in the abscissa.
    order : int
        Expansion order N.

    Returns
    -------
    dict
        ``{"abscissa": "x" | "y", "order": N, "coefficients": [c_0 .. c_N]}``. When
        ``x_0 = x_f`` the axes are interchanged (footnote 1).

    Notes
    -----
    ``lambda = (x - x_0)/(x_f - x_0)``; ``y(lambda) = y_0 + (y_f - y_0) lambda + sum c_k
    phi_k^(1)(lambda)``; the coefficients are a least-squares fit on the samples, which for
    a densely sampled smooth path equals the projection eq. 13. A straight path is the null
    vector.
    """
    span = np.abs(x[:, -1] - x[:, 0])
    a = 0 if span[0] >= span[1] else 1
    u, w = x[a], x[1 - a]
    lam = (u - u[0]) / (u[-1] - u[0])
    resid = w - (w[0] + (w[-1] - w[0]) * lam)
    inside = (lam > 0) & (lam < 1)
    basis = JacobiBasis(1, order)
    coef, *_ = np.linalg.lstsq(basis.matrix(lam[inside], 0), resid[inside], rcond=None)
    return {"abscissa": "xy"[a], "order": order, "coefficients": coef.tolist()}
