"""Planar hand paths in the m = 1 Jacobi basis: the paper's y(x) form and the chord frame.

Both forms write the path as the straight line from its start to its end plus a deviation
``w`` expanded in ``phi_k^(1)`` (eq. 10 with m = 1) of a parameter ``lambda`` that runs
from 0 at the start to 1 at the end::

    w(lambda) = sum_{k=0}^{N} c_k phi_k^(1)(lambda)                          (eq. 72)

- **"xy"**, the paper's form (eq. 72 and footnote 1): ``lambda = (x - x_0)/(x_f - x_0)``
  and ``w = y - y_0 - (y_f - y_0) lambda``; the axes are interchanged only when
  ``x_0 = x_f``. It is the form of ``analysis.hand_path`` and of Table 4. It is not
  invariant under rotations of the workspace, and it needs ``x`` monotone along the path.
- **"chord"**: with the chord ``p_f - p_0`` of length L, its unit vector ``e`` and the
  normal ``n`` (``e`` turned by +90 degrees), ``lambda = e . (p - p_0) / L`` and
  ``w = n . (p - p_0)`` (metres): the deviation normal to the chord, the same for a path
  rotated or translated in the plane. It is the form measured hand paths are compared in.

**Eq. 13 as an integral.** ``c_k = 2 int_0^1 w(lambda) phi_k(lambda) dlambda`` is
evaluated as the line integral ``2 int w(s) phi_k(lambda(s)) lambda'(s) ds`` along an
interpolant ``p(s)`` of the samples, taken in the order of the movement, by Gauss-Legendre
quadrature on every interval between samples: the piecewise-linear interpolant of measured
samples (the integrand is then a polynomial of degree N + 3 on each interval, integrated
exactly with ``ceil((N + 4)/2)`` nodes), or, when the velocities are known (computed
movements), the cubic Hermite interpolant in time (degree 3N + 11, ``ceil((3N + 12)/2)``
nodes). No least-squares fit is involved, so the clustering of time-uniform samples at the
at-rest ends does not bias the coefficients, and the leading coefficients do not depend
on the order N they are computed at (the basis is orthogonal, eq. 12).

**Why lambda is used as it is.** Near the at-rest ends any measurement noise makes
``lambda`` step back and forth, so ``w`` is not a function of ``lambda`` there and no
interpolant ``w(lambda)`` exists. The line integral needs none: on a stretch where the path
goes back and forth over the same ``lambda``, the contributions cancel (exactly for a path
that is a function ``w(lambda)``, to second order in the noise otherwise). A monotone
re-parameterisation by normalised arc length was rejected: noise adds its own length at
every sample, most of it where the hand rests, so the arc length of a noisy recording is
not the path's (at 0.5 % noise on 101 samples of an MCTC path it is about twice as long)
and ``w(s)`` would be distorted exactly where the path starts and ends. A least-squares fit
on the samples as they are was rejected because it is not eq. 13: it weights the samples
by where the clock put them (mostly at rest) instead of by ``dlambda``.

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from solver.expansion.basis import JacobiBasis, gauss_legendre

__all__ = ["Frame", "PathFrame", "paper_frame", "chord_frame", "path_frame", "path_coefficients"]

Frame = Literal["xy", "chord"]

#: ``x_0 = x_f`` of footnote 1 up to this fraction of ``|y_f - y_0|`` (rounding of the
#: forward kinematics of a computed movement).
SAME_X = 1e-9
#: Points of the quadrature evaluated at once (bounds the memory of long, high-order inputs).
_CHUNK = 200_000


@dataclass(frozen=True)
class PathFrame:
    """The affine map from hand positions to ``(lambda, w)``.

    ``lambda = along . (p - start)`` and ``w = across . (p - start) - rise * lambda``.

    Attributes
    ----------
    frame : "xy" or "chord"
    start, end : ndarray, shape (2,)
        The path's first and last positions.
    along, across : ndarray, shape (2,)
        Rows of the map; ``along . (end - start) = 1``.
    rise : float
        ``across . (end - start)``: the straight line's rise (0 in the chord frame).
    abscissa : "x", "y" or None
        The axis of ``lambda`` in the "xy" frame.
    """

    frame: Frame
    start: np.ndarray
    end: np.ndarray
    along: np.ndarray
    across: np.ndarray
    rise: float
    abscissa: str | None = None

    @property
    def length(self) -> float:
        """The chord length ``|p_f - p_0|`` (m)."""
        return float(np.hypot(*(self.end - self.start)))

    def coordinates(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lambda, w)`` of positions ``points`` of shape (2, K)."""
        rel = points - self.start[:, None]
        lam = self.along @ rel
        return lam, self.across @ rel - self.rise * lam

    def points(self, lam: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Positions of ``(lambda, w)``, shape (2, K): the inverse of :meth:`coordinates`
        (``start + lambda (end - start) + w across``, as ``along . across = 0``)."""
        return self.start[:, None] + np.outer(self.end - self.start, lam) + np.outer(self.across, w)

    def rates(self, velocities: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lambda', w')`` of velocities of shape (2, K) (the linear part of the map)."""
        dlam = self.along @ velocities
        return dlam, self.across @ velocities - self.rise * dlam

    def describe(self) -> dict[str, object]:
        """The frame for a result document: start, end, chord length, abscissa."""
        out: dict[str, object] = {
            "frame": self.frame,
            "start": self.start.tolist(),
            "end": self.end.tolist(),
            "length": self.length,
        }
        if self.abscissa is not None:
            out["abscissa"] = self.abscissa
        return out


def _ends(start: object, end: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start, end and chord as arrays; a ValueError if the path ends where it starts."""
    p0, pf = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    if not np.any(pf - p0):
        raise ValueError("the hand path starts and ends at the same point")
    return p0, pf, pf - p0


def paper_frame(start: object, end: object) -> PathFrame:
    """The frame of eq. 72: ``lambda`` along x, interchanged with y only when ``x_0 = x_f``
    (footnote 1; equality up to :data:`SAME_X` of ``|y_f - y_0|``). A ValueError when the
    path starts and ends at the same point.
    """
    p0, pf, delta = _ends(start, end)
    a = 1 if abs(delta[0]) <= SAME_X * abs(delta[1]) else 0
    along = np.zeros(2)
    along[a] = 1.0 / delta[a]
    across = np.zeros(2)
    across[1 - a] = 1.0
    return PathFrame("xy", p0, pf, along, across, float(delta[1 - a]), "xy"[a])


def chord_frame(start: object, end: object) -> PathFrame:
    """The rotation-invariant frame: ``lambda`` along the chord (normalised), ``w`` normal.
    A ValueError when the path starts and ends at the same point.
    """
    p0, pf, delta = _ends(start, end)
    length = float(np.hypot(*delta))
    e = delta / length
    return PathFrame("chord", p0, pf, e / length, np.array([-e[1], e[0]]), 0.0)


def path_frame(frame: Frame, start: object, end: object) -> PathFrame:
    """:func:`paper_frame` or :func:`chord_frame` by name."""
    if frame == "xy":
        return paper_frame(start, end)
    if frame == "chord":
        return chord_frame(start, end)
    raise ValueError(f"frame must be 'xy' or 'chord', got {frame!r}")


def _nodes(order: int, cubic: bool) -> tuple[np.ndarray, np.ndarray]:
    degree = 3 * order + 11 if cubic else order + 3
    return gauss_legendre(math.ceil((degree + 1) / 2))


def _hermite(
    points: np.ndarray, velocities: np.ndarray, t: np.ndarray, s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite positions and d/ds at fractions ``s`` of every interval; (2, K-1, G)."""
    h = np.diff(t)[None, :, None]
    p0, p1 = points[:, :-1, None], points[:, 1:, None]
    v0, v1 = velocities[:, :-1, None] * h, velocities[:, 1:, None] * h
    s2, s3 = s**2, s**3
    pos = (
        (2 * s3 - 3 * s2 + 1) * p0
        + (s3 - 2 * s2 + s) * v0
        + (-2 * s3 + 3 * s2) * p1
        + (s3 - s2) * v1
    )
    rate = (
        (6 * s2 - 6 * s) * p0
        + (3 * s2 - 4 * s + 1) * v0
        + (-6 * s2 + 6 * s) * p1
        + (3 * s2 - 2 * s) * v1
    )
    return pos, rate


def path_coefficients(
    points: np.ndarray,
    order: int,
    frame: PathFrame,
    *,
    t: np.ndarray | None = None,
    velocities: np.ndarray | None = None,
) -> np.ndarray:
    """``c_k = 2 int_0^1 w phi_k^(1) dlambda``, k = 0..N (eq. 13 with m = 1) along the path.

    Parameters
    ----------
    points : ndarray, shape (2, K)
        Hand positions in the order of the movement, K >= 2; ``lambda`` need not be
        monotone.
    order : int
        Expansion order N.
    frame : PathFrame
        :func:`paper_frame` or :func:`chord_frame`.
    t, velocities : ndarray, shapes (K,) and (2, K), optional
        Sample times and the hand's velocity there: the interpolant is then the cubic
        Hermite one in time instead of the polyline through the samples.

    Returns
    -------
    ndarray, shape (N + 1,)
    """
    basis = JacobiBasis(1, order)
    cubic = velocities is not None
    s, weights = _nodes(order, cubic)
    if velocities is not None:
        assert t is not None, "velocities need their times"
        pos, rate = _hermite(points, velocities, np.asarray(t, dtype=float), s)
        lam, w = frame.coordinates(pos.reshape(2, -1))
        dlam, _ = frame.rates(rate.reshape(2, -1))
        integrand_weight = (dlam.reshape(-1, s.size) * weights).ravel()
    else:
        lam0, w0 = frame.coordinates(points)
        step_lam, step_w = np.diff(lam0), np.diff(w0)
        lam = (lam0[:-1, None] + step_lam[:, None] * s).ravel()
        w = (w0[:-1, None] + step_w[:, None] * s).ravel()
        integrand_weight = (step_lam[:, None] * weights).ravel()
    out = np.zeros(basis.size)
    for i in range(0, lam.size, _CHUNK):
        part = slice(i, i + _CHUNK)
        out += (w[part] * integrand_weight[part]) @ basis.matrix(lam[part], 0)
    return 2.0 * out
