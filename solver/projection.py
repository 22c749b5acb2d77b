"""Projection of measured trajectories onto the expansion bases (pure numpy).

Measured movements arrive as samples: times ``t_j`` (possibly irregular) and values
``q_i(t_j)`` per coordinate (possibly noisy), or a planar hand path as x-y samples. This
module turns them into the coefficient vectors of sec. 2.1 so that they can be compared
with computed movements by d_AB (eqs 22, 73).

- Discrete movements (eq. 5): the particular part is the boundary polynomial (Appendix A)
  through the sample end values (at rest: zero end derivatives unless given); the
  coefficients ``c_ik`` of ``phi_k^(m)`` (eq. 10) are the weighted least-squares fit of the
  remainder, with trapezoidal weights in ``tau`` so that on dense samples the fit is the
  projection of eq. 13 even for irregular sampling.
- Rhythmic movements (eq. 17): the particular part is ``q_0 + (q_f - q_0) tau`` from the
  first and last samples; the coefficients ``[a_1, b_1, ..., a_N, b_N]`` (eqs 18-20) are
  the same weighted least-squares fit on the Fourier functions.
- Hand paths (eq. 72): ``y(lambda)`` in the m = 1 scheme, the fit of
  :func:`solver.analysis.hand_path_coefficients` (the one stored for computed movements).

When no order is given it is chosen by the threshold rule of eq. 21: the smallest N such
that ``max_j |q_N(t_j) - q_{N+1}(t_j)| < threshold`` on the samples (default 1e-4 rad).

Every problem with the samples raises :class:`SampleError` (a ``ValueError``) whose message
says what is wrong (unsorted times, NaN, too few points for the order).

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .analysis import hand_path_coefficients
from .basis import LAYOUT_VERSION, FourierBasis, JacobiBasis, boundary_polynomial, signature

__all__ = [
    "SampleError",
    "Projection",
    "LAYOUT_VERSION",
    "DEFAULT_THRESHOLD",
    "DEFAULT_ORDER_MAX",
    "signature",
    "check_samples",
    "project_trajectory",
    "project_hand_path",
]

#: Threshold of the order rule of eq. 21, in the units of the samples (rad).
DEFAULT_THRESHOLD = 1e-4
#: Highest order tried by the threshold rule when none is given.
DEFAULT_ORDER_MAX = 20


class SampleError(ValueError):
    """Samples that cannot be projected; the message says why (the service answers 422)."""


@dataclass(frozen=True)
class Projection:
    """Coefficient vectors of sampled data.

    Attributes
    ----------
    basis : "jacobi" or "fourier"
    m : int
        Order of the Jacobi basis (1 for hand paths; the cost's m for joint trajectories;
        for Fourier, the m the stored movements were computed with, part of the signature).
    order : int
        Expansion order N.
    values : list of list of float
        One coefficient vector per coordinate (eq. 13 / eqs 18-19 layout).
    kind : "joint" or "hand_path"
    order_rule : dict
        How the order was found: ``{"given": true}`` or the threshold rule's
        ``{"threshold", "met", "change"}`` (``change`` is ``max |q_N - q_{N+1}|``).
    rms_residual : float
        Root-mean-square difference between the samples and the fitted expansion.
    """

    basis: str
    m: int
    order: int
    values: list[list[float]]
    kind: str = "joint"
    order_rule: dict = field(default_factory=dict)
    rms_residual: float = 0.0
    abscissa: str | None = None

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def signature(self) -> str:
        return signature(self.basis, self.m, self.order, self.n)

    @property
    def vector(self) -> list[float]:
        """The flat feature vector (coordinate-major)."""
        return [v for row in self.values for v in row]

    def as_dict(self) -> dict:
        """The shape of the result JSON's ``coefficients`` block plus the fit figures."""
        out = {
            "kind": self.kind,
            "basis": self.basis,
            "m": self.m,
            "order": self.order,
            "n": self.n,
            "signature": self.signature,
            "values": self.values,
            "order_rule": self.order_rule,
            "rms_residual": self.rms_residual,
        }
        if self.abscissa is not None:
            out["abscissa"] = self.abscissa
        return out


def check_samples(t: object, values: object) -> tuple[np.ndarray, np.ndarray]:
    """Validate samples: ``t`` shape (K,) strictly increasing, ``values`` shape (n, K), finite.

    Returns ``(t, values)`` as float arrays; raises :class:`SampleError` naming the problem.
    """
    try:
        t = np.asarray(t, dtype=float)
        q = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise SampleError(f"samples must be numbers: {exc}") from None
    if t.ndim != 1:
        raise SampleError(f"times must be a flat list, got shape {t.shape}")
    if q.ndim == 1:
        q = q[None, :]
    if q.ndim != 2:
        raise SampleError(f"values must be one list per coordinate, got shape {q.shape}")
    if q.shape[1] != t.size:
        raise SampleError(
            f"each coordinate needs one value per time: {t.size} times, "
            f"but values have {q.shape[1]} columns"
        )
    bad_t = np.flatnonzero(~np.isfinite(t))
    if bad_t.size:
        raise SampleError(f"times[{bad_t[0]}] is {t[bad_t[0]]} (not a finite number)")
    bad = np.argwhere(~np.isfinite(q))
    if bad.size:
        i, j = bad[0]
        raise SampleError(f"values[{i}][{j}] is {q[i, j]} (not a finite number)")
    steps = np.diff(t)
    if np.any(steps <= 0):
        j = int(np.flatnonzero(steps <= 0)[0])
        raise SampleError(
            f"times must be strictly increasing: times[{j + 1}] = {t[j + 1]:g} "
            f"<= times[{j}] = {t[j]:g}"
        )
    return t, q


def _trapezoid_weights(tau: np.ndarray) -> np.ndarray:
    """Trapezoidal quadrature weights of irregular nodes ``tau`` (sum = span)."""
    w = np.zeros_like(tau)
    d = np.diff(tau)
    w[:-1] += d / 2
    w[1:] += d / 2
    return w


def _fit(
    phi: np.ndarray, resid: np.ndarray, weights: np.ndarray
) -> np.ndarray:
    """Weighted least squares ``min sum_j w_j |resid_j - phi_j c|^2``; returns (n, size)."""
    s = np.sqrt(weights)[:, None]
    coef, *_ = np.linalg.lstsq(phi * s, resid.T * s, rcond=None)
    return coef.T


def _min_points(basis: str, order: int) -> int:
    """Samples needed for ``order``: the unknowns plus the two end samples."""
    return (order + 1 if basis == "jacobi" else 2 * order) + 2


def project_trajectory(
    t: object,
    values: object,
    *,
    basis: Literal["jacobi", "fourier"] = "jacobi",
    m: int = 3,
    order: int | None = None,
    duration: float | None = None,
    start_derivatives: object = None,
    end_derivatives: object = None,
    threshold: float = DEFAULT_THRESHOLD,
    order_max: int = DEFAULT_ORDER_MAX,
) -> Projection:
    """Coefficient vectors of sampled joint trajectories (eqs 5, 13; 17-20; order eq. 21).

    Parameters
    ----------
    t : array_like, shape (K,)
        Sample times, strictly increasing; the movement runs from ``t[0]`` to
        ``t[0] + duration``.
    values : array_like, shape (n, K)
        ``q_i(t_j)``, one row per coordinate.
    basis : "jacobi" (discrete, eq. 5) or "fourier" (rhythmic, eq. 17)
    m : int
        Order of the Jacobi basis (the cost's highest derivative); with ``fourier`` it only
        names the signature.
    order : int, optional
        Expansion order N; by the threshold rule of eq. 21 when omitted.
    duration : float, optional
        T; default ``t[-1] - t[0]``.
    start_derivatives, end_derivatives : array_like, shape (m - 1, n), optional
        ``q^(j)(0)``, ``q^(j)(T)`` for ``j = 1..m-1`` of the particular part (Appendix A);
        zero (at rest) when omitted.
    threshold : float
        Of the order rule (eq. 21), in the units of ``values``.
    order_max : int
        Highest order the rule tries (also limited by the number of samples).

    Raises
    ------
    SampleError
        Unsorted or non-finite samples, or too few for the order.
    """
    t, q = check_samples(t, values)
    n = q.shape[0]
    if basis not in ("jacobi", "fourier"):
        raise SampleError(f"basis must be 'jacobi' or 'fourier', got {basis!r}")
    if m < 1:
        raise SampleError(f"m must be at least 1, got {m}")
    T = float(t[-1] - t[0]) if duration is None else float(duration)
    if not np.isfinite(T) or T <= 0:
        raise SampleError(f"duration must be positive, got {T:g}")
    tau = (t - t[0]) / T
    if tau[-1] > 1.0 + 1e-9:
        raise SampleError(f"samples run past the duration: t[-1] - t[0] = {t[-1] - t[0]:g} > {T:g}")
    if order is not None and t.size < _min_points(basis, order):
        raise SampleError(
            f"too few samples for order {order}: {t.size} given, at least "
            f"{_min_points(basis, order)} needed"
        )
    if order is None and t.size < _min_points(basis, 0 if basis == "jacobi" else 1) + 1:
        raise SampleError(f"too few samples to choose an order: {t.size} given")

    if basis == "jacobi":
        rows = []
        for given, name in ((start_derivatives, "start"), (end_derivatives, "end")):
            d = np.zeros((m - 1, n)) if given is None else np.asarray(given, dtype=float)
            if d.shape != (m - 1, n):
                raise SampleError(
                    f"{name}_derivatives must have shape ({m - 1}, {n}), got {d.shape}"
                )
            rows.append(d)
        start = np.vstack([q[:, 0][None, :], rows[0]])
        end = np.vstack([q[:, -1][None, :], rows[1]])
        poly = boundary_polynomial(start, end, T)  # (2m, n), coefficients of tau^k
        particular = np.vander(tau, 2 * m, increasing=True) @ poly  # (K, n)
    else:
        particular = q[:, 0][None, :] + np.outer(tau, q[:, -1] - q[:, 0])
    resid = q - particular.T
    weights = _trapezoid_weights(tau)

    def make(order_: int) -> JacobiBasis | FourierBasis:
        return JacobiBasis(m, order_) if basis == "jacobi" else FourierBasis(order_)

    def fit(order_: int) -> tuple[np.ndarray, np.ndarray]:
        phi = make(order_).matrix(tau, 0)
        coef = _fit(phi, resid, weights)
        return coef, coef @ phi.T  # (n, size), fitted remainder (n, K)

    if order is not None:
        coef, fitted = fit(order)
        rule: dict = {"given": True}
    else:
        coef, fitted, rule = _threshold_rule(fit, basis, t.size, threshold, order_max)
        order = rule.pop("order")
    rms = float(np.sqrt(np.mean((resid - fitted) ** 2)))
    return Projection(basis, m, int(order), coef.tolist(), "joint", rule, rms)


def _threshold_rule(fit, basis: str, samples: int, threshold: float, order_max: int):
    """Eq. 21: the smallest N with ``max |q_N - q_{N+1}| < threshold`` on the samples.

    If no order up to ``order_max`` (or the largest the samples allow) meets it, the last
    order tried is returned with ``met = false``.
    """
    first = 0 if basis == "jacobi" else 1
    highest = first
    while highest + 1 <= order_max and _min_points(basis, highest + 1) <= samples:
        highest += 1
    coef, fitted = fit(first)
    change = float("inf")
    for order in range(first, highest):
        coef_next, fitted_next = fit(order + 1)
        change = float(np.max(np.abs(fitted - fitted_next)))
        if change < threshold:
            return coef, fitted, {"order": order, "threshold": threshold, "met": True,
                                  "change": change}
        coef, fitted = coef_next, fitted_next
    return coef, fitted, {"order": highest, "threshold": threshold, "met": False,
                          "change": None if change == float("inf") else change}


def project_hand_path(
    x: object,
    y: object,
    *,
    order: int | None = None,
    threshold: float = DEFAULT_THRESHOLD,
    order_max: int = DEFAULT_ORDER_MAX,
) -> Projection:
    """Coefficients of a planar hand path ``y(x)`` in the m = 1 scheme (eqs 72-73).

    Parameters
    ----------
    x, y : array_like, shape (K,)
        Hand positions in the order of the movement; the abscissa (x, or y when the path
        is steeper, footnote 1) must be strictly monotone.
    order : int, optional
        N; by the threshold rule of eq. 21 (in metres here) when omitted.

    Notes
    -----
    The fit is :func:`solver.analysis.hand_path_coefficients`, the same as for computed
    movements, so a sampled stored path projects onto its stored vector.
    """
    try:
        xy = np.asarray([x, y], dtype=float)
    except (TypeError, ValueError) as exc:
        raise SampleError(f"hand path samples must be two equal-length lists of numbers: {exc}") from None
    if xy.ndim != 2:
        raise SampleError("hand path samples must be two equal-length lists of numbers")
    bad = np.argwhere(~np.isfinite(xy))
    if bad.size:
        i, j = bad[0]
        raise SampleError(f"{'xy'[i]}[{j}] is {xy[i, j]} (not a finite number)")
    span = np.abs(xy[:, -1] - xy[:, 0])
    a = 0 if span[0] >= span[1] else 1
    if span[a] == 0:
        raise SampleError("the hand path starts and ends at the same point")
    steps = np.diff(xy[a]) * np.sign(xy[a, -1] - xy[a, 0])
    if np.any(steps <= 0):
        j = int(np.flatnonzero(steps <= 0)[0])
        raise SampleError(
            f"the abscissa {'xy'[a]} of the hand path must be strictly monotone: "
            f"{'xy'[a]}[{j + 1}] = {xy[a, j + 1]:g} does not move on from {xy[a, j]:g}"
        )
    samples = xy.shape[1]
    if order is not None and samples < order + 3:
        raise SampleError(
            f"too few samples for order {order}: {samples} given, at least {order + 3} needed"
        )
    u, w = xy[a], xy[1 - a]
    lam = (u - u[0]) / (u[-1] - u[0])
    resid = w - (w[0] + (w[-1] - w[0]) * lam)

    def fit(order_: int) -> tuple[np.ndarray, np.ndarray]:
        out = hand_path_coefficients(xy, order_)
        coef = np.asarray(out["coefficients"])[None, :]
        return coef, coef @ JacobiBasis(1, order_).matrix(lam, 0).T

    if order is not None:
        coef, fitted = fit(order)
        rule: dict = {"given": True}
    else:
        if samples < 4:
            raise SampleError(f"too few samples to choose an order: {samples} given")
        coef, fitted, rule = _threshold_rule(fit, "jacobi", samples, threshold, order_max)
        order = rule.pop("order")
    rms = float(np.sqrt(np.mean((resid - fitted[0]) ** 2)))
    return Projection("jacobi", 1, int(order), coef.tolist(), "hand_path", rule, rms, "xy"[a])
