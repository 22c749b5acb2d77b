"""Projection of measured trajectories onto the expansion bases (pure numpy).

Measured movements arrive as samples: times ``t_j`` (possibly irregular) and values
``q_i(t_j)`` per coordinate (possibly noisy), or a planar hand path as x-y samples. This
module turns them into the coefficient vectors of sec. 2.1 so that they can be compared
with computed movements by d_AB (eqs 22, 73).

- Discrete movements (eq. 5): the particular part is the boundary polynomial (Appendix A)
  through the sample end values (at rest: zero end derivatives unless given); the
  coefficients ``c_ik`` of ``phi_k^(m)`` (eq. 10) are the weighted least-squares fit of the
  remainder, with trapezoidal weights in ``tau``: on dense samples this is the projection
  of eq. 13 (1e-6 from the Gauss-Legendre integral at 101 samples, 1e-10 at 1001), and it
  recovers an expansion exactly from as few samples as it has unknowns.
- Rhythmic movements (eq. 17): the particular part is ``q_0 + (q_f - q_0) tau`` from the
  first and last samples; the coefficients ``[a_1, b_1, ..., a_N, b_N]`` (eqs 18-20) are
  the same weighted least-squares fit on the Fourier functions.
- Hand paths (eq. 72): the deviation from the start-to-end line in the m = 1 scheme, by
  the integral of eq. 13 along the path (:mod:`solver.expansion.handpath`), in the
  rotation-invariant
  chord frame (the default: it needs no monotone abscissa, so noisy recordings project) or
  in the paper's y(x) form (``frame="xy"``, the one of ``analysis.hand_path``).

**The order** (when none is given) is chosen by a rule that stops at the noise
(:func:`choose_order`): the noise level is estimated from the residual at the highest
order tried; when it is below ``threshold`` the data are smooth and eq. 21's rule decides
(the smallest N with ``max_j |q_N(t_j) - q_{N+1}(t_j)| < threshold``); otherwise the order
minimises generalised cross-validation, ``GCV(N) = (RSS/K) / (1 - p/K)^2`` (K residuals,
p coefficients; Craven & Wahba 1979), which stops adding coefficients once they fit noise.
Eq. 21 alone does not stop on noise: every coefficient added to a noisy fit changes it by
about the noise, so it runs to ``order_max`` or stops at random.

Every problem with the samples raises :class:`SampleError` (a ``ValueError``) whose message
says what is wrong (unsorted times, NaN, too few points for the order).

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
Craven P, Wahba G (1979) Numerische Mathematik 31:377-403.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, cast

import numpy as np
from scipy.stats import f as f_dist

from solver.expansion.basis import (
    BASES,
    LAYOUT_VERSION,
    Basis,
    JacobiBasis,
    boundary_polynomial,
    signature,
)
from solver.expansion.handpath import Frame, path_coefficients, path_frame

__all__ = [
    "SampleError",
    "Projection",
    "LAYOUT_VERSION",
    "DEFAULT_THRESHOLD",
    "DEFAULT_ORDER_MAX",
    "ORDER_RULES",
    "signature",
    "choose_order",
    "check_samples",
    "project_trajectory",
    "rest_end_values",
    "project_hand_path",
]

#: Threshold of the order rule of eq. 21, in the units of the samples (rad).
DEFAULT_THRESHOLD = 1e-4
#: Highest order tried by the order rule when none is given.
DEFAULT_ORDER_MAX = 20
#: Names of the order rules (:func:`choose_order`).
ORDER_RULES = ("auto", "threshold", "noise", "gcv")
OrderRule = Literal["auto", "threshold", "noise", "gcv"]
#: Significance level of the "noise" rule's F test.
NOISE_LEVEL = 0.01


class SampleError(ValueError):
    """Samples that cannot be projected; the message says why (the service answers 422)."""


@dataclass(frozen=True)
class Projection:
    """Coefficient vectors of sampled data.

    Attributes
    ----------
    basis : str
        A key of :data:`~solver.expansion.basis.BASES` (``"jacobi"``, ``"fourier"``, ...).
    m : int
        Order of the Jacobi basis (1 for hand paths; the cost's m for joint trajectories;
        for Fourier, the m the stored movements were computed with, part of the signature).
    order : int
        Expansion order N.
    values : list of list of float
        One coefficient vector per coordinate (eq. 13 / eqs 18-19 layout).
    kind : "joint", "hand_path" (the paper's y(x) form) or "hand_chord" (chord frame)
    order_rule : dict
        How the order was found (:func:`choose_order`): ``rule`` ("given", "threshold" or
        "gcv"), ``noise`` (the estimated noise level, in the units of the samples), and
        ``threshold``, ``met``, ``change`` (``max |q_N - q_{N+1}|``) of eq. 21 or ``gcv``
        (the criterion at each order tried, from the lowest).
    rms_residual : float
        Root-mean-square difference between the samples and the fitted expansion.
    abscissa : "x", "y" or None
        The axis of ``lambda`` of a hand path in the "xy" frame.
    frame : dict or None
        A hand path's frame: ``frame`` ("xy" or "chord"), ``start``, ``end``, ``length``.
    """

    basis: str
    m: int
    order: int
    values: list[list[float]]
    kind: str = "joint"
    order_rule: dict[str, Any] = field(default_factory=dict)
    rms_residual: float = 0.0
    abscissa: str | None = None
    frame: dict[str, Any] | None = None
    #: The expansion at the samples, shaped like them (joint values, or hand x-y); not part
    #: of :meth:`as_dict`.
    fitted: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def signature(self) -> str:
        frame = self.frame["frame"] if self.frame else None
        return signature(self.basis, self.m, self.order, self.n, frame)

    @property
    def vector(self) -> list[float]:
        """The flat feature vector (coordinate-major)."""
        return [v for row in self.values for v in row]

    def as_dict(self) -> dict[str, Any]:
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
        if self.frame is not None:
            out["frame"] = self.frame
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


def _fit(phi: np.ndarray, resid: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted least squares ``min sum_j w_j |resid_j - phi_j c|^2``; returns (n, size)."""
    s = np.sqrt(weights)[:, None]
    coef, *_ = np.linalg.lstsq(phi * s, resid.T * s, rcond=None)
    return cast("np.ndarray", coef.T)


def _min_points(basis: type[Basis], order: int) -> int:
    """Samples needed for ``order``: the unknowns plus the two end samples."""
    return basis.size_of(order) + 2


def project_trajectory(
    t: object,
    values: object,
    *,
    basis: str = "jacobi",
    m: int = 3,
    order: int | None = None,
    duration: float | None = None,
    start_derivatives: object = None,
    end_derivatives: object = None,
    threshold: float = DEFAULT_THRESHOLD,
    order_max: int = DEFAULT_ORDER_MAX,
    rule: OrderRule = "auto",
) -> Projection:
    """Coefficient vectors of sampled joint trajectories (eqs 5, 13; 17-20; order eq. 21).

    Parameters
    ----------
    t : array_like, shape (K,)
        Sample times, strictly increasing; the movement runs from ``t[0]`` to
        ``t[0] + duration``.
    values : array_like, shape (n, K)
        ``q_i(t_j)``, one row per coordinate.
    basis : str
        A key of :data:`~solver.expansion.basis.BASES`: "jacobi" (discrete, eq. 5),
        "fourier" (rhythmic, eq. 17) or a registered one. A basis for discrete movements
        gets the boundary polynomial as its particular part, any other the line from the
        first to the last sample.
    m : int
        Order of the Jacobi basis (the cost's highest derivative); with ``fourier`` it only
        names the signature.
    order : int, optional
        Expansion order N; by ``rule`` when omitted.
    duration : float, optional
        T; default ``t[-1] - t[0]``.
    start_derivatives, end_derivatives : array_like, shape (m - 1, n), optional
        ``q^(j)(0)``, ``q^(j)(T)`` for ``j = 1..m-1`` of the particular part (Appendix A);
        zero (at rest) when omitted.
    threshold : float
        Of the order rule (eq. 21), in the units of ``values``.
    order_max : int
        Highest order the rule tries (also limited by the number of samples).
    rule : "auto", "threshold" or "gcv"
        The order rule (:func:`choose_order`).

    Raises
    ------
    SampleError
        Unsorted or non-finite samples, or too few for the order.
    """
    t, q = check_samples(t, values)
    n = q.shape[0]
    cls = BASES.get(basis)
    if cls is None:
        raise SampleError(f"basis must be one of {', '.join(map(repr, BASES))}, got {basis!r}")
    if m < 1:
        raise SampleError(f"m must be at least 1, got {m}")
    T = float(t[-1] - t[0]) if duration is None else float(duration)
    if not np.isfinite(T) or T <= 0:
        raise SampleError(f"duration must be positive, got {T:g}")
    tau = (t - t[0]) / T
    if tau[-1] > 1.0 + 1e-9:
        raise SampleError(f"samples run past the duration: t[-1] - t[0] = {t[-1] - t[0]:g} > {T:g}")
    if order is not None and t.size < _min_points(cls, order):
        raise SampleError(
            f"too few samples for order {order}: {t.size} given, at least "
            f"{_min_points(cls, order)} needed"
        )
    if order is None and t.size < _min_points(cls, cls.first_order) + 1:
        raise SampleError(f"too few samples to choose an order: {t.size} given")

    if "discrete" in cls.boundary:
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

    def fit(order_: int) -> tuple[np.ndarray, np.ndarray]:
        phi = cls.create(m, order_).matrix(tau, 0)
        coef = _fit(phi, resid, weights)
        return coef, coef @ phi.T  # (n, size), fitted remainder (n, K)

    first = cls.first_order
    highest = _highest(cls, t.size, order_max, first)
    coef, fitted, info = choose_order(fit, resid, first, highest, order, threshold, rule)
    rms = float(np.sqrt(np.mean((resid - fitted) ** 2)))
    return Projection(
        basis, m, info.pop("order"), coef.tolist(), "joint", info, rms, fitted=particular.T + fitted
    )


def rest_end_values(
    t: object,
    values: object,
    *,
    m: int,
    order: int | None = None,
    duration: float | None = None,
    order_max: int = DEFAULT_ORDER_MAX,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Start and end positions of a movement at rest, estimated from all its samples.

    The trapezoid-weighted least-squares fit (as eq. 13's) of
    ``q(tau) = q0 (1 - s(tau)) + qT s(tau) + sum_l c_l phi_l(tau)``, ``tau = (t - t0) / T``,
    where ``s`` is the particular part of eq. 5 from 0 to 1 at rest (Appendix A: zero
    derivatives up to ``m - 1`` at both ends; ``10 tau^3 - 15 tau^4 + 6 tau^5`` for m = 3)
    and ``phi_l`` are the functions of ``JacobiBasis(m, order)``. The end positions are
    unknowns of the fit, informed by every sample, instead of the two end samples through
    which :func:`project_trajectory`'s particular part passes (their noise is the
    boundary's otherwise). Without ``order``, the order minimizes the generalized
    cross-validation score ``K RSS_N / (K - N - 3)^2`` of this fit (``N + 3`` unknowns per
    coordinate).

    Parameters
    ----------
    t : array_like, shape (K,)
    values : array_like, shape (n, K)
    m : int
        Order of the Jacobi basis (derivatives at rest at both ends: ``1 .. m - 1``).
    order : int, optional
        Expansion order N; by generalized cross-validation up to ``order_max`` if omitted.
    duration : float, optional
        T; default ``t[-1] - t[0]``.

    Returns
    -------
    start, end : ndarray, shape (n,)
    order : int
        The order of the fit.

    Raises
    ------
    SampleError
        Bad samples, or fewer than ``order + 4`` of them.
    """
    t, q = check_samples(t, values)
    T = float(t[-1] - t[0]) if duration is None else float(duration)
    if not np.isfinite(T) or T <= 0:
        raise SampleError(f"duration must be positive, got {T:g}")
    highest = min(order_max, t.size - 4) if order is None else order
    if highest < 0 or t.size < highest + 4:
        raise SampleError(f"too few samples for the end values: {t.size} given")
    tau = (t - t[0]) / T
    weights = _trapezoid_weights(tau)
    rest = np.zeros((max(m, 1) - 1, 1))
    s_poly = boundary_polynomial(np.vstack([[0.0], rest]), np.vstack([[1.0], rest]), T)
    s = np.vander(tau, 2 * max(m, 1), increasing=True) @ s_poly[:, 0]

    def fit(order_: int) -> tuple[np.ndarray, float]:
        phi = np.column_stack([1.0 - s, s, JacobiBasis(m, order_).matrix(tau, 0)])
        coef = _fit(phi, q, weights)
        rss = float(np.sum((q - coef @ phi.T) ** 2))
        return coef, t.size * rss / (t.size - (order_ + 3)) ** 2

    fits = [fit(order)] if order is not None else [fit(n) for n in range(highest + 1)]
    best = int(np.argmin([score for _, score in fits]))
    coef = fits[best][0]
    return coef[:, 0].copy(), coef[:, 1].copy(), order if order is not None else best


def _highest(basis: type[Basis], samples: int, order_max: int, first: int) -> int:
    """The highest order the samples allow, at most ``order_max``."""
    highest = first
    while highest + 1 <= order_max and _min_points(basis, highest + 1) <= samples:
        highest += 1
    return highest


def choose_order(
    fit: Callable[[int], tuple[np.ndarray, np.ndarray]],
    data: np.ndarray,
    first: int,
    highest: int,
    order: int | None = None,
    threshold: float = DEFAULT_THRESHOLD,
    rule: OrderRule = "auto",
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """The expansion order of noisy or clean samples, and how it was found.

    Parameters
    ----------
    fit : callable
        ``fit(N) -> (coefficients, fitted)``: the expansion of order N and its values at
        the samples, shaped like ``data``.
    data : ndarray, shape (n, K)
        The function expanded, at the samples (the remainder after the particular part; it
        vanishes at the two end samples, which therefore carry no residual).
    first, highest : int
        The lowest and highest orders to try.
    order : int, optional
        A given order: only the noise is estimated.
    threshold : float
        Of eq. 21, in the units of ``data``.
    rule : "auto", "threshold" or "gcv"
        "threshold": eq. 21, the smallest N with ``max |q_N - q_{N+1}| < threshold`` (the
        last order tried, with ``met = false``, if none); "gcv": the N minimising
        ``GCV(N) = (RSS_N / K) / (1 - p_N / K)^2`` over ``first..highest`` (K residuals,
        ``p_N`` coefficients); "auto": eq. 21 when the estimated noise is below
        ``threshold``, GCV otherwise.

    Returns
    -------
    coefficients, fitted, info
        ``info``: ``order``, ``rule``, ``noise`` and the figures of the rule (module notes).

    Notes
    -----
    The noise level is ``sqrt(RSS / (K - p))`` at the highest order tried (at the given
    order when there is one): the residual of an expansion that has taken up the movement,
    corrected for the coefficients it fitted.
    """
    residuals = data.shape[0] * max(data.shape[1] - 2, 1)
    fits: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def get(order_: int) -> tuple[np.ndarray, np.ndarray]:
        if order_ not in fits:
            fits[order_] = fit(order_)
        return fits[order_]

    def rss(order_: int) -> float:
        return float(np.sum((data - get(order_)[1]) ** 2))

    def noise_at(order_: int) -> float:
        return float(np.sqrt(rss(order_) / max(residuals - get(order_)[0].size, 1)))

    if order is not None:
        coef, fitted = get(order)
        return (
            coef,
            fitted,
            {"order": order, "rule": "given", "given": True, "noise": noise_at(order)},
        )
    noise = noise_at(highest)
    if rule == "auto":
        rule = "threshold" if noise < threshold else "noise"
    if rule == "noise":
        p_max = get(highest)[0].size
        dof = max(residuals - p_max, 1)
        for order_ in range(first, highest):
            extra = p_max - get(order_)[0].size
            f_stat = (rss(order_) - rss(highest)) / extra / max(noise**2, 1e-300)
            if f_stat <= f_dist.ppf(1.0 - NOISE_LEVEL, extra, dof):
                return *get(order_), {
                    "order": order_,
                    "rule": "noise",
                    "noise": noise,
                    "f": f_stat,
                    "level": NOISE_LEVEL,
                }
        return *get(highest), {
            "order": highest,
            "rule": "noise",
            "noise": noise,
            "f": None,
            "level": NOISE_LEVEL,
        }
    if rule == "gcv":
        gcv = [
            rss(o) / residuals / (1.0 - min(get(o)[0].size / residuals, 0.999)) ** 2
            for o in range(first, highest + 1)
        ]
        best = first + int(np.argmin(gcv))
        return *get(best), {"order": best, "rule": "gcv", "noise": noise, "gcv": gcv}
    if rule != "threshold":
        raise SampleError(f"the order rule must be one of {', '.join(ORDER_RULES)}, got {rule!r}")
    change = float("inf")
    for order_ in range(first, highest):
        change = float(np.max(np.abs(get(order_)[1] - get(order_ + 1)[1])))
        if change < threshold:
            return *get(order_), {
                "order": order_,
                "rule": "threshold",
                "noise": noise,
                "threshold": threshold,
                "met": True,
                "change": change,
            }
    return *get(highest), {
        "order": highest,
        "rule": "threshold",
        "noise": noise,
        "threshold": threshold,
        "met": False,
        "change": None if change == float("inf") else change,
    }


def project_hand_path(
    x: object,
    y: object,
    *,
    frame: Frame = "chord",
    order: int | None = None,
    threshold: float = DEFAULT_THRESHOLD,
    order_max: int = DEFAULT_ORDER_MAX,
    rule: OrderRule = "auto",
) -> Projection:
    """Coefficients of a planar hand path in the m = 1 scheme (eqs 72-73, 13).

    Parameters
    ----------
    x, y : array_like, shape (K,)
        Hand positions in the order of the movement.
    frame : "chord" or "xy"
        "chord" (default): the deviation normal to the start-to-end chord as a function of
        the normalised position along it; no monotone coordinate is needed, so noisy
        recordings project. "xy": the paper's ``y(x)`` (axes interchanged only when
        ``x_0 = x_f``, footnote 1), whose abscissa must be strictly monotone.
    order : int, optional
        N; by ``rule`` when omitted (in metres here: ``threshold`` and the noise level).
    rule : "auto", "threshold" or "gcv"
        The order rule (:func:`choose_order`).

    Notes
    -----
    The coefficients are :func:`solver.analysis.kinematics.hand_path_coefficients` of the samples,
    the
    integral of eq. 13 along the polyline through them (:mod:`solver.expansion.handpath`); a
    computed
    movement's stored vector is the same integral along its cubic Hermite interpolant.
    """
    try:
        xy = np.asarray([x, y], dtype=float)
    except (TypeError, ValueError) as exc:
        raise SampleError(
            f"hand path samples must be two equal-length lists of numbers: {exc}"
        ) from None
    if xy.ndim != 2:
        raise SampleError("hand path samples must be two equal-length lists of numbers")
    bad = np.argwhere(~np.isfinite(xy))
    if bad.size:
        i, j = bad[0]
        raise SampleError(f"{'xy'[i]}[{j}] is {xy[i, j]} (not a finite number)")
    try:
        path = path_frame(frame, xy[:, 0], xy[:, -1])
    except ValueError as exc:
        raise SampleError(str(exc)) from None
    if path.abscissa is not None:
        a = "xy".index(path.abscissa)
        steps = np.diff(xy[a]) * np.sign(xy[a, -1] - xy[a, 0])
        if np.any(steps <= 0):
            j = int(np.flatnonzero(steps <= 0)[0])
            raise SampleError(
                f"the abscissa {'xy'[a]} of the hand path must be strictly monotone in the "
                f"'xy' frame: {'xy'[a]}[{j + 1}] = {xy[a, j + 1]:g} does not move on from "
                f"{xy[a, j]:g} (the 'chord' frame takes noisy paths)"
            )
    samples = xy.shape[1]
    if order is not None and samples < order + 3:
        raise SampleError(
            f"too few samples for order {order}: {samples} given, at least {order + 3} needed"
        )
    if order is None and samples < 4:
        raise SampleError(f"too few samples to choose an order: {samples} given")
    lam, w = path.coordinates(xy)
    highest = order if order is not None else min(order_max, samples - 3)
    full = path_coefficients(xy, highest, path)
    # the expansion lives on [0, 1]: samples that noise put beyond an end are compared
    # with its end value (phi_k of high order grows fast outside the interval)
    phi = JacobiBasis(1, highest).matrix(np.clip(lam, 0.0, 1.0), 0)

    def fit(order_: int) -> tuple[np.ndarray, np.ndarray]:
        # eq. 13 is a projection: the coefficients of order N are the leading N + 1
        coef = full[None, : order_ + 1]
        return coef, coef @ phi[:, : order_ + 1].T

    coef, fitted, info = choose_order(fit, w[None, :], 0, highest, order, threshold, rule)
    rms = float(np.sqrt(np.mean((w - fitted[0]) ** 2)))
    kind = "hand_chord" if frame == "chord" else "hand_path"
    return Projection(
        "jacobi",
        1,
        info.pop("order"),
        coef.tolist(),
        kind,
        info,
        rms,
        path.abscissa,
        path.describe(),
        path.points(np.clip(lam, 0.0, 1.0), fitted[0]),
    )
