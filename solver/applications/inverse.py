"""Inverse optimal control: which mixture of costs explains a measured movement.

Given a measured discrete movement (joint samples) and candidate costs ``F_1 .. F_K``, find
the weights ``w`` on the simplex (``w_k >= 0``, ``sum w_k = 1``) of ``F = sum_k w_k F_k``
whose optimal movement is the measured one. Two methods:

- **residual** (single level, :func:`residual_fit`): the measured movement is projected on
  the Jacobi basis of the highest order ``M`` of the terms (eqs 5, 13), its ends estimated
  with the coefficients (:func:`measure`; order by :func:`choose_order`). At an optimum of
  eq. 1 within the expansion (eq. 23) the gradient of the cost with respect to the
  coefficients vanishes,
  ``dJ/dc_il = int_0^T sum_j dF/dq_i^(j) phi_l^(j) dt = int_0^T E_i phi_l dt = 0``
  (integration by parts; ``phi_l`` and its first ``M - 1`` derivatives vanish at both ends,
  eq. 10; ``E`` is the Euler-Lagrange residual of eq. 2): a weak form that needs derivatives
  of the measured series up to ``M`` only. That gradient is linear in the weights,
  ``g(w) = sum_k w_k g_k``; the weights minimize the generalized least squares
  ``s(w)^T P s(w)`` of the Newton step ``s(w) = -H(w)^-1 g(w)`` (``H``: the mixture's
  Hessian, ``P``: the coefficients' inverse covariance) on the simplex, to first order the
  distance between the measured movement and the optimum of the mixture: scale free, and
  each direction weighed by its precision (noise dominates the high test functions).
  Uncertainty: a residual bootstrap (the projection's residuals resampled with a fixed
  seed, the fit repeated), the standard deviation of each weight.
- **bilevel** (:func:`bilevel_fit`): minimize ``d_AB`` (eq. 22) between the measured
  coefficients and those of the optimal movement of ``sum_k w_k F_k`` with the measured
  boundary, over a grid on the simplex (:func:`simplex_grid`), then a derivative-free local
  refinement from the best grid point (:func:`refine_on_simplex`). The objective (a forward
  solve) is supplied by the caller: hybrid solves fanned out as jobs by the service for the
  grid, :class:`MixturePredictor` (Newton within the expansion, no compilation per weight)
  for the refinement.

``weights`` (:func:`effort_shares`) divide each raw weight's term by the term's own minimum
cost for the task: ``s_k = w_k C*_k / sum_j w_j C*_j``, where ``C*_k`` is the cost of the
optimal movement of ``F_k`` alone with the same boundary and duration, so that terms of
different units compare as shares of effort.

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
Berret B, Chiovetto E, Nori F, Pozzo T (2011) PLoS Comput Biol 7:e1002183 (bilevel IOC).
Bečanović F et al. (2024) reliable single-level inverse optimal control from optimality
conditions.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from solver.derivation.euler_lagrange import compile_lagrangian
from solver.expansion.basis import Expansion, JacobiBasis, boundary_polynomial, distance
from solver.expansion.projection import (
    NoiseEstimate,
    Projection,
    SampleError,
    check_movement,
    check_samples,
    project_trajectory,
)
from solver.formulation.anthropometry import scaled
from solver.formulation.costs import COSTS, build_lagrangian
from solver.method.paramopt import ExpansionCost, _damped_newton, pack, unpack
from solver.support.threads import one_blas_thread

__all__ = [
    "MeasuredMovement",
    "ResidualFit",
    "BilevelFit",
    "measure",
    "choose_order",
    "residual_fit",
    "simplex_grid",
    "simplex_projection",
    "Refinement",
    "refine_on_simplex",
    "shares_to_weights",
    "bilevel_fit",
    "bilevel_uncertainty",
    "MixturePredictor",
    "effort_shares",
    "share_spread",
    "mixture_cost",
    "predicted_distance",
    "predicted_coefficients",
    "joint_rms",
]

#: Highest projection order tried by :func:`choose_order`.
ORDER_MAX = 20
#: Samples of each predicted trajectory (``d_AB`` and ``rms`` are computed from them).
PREDICTION_SAMPLES = 401


@dataclass(frozen=True)
class MeasuredMovement:
    """A measured discrete movement projected on ``JacobiBasis(m, order)``.

    Attributes
    ----------
    t, values : ndarray
        The samples, times shifted to start at 0 (shape (K,), (n, K)).
    duration : float
    projection : Projection
        The coefficient vectors (``projection.values``, shape (n, order + 1)).
    expansion : Expansion
        Particular part (boundary polynomial through ``start`` and ``end``, at rest) plus
        basis.
    start, end : ndarray, shape (n,)
        The boundary positions: given, or estimated with the coefficients from all samples.
    precision : ndarray, shape (n (order + 1), n (order + 1))
        Inverse covariance of the flat coefficients (:func:`solver.method.paramopt.pack`) over the
        noise variance: ``X^T X`` of the least-squares fit, the boundary positions (when
        estimated) eliminated (their Schur complement).
    noise : NoiseEstimate
        The noise of the samples (:func:`solver.expansion.projection.estimate_noise`), rad.
    """

    t: np.ndarray
    values: np.ndarray
    duration: float
    projection: Projection
    expansion: Expansion
    start: np.ndarray
    end: np.ndarray
    precision: np.ndarray
    noise: NoiseEstimate

    @property
    def coefficients(self) -> np.ndarray:
        return np.asarray(self.projection.values)

    def fitted(self, t: np.ndarray | None = None) -> np.ndarray:
        """The projected movement at ``t`` (default: the sample times); shape (n, K)."""
        q: np.ndarray = self.expansion.jet(self.t if t is None else t, self.coefficients, 0)[0]
        return q


def _rest_steps(tau: np.ndarray, m: int, duration: float) -> np.ndarray:
    """The particular part of eq. 5 at rest for a unit start and for a unit end
    (Appendix A), at ``tau``; shape (K, 2)."""
    zero, unit = np.zeros((m, 1)), np.zeros((m, 1))
    unit[0, 0] = 1.0
    vander = np.vander(tau, 2 * m, increasing=True)
    return np.column_stack(
        [
            vander @ boundary_polynomial(unit, zero, duration)[:, 0],
            vander @ boundary_polynomial(zero, unit, duration)[:, 0],
        ]
    )


def _least_squares(
    t: np.ndarray,
    values: np.ndarray,
    m: int,
    order: int,
    duration: float,
    ends: tuple[np.ndarray, np.ndarray] | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """Fit of ``q_i(t) = s_i P_0 + e_i P_1 + sum_l c_il phi_l`` to the samples (eq. 5), the
    ends ``s, e`` estimated unless given. Returns ``(start, end, c, rss, precision)``."""
    tau = t / duration
    steps = _rest_steps(tau, m, duration)
    phi = JacobiBasis(m, order).matrix(tau, 0)
    if ends is None:
        design = np.column_stack([steps, phi])
        sol = np.linalg.lstsq(design, values.T, rcond=None)[0]
        start, end, c = sol[0], sol[1], sol[2:].T
        normal = design.T @ design
        block = normal[2:, 2:] - normal[2:, :2] @ np.linalg.solve(normal[:2, :2], normal[:2, 2:])
    else:
        start, end = ends
        rhs = values.T - steps @ np.vstack([start, end])
        c = np.linalg.lstsq(phi, rhs, rcond=None)[0].T
        block = phi.T @ phi
    fitted = steps @ np.vstack([start, end]) + phi @ c.T
    rss = float(np.sum((values.T - fitted) ** 2))
    precision = np.kron(np.eye(values.shape[0]), block)
    return np.asarray(start, float), np.asarray(end, float), c, rss, precision


def choose_order(
    t: np.ndarray,
    values: np.ndarray,
    m: int,
    duration: float,
    order_max: int = ORDER_MAX,
    ends: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[int, dict[str, Any]]:
    """Projection order: generalized cross-validation, at least ``2 m``.

    ``GCV(N) = K RSS_N / (K - p_N)^2`` with ``p_N`` the fitted parameters per coordinate
    (``N + 1`` coefficients, plus the two ends unless given): the data choose the order, noise
    raises the residual rather than the order. The fit then takes at least ``2 m`` (the
    order of the Euler-Lagrange equation, eq. 2): the optimum of a mixture is an expansion of
    its own, and truncating it below that biases the weights (measured on 0.5 MCTC + 0.5
    msd(3): 0.03 at order 3, 0.01 at 4, 0.002 at 5 and 6), while the residual fit weighs
    the noisier high coefficients down by their covariance (:func:`residual_fit`).

    Returns
    -------
    order, rule : int, dict
        ``rule = {"rule": "gcv", "gcv": [...per order from 0...], "gcv_order": N_gcv,
        "at_cap": N_gcv is the highest order tried}``.
    """
    samples = t.size
    free = 2 if ends is None else 0
    highest = min(order_max, samples - 3 - free)
    if highest < 0:
        raise SampleError(f"too few samples to choose an order: {samples} given")
    scores = []
    for order in range(highest + 1):
        rss = _least_squares(t, values, m, order, duration, ends)[3] / values.shape[0]
        scores.append(samples * rss / (samples - (order + 1 + free)) ** 2)
    best = int(np.argmin(scores))
    order = min(max(best, 2 * m), highest)
    rule = {
        "rule": "gcv",
        "gcv": [float(s) for s in scores],
        "gcv_order": best,
        "at_cap": best == highest,
    }
    return order, rule


def measure(
    t: object,
    values: object,
    m: int,
    *,
    duration: float | None = None,
    order: int | None = None,
    start: object = None,
    end: object = None,
) -> MeasuredMovement:
    """Project joint samples for a fit (eqs 5, 13), order by :func:`choose_order` if omitted.

    The boundary positions ``start`` and ``end`` (at rest) are estimated from all samples
    with the coefficients (least squares) unless both are given: pinning the expansion to
    the first and last sample would carry their noise into every prediction of the
    bilevel fit and into the residual.

    Raises
    ------
    SampleError
        Bad samples (the message names the problem).
    """
    times, q = check_samples(t, values)
    times = times - times[0]
    noise = check_movement(times, q)
    T = float(times[-1]) if duration is None else float(duration)
    ends = None
    if start is not None and end is not None:
        ends = (np.asarray(start, dtype=float), np.asarray(end, dtype=float))
    if order is None:
        order, rule = choose_order(times, q, m, T, ends=ends)
    else:
        rule = {"rule": "given", "at_cap": False}
    needed = order + 3 + (2 if ends is None else 0)
    if times.size < needed:
        raise SampleError(
            f"too few samples for order {order}: {times.size} given, at least {needed} needed "
            f"({order + 1} coefficients per coordinate"
            + (", 2 end positions" if ends is None else "")
            + ")"
        )
    s, e, c, rss, precision = _least_squares(times, q, m, order, T, ends)
    rule = {**rule, "noise": noise.sigma, "ends": "estimated" if ends is None else "given"}
    p = Projection("jacobi", m, order, c.tolist(), "joint", rule, float(np.sqrt(rss / q.size)))
    zeros = np.zeros((m - 1, q.shape[0]))
    poly = boundary_polynomial(np.vstack([s, zeros]), np.vstack([e, zeros]), T)
    expansion = Expansion(JacobiBasis(m, order), poly, T)
    return MeasuredMovement(times, q, T, p, expansion, s, e, precision, noise)


def _term_costs(model: Any, terms: Sequence[Any], expansion: Expansion) -> list[ExpansionCost]:
    """Each term's cost eq. 23 on ``expansion`` (derived once per process; Dual numbers
    until the terms' kernels are compiled, in the background, see ``backend="lazy"``), on the
    model scaled to its subject (:func:`~solver.formulation.anthropometry.scaled`)."""
    out = []
    model = scaled(model)
    for cost in terms:
        lag = build_lagrangian(model, cost)
        compiled = compile_lagrangian(lag.expr, lag.jet, lag.m, backend="lazy")
        out.append(ExpansionCost(compiled, expansion))
    return out


class _Linearized:
    """The terms' gradients ``g_k`` and Hessians ``H_k`` of eq. 23 with respect to the
    flat coefficients, at the measured coefficients (all test functions ``phi_l``).
    ``funs``: each term's :class:`~solver.method.paramopt.ExpansionCost` on the movement's basis
    (:func:`_term_costs`; moved to this movement's boundary here)."""

    def __init__(self, funs: Sequence[ExpansionCost], movement: MeasuredMovement) -> None:
        u = pack(movement.coefficients)
        grads, hessians = [], []
        for term in funs:
            fun = term.with_particular(movement.expansion)
            grads.append(fun(u)[1])
            hessians.append(fun.hessian(u))
        self.g, self.h = np.array(grads), np.array(hessians)
        self.precision = movement.precision

    def step(self, w: np.ndarray) -> np.ndarray:
        """The Newton step ``-H(w)^-1 g(w)`` from the measured coefficients to the optimum
        of ``sum_k w_k F_k`` within the expansion (first order)."""
        return -np.linalg.solve(np.tensordot(w, self.h, 1), w @ self.g)

    def objective(self, w: np.ndarray) -> tuple[float, np.ndarray]:
        """``f(w) = s^T P s`` (``s``: :meth:`step`, ``P``: the coefficients' precision) and
        its gradient ``df/dw_k = -2 s^T P H^-1 (g_k + H_k s)``."""
        hw = np.tensordot(w, self.h, 1)
        s = -np.linalg.solve(hw, w @ self.g)
        ps = self.precision @ s
        ds = -np.linalg.solve(hw, (self.g + np.einsum("kij,j->ki", self.h, s)).T)
        return float(s @ ps), 2.0 * ds.T @ ps


def _unit_start(g: np.ndarray) -> np.ndarray:
    """A start for :func:`_fit_weights`: ``min |sum_k v_k g_k / |g_k||`` over the simplex,
    exactly by enumerating the active sets, mapped back to ``w ~ v_k / |g_k|``."""
    k = g.shape[0]
    norms = np.linalg.norm(g, axis=1)
    norms[norms == 0] = 1.0
    scaled = (g / norms[:, None]).T
    best_v, best_r = np.eye(k)[0], np.inf
    for size in range(1, k + 1):
        for subset in itertools.combinations(range(k), size):
            s = list(subset)
            kkt = np.zeros((size + 1, size + 1))  # min v'Gv s.t. sum v = 1 (G may be singular)
            kkt[:size, :size] = scaled[:, s].T @ scaled[:, s]
            kkt[:size, size] = kkt[size, :size] = 1.0
            x = np.linalg.lstsq(kkt, np.r_[np.zeros(size), 1.0], rcond=1e-12)[0][:size]
            if np.any(x < -1e-9):
                continue
            v = np.zeros(k)
            v[s] = np.clip(x, 0, None) / np.clip(x, 0, None).sum()
            resid = float(np.linalg.norm(scaled @ v))
            if resid < best_r * (1 - 1e-12):
                best_v, best_r = v, resid
    w = best_v / norms
    return cast("np.ndarray", w / w.sum())


def _fit_weights(
    lin: _Linearized, starts: Sequence[np.ndarray] | None = None
) -> tuple[np.ndarray, float]:
    """``min_w s(w)^T P s(w)`` on the simplex by SLSQP from each start (default:
    :func:`_unit_start` and the centre), the best end point; returns ``(w, f(w))``."""
    k = lin.g.shape[0]
    best: tuple[np.ndarray, float] | None = None
    if starts is None:
        starts = (_unit_start(lin.g), np.full(k, 1.0 / k))
    for w0 in starts:
        try:
            f0 = max(lin.objective(w0)[0], 1e-300)
        except np.linalg.LinAlgError:
            continue

        def scaled(w: np.ndarray, f0: float = f0) -> tuple[float, np.ndarray]:
            try:
                f, df = lin.objective(w)
            except np.linalg.LinAlgError:
                return 1e30, np.zeros(k)
            return f / f0, df / f0

        out = minimize(
            scaled,
            w0,
            jac=True,
            method="SLSQP",
            bounds=[(0.0, 1.0)] * k,
            constraints=[
                {"type": "eq", "fun": lambda w: w.sum() - 1.0, "jac": lambda w: np.ones(k)}
            ],
            options={"ftol": 1e-14, "maxiter": 200},
        )
        w = np.clip(out.x, 0.0, None)
        w = w / w.sum()
        try:
            f = lin.objective(w)[0]
        except np.linalg.LinAlgError:
            continue
        if best is None or f < best[1]:
            best = (w, f)
    if best is None:
        raise ValueError("terms: the mixture's Hessian is singular at every start")
    return best


@dataclass(frozen=True)
class ResidualFit:
    """Result of :func:`residual_fit`.

    Attributes
    ----------
    raw_weights : ndarray, shape (K,)
        On the raw terms, summing to 1.
    residual_norm : float
        ``sqrt(f(w) / (n K))``, rad: the RMS over the samples of the first-order step from
        the measured movement to the optimum of the fitted mixture within the expansion (0:
        the measured movement is exactly optimal for ``w``; about the noise level or less for
        an explained movement).
    uncertainty : ndarray, shape (K,)
        Bootstrap standard deviation of each raw weight.
    movement : MeasuredMovement
    bootstrap : int
        Number of bootstrap replicates.
    tests : int
        Number of test functions ``phi_l`` per coordinate (all: ``order + 1``).
    """

    raw_weights: np.ndarray
    residual_norm: float
    uncertainty: np.ndarray
    movement: MeasuredMovement
    bootstrap: int = 0
    tests: int = 1

    def as_dict(self) -> dict[str, Any]:
        p = self.movement.projection
        return {
            "raw_weights": self.raw_weights.tolist(),
            "residual_norm": self.residual_norm,
            "uncertainty": self.uncertainty.tolist(),
            "bootstrap": self.bootstrap,
            "tests": self.tests,
            "projection": {
                "basis": p.basis,
                "m": p.m,
                "order": p.order,
                "rule": p.order_rule.get("rule", "given"),
                "rms_residual": p.rms_residual,
            },
        }


@one_blas_thread()
def residual_fit(
    model: Any,
    terms: Sequence[Any],
    t: object,
    values: object,
    *,
    duration: float | None = None,
    order: int | None = None,
    start: object = None,
    end: object = None,
    bootstrap: int = 30,
    seed: int = 0,
) -> ResidualFit:
    """Single-level fit of the weights (eqs 2, 23 on the measured projection).

    At the optimum of ``F_w = sum_k w_k F_k`` within the expansion the gradient of eq. 23
    with respect to the coefficients vanishes; that gradient is the Euler-Lagrange
    residual E of eq. 2 tested against the basis functions (integration by parts; ``phi_l``
    and its first ``m - 1`` derivatives vanish at both ends, eq. 10), so it needs the
    measured series' derivatives up to ``m`` only. At the measured coefficients ``c`` it is
    ``g(w) = sum_k w_k g_k``, linear in ``w``, and ``s(w) = -H(w)^-1 g(w)`` (``H(w) =
    sum_k w_k H_k``, the terms' Hessians) is the Newton step from ``c`` to the optimum of
    ``F_w``. The weights minimize ``f(w) = s(w)^T P s(w)`` on the simplex, ``P`` the
    inverse covariance of ``c`` (per unit noise variance): the generalized least squares
    of the residual, to first order the squared distance in the samples between the measured
    movement and the optimum of ``F_w``. It is scale free (``s`` is invariant under
    ``w -> a w``), so terms of different units need no normalization, and the noisy high
    coefficients count by their precision rather than equally.

    Parameters
    ----------
    model : model spec
    terms : sequence of cost specs
        The candidate costs ``F_k`` (2 or more).
    t, values : array_like
        Joint samples, shapes (K,) and (n, K).
    duration : float, optional
        Default: the samples' span.
    order : int, optional
        Projection order; by :func:`choose_order` when omitted.
    start, end : array_like, optional
        Boundary positions; estimated from the samples unless both given (:func:`measure`).
    bootstrap : int
        Residual-bootstrap replicates for the uncertainty (0: none).
    seed : int
        Of the bootstrap's generator (results are reproducible).

    Raises
    ------
    SampleError, ValueError
        Bad samples or terms.
    """
    if len(terms) < 2:
        raise ValueError("terms: at least 2 candidate costs are needed")
    m = max(COSTS[c.type].order(c) for c in terms)
    movement = measure(t, values, m, duration=duration, order=order, start=start, end=end)
    funs = _term_costs(model, terms, movement.expansion)
    w, f = _fit_weights(_Linearized(funs, movement))
    rng = np.random.default_rng(seed)
    fitted = movement.fitted()
    noise = movement.values - fitted
    draws = []
    for _ in range(bootstrap):
        pick = rng.integers(0, noise.shape[1], noise.shape[1])
        replicate = measure(
            movement.t,
            fitted + noise[:, pick],
            m,
            duration=movement.duration,
            order=movement.projection.order,
            start=start,
            end=end,
        )
        draws.append(_fit_weights(_Linearized(funs, replicate), [w])[0])
    spread = np.std(draws, axis=0) if draws else np.zeros_like(w)
    rms = float(np.sqrt(f / movement.values.size))
    return ResidualFit(w, rms, spread, movement, bootstrap, movement.projection.order + 1)


# --- bilevel -----------------------------------------------------------------------------


def simplex_grid(k: int, points: int) -> list[np.ndarray]:
    """The regular grid on the (k - 1)-simplex with ``points`` points per edge (vertices
    included): ``w = a / (points - 1)`` for non-negative integers ``a`` summing to
    ``points - 1``."""
    if points < 2:
        raise ValueError(f"grid: at least 2 points per edge, got {points}")
    steps = points - 1
    out = []
    for a in itertools.product(range(steps + 1), repeat=k - 1):
        if sum(a) <= steps:
            out.append(np.array([*a, steps - sum(a)], dtype=float) / steps)
    return out


def simplex_projection(x: np.ndarray) -> np.ndarray:
    """Euclidean projection of ``x`` onto the probability simplex (sort-based)."""
    x = np.asarray(x, dtype=float)
    u = np.sort(x)[::-1]
    css = np.cumsum(u) - 1.0
    idx = np.arange(1, x.size + 1)
    rho = int(np.nonzero(u - css / idx > 0)[0][-1])
    return cast("np.ndarray", np.maximum(x - css[rho] / (rho + 1), 0.0))


#: Tolerance of the refinement on ``d_AB`` (absolute; ``d_AB`` of a noisy movement at its
#: own optimum is about 1e-3).
D_TOL = 1e-7
#: Points per edge of the grid of shares a refinement on the shares starts from.
SHARE_GRID = 6
#: Refinements from the best grid points (the lowest ``d_AB`` of them is the answer).
STARTS = 2
#: Step in the shares of the Jacobian of :func:`bilevel_uncertainty`.
JACOBIAN_STEP = 1e-3
#: Most objective evaluations of a refinement: a safety limit, not a stopping rule
#: (hitting it is reported: ``converged`` false).
MAX_EVALS = 300


@dataclass(frozen=True)
class Refinement:
    """Result of :func:`refine_on_simplex`: the weights, ``objective(w)``, the evaluations,
    and whether it stopped on its tolerances (``converged``) rather than on the budget."""

    weights: np.ndarray
    value: float
    evaluations: int
    converged: bool


def shares_to_weights(shares: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """Raw weights of effort shares: ``w_k = (s_k / C*_k) / sum_j s_j / C*_j`` (the inverse
    of :func:`effort_shares`)."""
    x = np.asarray(shares, dtype=float) / np.asarray(scales, dtype=float)
    return np.asarray(x / x.sum())


def refine_on_simplex(
    objective: Callable[[np.ndarray], float],
    start: np.ndarray,
    *,
    step: float,
    tol: float = 1e-4,
    ftol: float = D_TOL,
    max_evals: int = MAX_EVALS,
    scales: Sequence[float] | None = None,
) -> Refinement:
    """Derivative-free local minimization of ``objective(w)`` on the simplex, to tolerances.

    The search runs on the effort shares ``s`` (:func:`effort_shares`) when the terms'
    minimum costs ``scales`` are given, else on the raw weights: terms whose costs differ by
    orders of magnitude put a mixture of even shares next to a vertex of the raw weights,
    where a tolerance on the raw weights is a large step in shares. Two terms: bounded
    Brent search on ``s_1`` over ``[0, 1]`` (``xatol = tol``); more: Nelder-Mead on the first
    ``K - 1`` coordinates (initial simplex of edge ``step``), each point projected onto the
    simplex (:func:`simplex_projection`), stopping when the simplex is within ``tol`` in the
    coordinates and ``ftol`` in the objective. ``max_evals`` is a safety limit: a search
    that reaches it is not ``converged``.

    Returns
    -------
    Refinement
    """
    c = None if scales is None else np.asarray(scales, dtype=float)
    start = np.asarray(start, dtype=float)
    x0 = start if c is None else np.asarray(effort_shares(start, c))
    evals = 0

    def weights(x: np.ndarray) -> np.ndarray:
        return x if c is None else shares_to_weights(x, c)

    def f(x: np.ndarray) -> float:
        nonlocal evals
        evals += 1
        return float(objective(weights(x)))

    if start.size == 2:
        out = minimize_scalar(
            lambda x: f(np.array([x, 1.0 - x])),
            bounds=(0.0, 1.0),
            method="bounded",
            options={"xatol": tol, "maxiter": max_evals},
        )
        x = np.array([out.x, 1.0 - out.x])
        return Refinement(weights(x), float(out.fun), evals, out.status == 0)
    simplex0 = [x0[:-1]] + [x0[:-1] + step * e for e in np.eye(x0.size - 1)]

    def g(y: np.ndarray) -> float:
        return f(simplex_projection(np.append(y, 1.0 - y.sum())))

    out = minimize(
        g,
        x0[:-1],
        method="Nelder-Mead",
        options={
            "initial_simplex": np.array(simplex0),
            "xatol": tol,
            "fatol": ftol,
            "maxfev": max_evals,
        },
    )
    x = simplex_projection(np.append(out.x, 1.0 - out.x.sum()))
    return Refinement(weights(x), float(out.fun), evals, out.status == 0)


@dataclass(frozen=True)
class BilevelFit:
    """Result of :func:`bilevel_fit`: the best weights, their ``d_AB``, the landscape
    (``[(w, d_AB or None), ...]`` of the grid), the refinement's evaluations and whether
    it converged (stopped on its tolerances, not on the evaluation budget)."""

    raw_weights: np.ndarray
    distance: float
    landscape: list[tuple[list[float], float | None]] = field(default_factory=list)
    failed: list[list[float]] = field(default_factory=list)
    evaluations: int = 0
    converged: bool = True


@one_blas_thread()
def bilevel_fit(
    objective: Callable[[np.ndarray], float | None],
    k: int,
    *,
    grid: int = 5,
    tol: float = 1e-4,
    ftol: float = D_TOL,
    max_evals: int = MAX_EVALS,
    landscape: Sequence[tuple[Sequence[float], float | None]] | None = None,
    start: np.ndarray | None = None,
    scales: Sequence[float] | None = None,
) -> BilevelFit:
    """Bilevel fit: ``min_w d_AB(w)`` on the simplex, grid then local refinement.

    Parameters
    ----------
    objective : callable
        ``w -> d_AB`` of the optimal movement of ``sum_k w_k F_k`` (None if the solve
        failed: that point is reported in ``failed`` and the best of the rest is used).
    k : int
        Number of terms.
    grid : int
        Points per edge of :func:`simplex_grid`.
    tol, ftol, max_evals :
        Of the refinement (:func:`refine_on_simplex`): tolerances on the weights (shares
        when ``scales`` are given) and on ``d_AB``, and the safety limit on evaluations.
    landscape : sequence, optional
        Grid values already computed (e.g. by jobs); else computed here.
    start : ndarray, optional
        A further candidate start (e.g. the residual fit's weights).
    scales : sequence of float, optional
        The terms' minimum costs ``C*_k``: the refinement runs on the effort shares, and a
        grid of :data:`SHARE_GRID` points per edge of the shares is evaluated too (a grid
        of raw weights leaves the even mixtures of terms of different units between two of
        its points, next to a vertex).

    Notes
    -----
    The refinement runs from the :data:`STARTS` best points (of the grids and ``start``)
    and the best end point is the answer: a search on the simplex can end on a face (a
    share at 0) that is a local minimum only. ``evaluations`` counts the share grid's and
    every refinement's; ``converged``: every refinement stopped on its tolerances.
    """
    if landscape is None:
        landscape = [(w.tolist(), objective(w)) for w in simplex_grid(k, grid)]
    points = [(list(map(float, w)), None if d is None else float(d)) for w, d in landscape]
    failed = [w for w, d in points if d is None]
    ok = [(np.array(w), d) for w, d in points if d is not None]
    if start is not None:
        d0 = objective(np.asarray(start, dtype=float))
        if d0 is not None:
            ok.append((np.asarray(start, dtype=float), float(d0)))
    if not ok:
        raise RuntimeError(f"bilevel fit: every grid point failed ({len(failed)} points)")
    evals = 0
    if scales is not None:
        for x in simplex_grid(k, SHARE_GRID):
            w = shares_to_weights(x, np.asarray(scales, dtype=float))
            d = objective(w)
            evals += 1
            if d is not None:
                ok.append((w, float(d)))

    def safe(w: np.ndarray) -> float:
        d = objective(w)
        return np.inf if d is None else d

    starts = sorted(ok, key=lambda p: p[1])[:STARTS]
    best: tuple[np.ndarray, float] = starts[0]
    converged = True
    for w0, _ in starts:
        out = refine_on_simplex(
            safe,
            w0,
            step=1.0 / (grid - 1) if scales is None else 1.0 / (SHARE_GRID - 1),
            tol=tol,
            ftol=ftol,
            max_evals=max_evals,
            scales=scales,
        )
        evals += out.evaluations
        converged = converged and out.converged
        if out.value < best[1]:
            best = (out.weights, out.value)
    return BilevelFit(best[0], float(best[1]), points, failed, evals, converged)


class MixturePredictor:
    """``w -> d_AB`` of the optimum of ``sum_k w_k F_k`` within the expansion: the inner
    solve of the bilevel fit as a parameter optimization (sec. 2.2, eq. 23) alone.

    Each term is compiled once (:class:`~solver.method.paramopt.ExpansionCost` on
    ``JacobiBasis(m, order)`` with the measured boundary at rest); the mixture's cost,
    gradient and exact Hessian are the weighted sums of the terms', so a new ``w`` costs
    no derivation and no compilation (a hybrid solve compiles every new mixture: about 10 s
    under load, against about 1 s for the solve). Damped Newton
    (:func:`solver.method.paramopt.optimize_coefficients`' method) is warm-started from the optimum
    of the nearest weights solved so far, else (or if that fails) from the measured
    coefficients. The shooting stage of the hybrid method is left
    out: the prediction job at the fitted weights is a full solve.

    Parameters
    ----------
    model : model spec
    terms : sequence of cost specs
    movement : MeasuredMovement
        Supplies the boundary (its estimated ends), the duration and the basis order ``m``.
    order : int
        Expansion order of the predictions.
    gtol : float
        Newton's gradient tolerance, relative to the largest gradient entry of the start
        (the measured coefficients, padded with zeros, for the first weights).
    """

    def __init__(
        self,
        model: Any,
        terms: Sequence[Any],
        movement: MeasuredMovement,
        order: int = 15,
        gtol: float = 1e-8,
    ) -> None:
        basis = JacobiBasis(movement.projection.m, order)
        self.expansion = Expansion(basis, movement.expansion.particular, movement.duration)
        self.funs = _term_costs(model, terms, self.expansion)
        self.movement, self.gtol = movement, gtol
        measured = movement.coefficients
        padded = np.zeros((measured.shape[0], basis.size))
        keep = min(basis.size, measured.shape[1])
        padded[:, :keep] = measured[:, :keep]
        self.start = pack(padded)
        self.solved: list[tuple[np.ndarray, np.ndarray]] = []
        self.t = np.linspace(0.0, movement.duration, PREDICTION_SAMPLES)

    def optimum(self, w: np.ndarray) -> np.ndarray | None:
        """Flat coefficients of the optimum of ``sum_k w_k F_k`` (None: Newton failed)."""
        w = np.asarray(w, dtype=float)
        funs = [(wk, f) for wk, f in zip(w, self.funs, strict=True) if wk > 0]

        class Mixture:
            def __call__(self, u: np.ndarray) -> tuple[float, np.ndarray]:
                parts = [(wk, f(u)) for wk, f in funs]
                return sum(wk * c for wk, (c, _) in parts), sum(wk * g for wk, (_, g) in parts)

            def hessian(self, u: np.ndarray) -> np.ndarray:
                return cast("np.ndarray", sum(wk * f.hessian(u) for wk, f in funs))

        starts = [self.start]
        if self.solved:
            starts.insert(0, min(self.solved, key=lambda p: float(np.abs(p[0] - w).sum()))[1])
        mixture = Mixture()
        for u0 in starts:
            scale = max(float(np.max(np.abs(mixture(u0)[1]))), 1e-300)
            out = _damped_newton(mixture, u0, self.gtol * scale, 50)  # type: ignore[arg-type]
            if out.success:
                break
        else:
            return None
        self.solved.append((w, out.x))
        return np.asarray(out.x)

    def trajectory(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``(t, q)`` of the optimum at :data:`PREDICTION_SAMPLES` times (``q`` rows per
        time, as a result's trajectory), or None."""
        u = self.optimum(w)
        if u is None:
            return None
        c = unpack(u, self.movement.values.shape[0])
        return self.t, self.expansion.jet(self.t, c, 0)[0].T

    def __call__(self, w: np.ndarray) -> float | None:
        """``d_AB`` (eq. 22) between the optimum and the measured movement (None: failed)."""
        out = self.trajectory(w)
        return None if out is None else predicted_distance(self.movement, *out)

    def min_costs(self) -> list[float] | None:
        """Each term's cost at its own optimum within the expansion, ``C*_k`` (None: a
        term's optimum failed)."""
        out = []
        for k, fun in enumerate(self.funs):
            u = self.optimum(np.eye(len(self.funs))[k])
            if u is None:
                return None
            out.append(float(fun(u)[0]))
        return out


def bilevel_uncertainty(
    predictor: MixturePredictor, raw_weights: np.ndarray, scales: Sequence[float]
) -> tuple[np.ndarray, np.ndarray] | None:
    """Standard deviations of the bilevel answer's shares and raw weights, by the delta
    method through the in-expansion predictor.

    The bilevel fit minimizes ``|c - u(theta)|^2`` (eq. 22) over the shares, ``theta``
    all but the largest (that one is ``1 - sum theta``), where ``c`` are the measured
    coefficients, of covariance ``sigma^2 P^-1`` (``P``:
    :attr:`MeasuredMovement.precision`, ``sigma``: the samples' noise,
    :attr:`MeasuredMovement.noise`) and ``u(theta)`` the predicted optimum's coefficients
    on the same basis. To first order ``theta - theta* = (J^T J)^-1 J^T (c - u(theta*))``
    with ``J = du/dtheta`` (central differences of step :data:`JACOBIAN_STEP`, forward at
    a face of the simplex), so ``cov theta = sigma^2 (J^T J)^-1 J^T P^-1 J (J^T J)^-1``;
    the raw weights' follows by the Jacobian of :func:`shares_to_weights`. At a vertex or
    an edge this is the spread of the unconstrained estimate, not the zero spread of an
    optimum pinned to the face. Infinite where ``J^T J`` is singular (a direction of the
    shares that does not change the prediction); ``None`` if a prediction fails.
    """
    c = np.asarray(scales, dtype=float)
    shares = np.asarray(effort_shares(raw_weights, c))
    k = shares.size
    pivot = int(np.argmax(shares))
    free = [j for j in range(k) if j != pivot]
    lift = np.zeros((k, k - 1))  # shares = shares* + lift @ (theta - theta*)
    lift[free, np.arange(k - 1)] = 1.0
    lift[pivot] = -1.0

    def coefficients(delta: np.ndarray) -> np.ndarray | None:
        full = np.clip(shares + lift @ delta, 0.0, None)
        out = predictor.trajectory(shares_to_weights(full, c))
        return None if out is None else pack(predicted_coefficients(predictor.movement, *out))

    columns = []
    for j in range(k - 1):
        step = np.zeros(k - 1)
        step[j] = JACOBIAN_STEP
        back = step if shares[free[j]] >= JACOBIAN_STEP else np.zeros(k - 1)
        hi, lo = coefficients(step), coefficients(-back)
        if hi is None or lo is None:
            return None
        columns.append((hi - lo) / (JACOBIAN_STEP + back[j]))
    jac = np.column_stack(columns)
    normal = jac.T @ jac
    if np.linalg.cond(normal) > 1e12:
        inf = np.full(k, np.inf)
        return inf, inf
    normal_inv = np.linalg.inv(normal)
    sandwich = normal_inv @ jac.T @ np.linalg.solve(predictor.movement.precision, jac)
    cov_theta = predictor.movement.noise.sigma**2 * sandwich @ normal_inv
    cov_s = lift @ cov_theta @ lift.T
    x = shares / c
    total = x.sum()
    dw = np.diag(1.0 / (c * total)) - np.outer(x / total**2, 1.0 / c)
    cov_w = dw @ cov_s @ dw.T
    return np.sqrt(np.clip(np.diag(cov_s), 0, None)), np.sqrt(np.clip(np.diag(cov_w), 0, None))


# --- helpers shared by the in-process and the service fits ------------------------------


def effort_shares(
    raw_weights: Sequence[float] | np.ndarray, min_costs: Sequence[float] | np.ndarray
) -> list[float]:
    """``s_k = w_k C*_k / sum_j w_j C*_j``: raw weights as shares of effort, each term
    divided by its own minimum cost ``C*_k`` for the task."""
    x = np.asarray(raw_weights, dtype=float) * np.asarray(min_costs, dtype=float)
    total = x.sum()
    return (x / total).tolist() if total > 0 else [float("nan")] * x.size


def share_spread(
    raw_weights: Sequence[float], raw_sd: Sequence[float], min_costs: Sequence[float]
) -> list[float]:
    """Standard deviations of the effort shares (:func:`effort_shares`) of raw weights with
    independent standard deviations ``raw_sd``, to first order:
    ``ds_i/dw_j = C*_j (delta_ij X - x_i) / X^2`` (``x = w C*``, ``X = sum x``)."""
    w, sd = np.asarray(raw_weights, dtype=float), np.asarray(raw_sd, dtype=float)
    c = np.asarray(min_costs, dtype=float)
    x = w * c
    total = x.sum()
    jac = (np.diag(np.full(w.size, total)) - x[:, None]) * c[None, :] / total**2
    return [float(v) for v in np.sqrt((jac**2) @ sd**2)]


def mixture_cost(terms: Sequence[dict[str, Any]], weights: Sequence[float]) -> dict[str, Any]:
    """The cost spec of ``sum_k w_k F_k`` (terms as JSON), zero-weight terms dropped (a sum
    needs a positive weight on its highest order; one remaining term is that cost alone)."""
    kept = [(float(w), c) for w, c in zip(weights, terms, strict=True) if w > 1e-12]
    if len(kept) == 1:
        return kept[0][1]
    return {"type": "sum", "terms": [{"weight": w, "cost": c} for w, c in kept]}


def predicted_distance(
    movement: MeasuredMovement, t: Sequence[float] | np.ndarray, q: Sequence[Any] | np.ndarray
) -> float:
    """``d_AB`` (eq. 22) between the measured coefficients and a predicted movement's
    samples (rows of ``q`` per time) projected on the same basis, order and duration."""
    return distance(predicted_coefficients(movement, t, q), movement.coefficients)


def predicted_coefficients(
    movement: MeasuredMovement, t: Sequence[float] | np.ndarray, q: Sequence[Any] | np.ndarray
) -> np.ndarray:
    """A predicted movement's samples (rows of ``q`` per time) projected on the measured
    movement's basis, order and duration; shape (n, order + 1)."""
    p = movement.projection
    pred = project_trajectory(
        np.asarray(t),
        np.asarray(q, dtype=float).T,
        m=p.m,
        order=p.order,
        duration=movement.duration,
    )
    return np.asarray(pred.values)


def joint_rms(
    movement: MeasuredMovement, t: Sequence[float] | np.ndarray, q: Sequence[Any] | np.ndarray
) -> float:
    """Joint-angle RMS (rad) between the measured samples and a predicted movement
    (rows of ``q`` per time, linearly interpolated at the sample times)."""
    rows = np.asarray(q, dtype=float)
    pred = np.array([np.interp(movement.t, t, rows[:, i]) for i in range(rows.shape[1])])
    return float(np.sqrt(np.mean((pred - movement.values) ** 2)))
