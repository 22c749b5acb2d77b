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

**The noise level** is estimated from the samples alone, before any expansion
(:func:`estimate_noise`): third-order differences of neighbouring samples (divided
differences at irregular times, scaled to unit norm) annihilate any quadratic trend and
leave the noise (Gasser, Sroka & Jennen-Steinmetz 1986); the largest tenth is left out so
that the few differences that straddle the movement's fastest change do not inflate it. It does not
depend on the order cap: an estimate taken from the residual at the highest order tried
is the residual of a truncated expansion when the cap is too low for the movement, and is
inflated by that truncation.

**The order** (when none is given) is chosen by a rule that stops at the noise
(:func:`choose_order`): when the noise level is below ``threshold`` the data are smooth
and eq. 21's rule decides (the smallest N with ``max_j |q_N(t_j) - q_{N+1}(t_j)| <
threshold``); otherwise ("noise") the smallest N whose residual is the noise, by an F
test at the level :data:`NOISE_LEVEL`: ``RSS_N / (K - p_N) / sigma^2 <= F_{1 - level}(K -
p_N, dof_sigma)`` (K residuals, ``p_N`` coefficients; an F rather than a chi^2 test because
``sigma`` is an estimate with its own degrees of freedom). Eq. 21 alone does not stop on
noise: every coefficient added to a noisy fit changes it by about the noise, so it runs to
``order_max`` or stops at random. Generalised cross-validation, ``GCV(N) = (RSS/K) / (1 -
p/K)^2`` (Craven & Wahba 1979), is the "gcv" rule. Every rule reports ``at_cap``: the
order is the highest tried (``order_max``, or what the samples allow) without the rule
being satisfied there, so the expansion may be truncated.

**Degenerate samples** are refused with a :class:`SampleError` saying which: no movement
(every coordinate spans less than :data:`MOVEMENT_SNR` times the noise), a hand path that
ends where it starts (its chord within that multiple of the noise: the chord frame
divides by it), fewer samples than the order needs.

Every problem with the samples raises :class:`SampleError` (a ``ValueError``) whose message
says what is wrong (unsorted times, NaN, too few points for the order).

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
Craven P, Wahba G (1979) Numerische Mathematik 31:377-403.
Gasser T, Sroka L, Jennen-Steinmetz C (1986) Biometrika 73:625-633.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, cast

import numpy as np
from scipy.stats import chi2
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
    "NoiseEstimate",
    "estimate_noise",
    "check_movement",
    "check_samples",
    "project_trajectory",
    "rest_end_values",
    "project_hand_path",
    "noise_distance",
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
#: Order of the differences of :func:`estimate_noise` (polynomials below it are annihilated).
NOISE_DIFFERENCE = 3
#: Samples that span less than this multiple of their noise level do not move.
MOVEMENT_SNR = 10.0
#: Draws of :func:`noise_distance`.
NOISE_DRAWS = 8
#: Fraction of the squared differences :func:`estimate_noise` keeps (the smallest).
_KEPT = 0.9
#: Mean of ``Z^2`` below its ``_KEPT`` quantile, for ``Z ~ N(0, 1)``.
_TRUNCATED_MEAN = float(chi2.cdf(chi2.ppf(_KEPT, 1), 3) / _KEPT)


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
        How the order was found (:func:`choose_order`): ``rule`` ("given", "threshold",
        "noise" or "gcv"), ``noise`` (the noise level of the samples, :func:`estimate_noise`,
        in their units), ``at_cap`` (the order is the highest tried without the rule being
        met), and ``threshold``, ``met``, ``change`` (``max |q_N - q_{N+1}|``) of eq. 21,
        ``variance_ratio`` (``RSS_N / (K - p_N) / sigma^2``) and ``level`` of the noise
        rule, or ``gcv`` (the criterion at each order tried, from the lowest).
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


@dataclass(frozen=True)
class NoiseEstimate:
    """The noise level of samples (:func:`estimate_noise`).

    Attributes
    ----------
    sigma : float
        Standard deviation of the noise, in the units of the samples.
    dof : float
        Degrees of freedom of ``sigma^2`` as a chi^2 variate (for the F tests of the order
        rule and of a fit's verdict): ``(n (K - d)) / 3`` for ``n`` coordinates of ``K``
        samples and differences of order ``d`` (neighbouring differences share samples:
        measured 2.9 runs per degree of freedom at ``d = 3``, 200 samples).
    """

    sigma: float
    dof: float


def estimate_noise(
    t: np.ndarray, values: np.ndarray, order: int = NOISE_DIFFERENCE
) -> NoiseEstimate:
    """The noise of samples, from their differences alone.

    For each run of ``order + 1`` neighbouring samples, the divided difference of that order
    (the weights ``1 / prod_{l != j} (t_j - t_l)``, scaled to unit norm) annihilates every
    polynomial of lower degree, so on a smooth movement sampled densely enough it is the
    noise's (Gasser, Sroka & Jennen-Steinmetz 1986, for ``order = 2``). The variance is the
    mean of the squared differences below their 90th percentile, divided by that truncated
    mean's value for Gaussian noise (``P(chi^2_3 <= q) / 0.9``, ``q`` the 90th percentile of
    ``chi^2_1``): the runs across the fastest change of a movement, where the trend is not
    annihilated, do not inflate it (relative standard deviation 0.086 on 200 samples, against
    0.116 for the median of ``|e|``).

    Parameters
    ----------
    t : ndarray, shape (K,)
        Strictly increasing sample times (or sample indices, for a path without times).
    values : ndarray, shape (n, K)
    order : int
        Order of the differences.

    Returns
    -------
    NoiseEstimate
        ``sigma = 0`` with fewer than ``order + 2`` samples.
    """
    q = np.atleast_2d(np.asarray(values, dtype=float))
    t = np.asarray(t, dtype=float)
    if t.size <= order + 1:
        return NoiseEstimate(0.0, 1.0)
    runs = np.lib.stride_tricks.sliding_window_view(t, order + 1)  # (K - order, order + 1)
    gaps = runs[:, :, None] - runs[:, None, :]
    gaps[:, np.arange(order + 1), np.arange(order + 1)] = 1.0
    weights = 1.0 / np.prod(gaps, axis=2)
    weights /= np.linalg.norm(weights, axis=1, keepdims=True)
    windows = np.lib.stride_tricks.sliding_window_view(q, order + 1, axis=1)
    squares = np.sort(np.einsum("ij,nij->ni", weights, windows).ravel() ** 2)
    kept = squares[: max(int(_KEPT * squares.size), 1)]
    sigma = float(np.sqrt(np.mean(kept) / _TRUNCATED_MEAN))
    return NoiseEstimate(sigma, max(squares.size / 3.0, 1.0))


def check_movement(t: np.ndarray, values: np.ndarray) -> NoiseEstimate:
    """The noise of checked samples (:func:`estimate_noise`); a :class:`SampleError` if they
    do not move (every coordinate's range within :data:`MOVEMENT_SNR` noise levels)."""
    noise = estimate_noise(t, values)
    extent = float(np.max(np.ptp(np.atleast_2d(values), axis=1)))
    _check_moves(extent, noise.sigma, "no movement: the largest range of a coordinate")
    return noise


def _check_moves(extent: float, noise: float, what: str) -> None:
    """A :class:`SampleError` when ``extent`` is within :data:`MOVEMENT_SNR` noise levels."""
    if not extent > MOVEMENT_SNR * noise:
        raise SampleError(
            f"{what} ({extent:.3g}) is within {MOVEMENT_SNR:g} times the noise level of the "
            f"samples ({noise:.3g}): nothing to project"
        )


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
    rule : "auto", "threshold", "noise" or "gcv"
        The order rule (:func:`choose_order`), with the noise level of :func:`estimate_noise`.

    Raises
    ------
    SampleError
        Unsorted or non-finite samples, too few for the order, or no movement.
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
    noise = check_movement(t, q)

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
    coef, fitted, info = choose_order(fit, resid, first, highest, noise, order, threshold, rule)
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
    noise: NoiseEstimate,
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
    noise : NoiseEstimate
        The noise of the samples (:func:`estimate_noise`), in the units of ``data``.
    order : int, optional
        A given order.
    threshold : float
        Of eq. 21, in the units of ``data``.
    rule : "auto", "threshold", "noise" or "gcv"
        "threshold": eq. 21, the smallest N with ``max |q_N - q_{N+1}| < threshold`` (the
        last order tried, with ``met = false``, if none); "noise": the smallest N whose
        residual variance is the noise's, ``RSS_N / (K - p_N) / sigma^2 <= F_{1 - level}(K -
        p_N, noise.dof)`` (K residuals, ``p_N`` coefficients, ``level``
        :data:`NOISE_LEVEL`; an F test, as ``sigma`` is itself an estimate); "gcv": the N minimising
        ``GCV(N) = (RSS_N / K) / (1 - p_N / K)^2`` over ``first..highest``; "auto": eq. 21
        when the noise is below ``threshold``, "noise" otherwise.

    Returns
    -------
    coefficients, fitted, info
        ``info``: ``order``, ``rule``, ``noise``, ``at_cap`` (the order is ``highest`` and
        the rule was not met below it: the expansion may be truncated) and the figures of
        the rule (module notes).
    """
    residuals = data.shape[0] * max(data.shape[1] - 2, 1)
    fits: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def get(order_: int) -> tuple[np.ndarray, np.ndarray]:
        if order_ not in fits:
            fits[order_] = fit(order_)
        return fits[order_]

    def rss(order_: int) -> float:
        return float(np.sum((data - get(order_)[1]) ** 2))

    sigma = noise.sigma

    def done(order_: int, **figures: object) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        info = {"order": order_, "rule": rule, "noise": sigma, "at_cap": False, **figures}
        return *get(order_), info

    if order is not None:
        rule = "given"  # type: ignore[assignment]
        return done(order, given=True)
    if rule == "auto":
        rule = "threshold" if sigma < threshold else "noise"
    if rule == "noise":

        def ratio(order_: int) -> float:
            dof = max(residuals - get(order_)[0].size, 1)
            return float(rss(order_) / dof / max(sigma**2, 1e-300))

        for order_ in range(first, highest + 1):
            dof = max(residuals - get(order_)[0].size, 1)
            if ratio(order_) <= f_dist.ppf(1.0 - NOISE_LEVEL, dof, noise.dof):
                return done(order_, level=NOISE_LEVEL, variance_ratio=ratio(order_))
        return done(highest, level=NOISE_LEVEL, variance_ratio=ratio(highest), at_cap=True)
    if rule == "gcv":
        gcv = [
            rss(o) / residuals / (1.0 - min(get(o)[0].size / residuals, 0.999)) ** 2
            for o in range(first, highest + 1)
        ]
        best = first + int(np.argmin(gcv))
        return done(best, gcv=gcv, at_cap=best == highest and highest > first)
    if rule != "threshold":
        raise SampleError(f"the order rule must be one of {', '.join(ORDER_RULES)}, got {rule!r}")
    change = float("inf")
    for order_ in range(first, highest):
        change = float(np.max(np.abs(get(order_)[1] - get(order_ + 1)[1])))
        if change < threshold:
            return done(order_, threshold=threshold, met=True, change=change)
    return done(
        highest,
        threshold=threshold,
        met=False,
        change=None if change == float("inf") else change,
        at_cap=True,
    )


def noise_distance(
    projection: Projection,
    t: object = None,
    sigma: float | None = None,
    draws: int = NOISE_DRAWS,
    seed: int = 0,
) -> float:
    """The distance noise alone puts a projection at: the RMS over ``draws`` of ``d_AB``
    (eq. 22) between the projection of its own fitted samples and of those plus
    ``N(0, sigma^2)`` (the noise of its order rule unless given), at the same basis and
    order. Two recordings of one movement are about ``sqrt(2)`` times this apart.

    Parameters
    ----------
    projection : Projection
        Of :func:`project_trajectory` (then ``t``: its sample times, the duration their
        span) or :func:`project_hand_path`.
    """
    fitted = projection.fitted
    if fitted is None:
        raise ValueError("the projection has no fitted samples")
    noise = float(projection.order_rule.get("noise", 0.0)) if sigma is None else sigma
    rng = np.random.default_rng(seed)
    base = np.asarray(projection.values)

    def again(values: np.ndarray) -> np.ndarray:
        if projection.kind == "joint":
            basis: Literal["jacobi", "fourier"] = (
                "fourier" if projection.basis == "fourier" else "jacobi"
            )
            redone = project_trajectory(
                t, values, basis=basis, m=projection.m, order=projection.order
            )
        else:
            frame: Frame = "xy" if (projection.frame or {}).get("frame") == "xy" else "chord"
            redone = project_hand_path(values[0], values[1], frame=frame, order=projection.order)
        return np.asarray(redone.values)

    squares = [
        float(np.sum((again(fitted + noise * rng.standard_normal(fitted.shape)) - base) ** 2))
        for _ in range(draws)
    ]
    return float(np.sqrt(np.mean(squares)))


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
    rule : "auto", "threshold", "noise" or "gcv"
        The order rule (:func:`choose_order`); the noise level is that of the x and y
        samples (:func:`estimate_noise`, on the sample indices: a path has no times).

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
    noise = estimate_noise(np.arange(xy.shape[1], dtype=float), xy)
    reach = np.hypot(*(xy - xy[:, :1]))
    _check_moves(
        float(reach.max()),
        noise.sigma,
        "no movement: the hand's largest distance from its start (m)",
    )
    _check_moves(
        float(reach[-1]),
        noise.sigma,
        "the hand path ends where it starts: its chord (m)",
    )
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

    coef, fitted, info = choose_order(fit, w[None, :], 0, highest, noise, order, threshold, rule)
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
