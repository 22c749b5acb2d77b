"""Parameter optimization (sec. 2.2): minimize eq. 23 over the expansion coefficients.

The cost ``C(u) = T int_0^1 F(t, q_N, ..., q_N^(m)) dtau`` is computed by Gauss-Legendre
quadrature; its exact gradient is

    dC/dc_il = T sum_q w_q sum_r (dF/dq_i^(r))(tau_q) (d^r phi_l/dtau^r)(tau_q) / T^r,

with ``dF/dq^(r)`` from forward-mode AD. BFGS (SciPy) runs for orders N = N_min, ...,
N_max, each warm-started from the previous optimum padded with zeros; order N_min starts
from small random perturbations around zero with a fixed seed.

Flat layout of the unknown vector (the one pack/unpack pair is :func:`pack` and
:func:`unpack`): coefficients of coordinate 0, then coordinate 1, ...; shape (n * size,).

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.optimize import OptimizeResult, minimize

from .basis import Expansion, FourierBasis, JacobiBasis, gauss_legendre
from .euler_lagrange import CompiledLagrangian

__all__ = [
    "ParamOptResult",
    "optimize_coefficients",
    "make_expansion_factory",
    "pack",
    "unpack",
    "ExpansionCost",
]


def pack(coefficients: np.ndarray) -> np.ndarray:
    """(n, size) coefficients -> flat unknown vector."""
    return np.ascontiguousarray(coefficients).reshape(-1)


def unpack(u: np.ndarray, n: int) -> np.ndarray:
    """Flat unknown vector -> (n, size) coefficients."""
    return u.reshape(n, -1)


@dataclass
class ParamOptResult:
    """Outcome of the parameter optimization.

    Attributes
    ----------
    expansion : Expansion
        Expansion at the final order.
    coefficients : ndarray, shape (n, size)
    cost : float
        Eq. 23 at the optimum.
    order : int
        Final expansion order N.
    iterations : int
        BFGS iterations summed over all orders.
    converged : bool
        Whether BFGS met its gradient tolerance at the final order.
    message : str
    history : list of (int, float)
        (order, cost) after each order.
    cancelled : bool
    """

    expansion: Expansion
    coefficients: np.ndarray
    cost: float
    order: int
    iterations: int
    converged: bool
    message: str
    history: list[tuple[int, float]] = field(default_factory=list)
    cancelled: bool = False


def _quadrature_points(order: int, m: int, requested: int | None) -> int:
    return requested or max(64, 3 * (order + 2 * m) + 24)


class ExpansionCost:
    """Cost eq. 23, its exact gradient and Hessian as functions of the flat coefficients.

    Parameters
    ----------
    lagrangian : CompiledLagrangian
    expansion : Expansion
    quadrature_points : int, optional

    Notes
    -----
    With ``B_r = d^r phi / dt^r`` at the quadrature nodes, the gradient is
    ``sum_r B_r^T (w * dF/dq^(r))`` and the Hessian ``sum_{r,s} B_r^T diag(w d2F/dq^(r)dq^(s)) B_s``
    (per coordinate pair); F's derivatives come from forward-mode AD.
    """

    def __init__(
        self, lagrangian: CompiledLagrangian, expansion: Expansion, quadrature_points: int | None = None
    ) -> None:
        m, T = lagrangian.m, expansion.duration
        basis = expansion.basis
        tau, w = gauss_legendre(_quadrature_points(basis.order, m, quadrature_points))
        self.lagrangian, self.n, self.m = lagrangian, expansion.n, m
        self.t = tau * T
        self.mats = np.stack([basis.matrix(tau, r) / T**r for r in range(m + 1)])
        base = expansion.particular_jet(tau, m)
        for r in range(m + 1):
            base[r] /= T**r
        self.base = base
        self.weights = w * T
        self._last: tuple[bytes, object] | None = None

    def _derivatives(self, u: np.ndarray, second_order: bool):
        key = u.tobytes()
        if self._last is not None and self._last[0] == key and (self._last[1].h is not None or not second_order):
            return self._last[1]
        c = unpack(u, self.n)
        jet = self.base + np.einsum("il,rql->riq", c, self.mats)
        d = self.lagrangian.derivatives(self.t, jet, second_order=second_order)
        self._last = (key, d)
        return d

    def __call__(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        """Cost and gradient."""
        d = self._derivatives(u, False)
        m, n = self.m, self.n
        g = (d.g * self.weights).reshape(m + 1, n, -1)
        grad = np.einsum("riq,rql->il", g, self.mats)
        return float(np.dot(d.v, self.weights)), pack(grad)

    def hessian(self, u: np.ndarray) -> np.ndarray:
        """Exact Hessian, shape (n size, n size)."""
        d = self._derivatives(u, True)
        m, n = self.m, self.n
        h = (d.h * self.weights).reshape(m + 1, n, m + 1, n, -1)
        left = np.einsum("risjq,rql->iljsq", h, self.mats)
        hc = np.einsum("iljsq,sqk->iljk", left, self.mats)
        size = self.mats.shape[2]
        return hc.reshape(n * size, n * size)


def _damped_newton(fun: ExpansionCost, u0: np.ndarray, gtol: float, max_iter: int) -> OptimizeResult:
    """Newton's method with the exact Hessian, Levenberg-damped until the cost decreases.

    The step solves ``(H + mu I) du = -g`` by Cholesky; ``mu`` grows tenfold while the
    matrix is not positive definite or the step does not lower the cost, and shrinks after a
    successful step. Stops when ``max |g| <= gtol``.
    """
    u = u0.copy()
    cost, grad = fun(u)
    mu = 0.0
    it = 0
    message = "gradient below tolerance"
    while np.max(np.abs(grad)) > gtol:
        if it == max_iter:
            message = "iteration limit"
            break
        it += 1
        hess = fun.hessian(u)
        scale = max(float(np.max(np.abs(np.diag(hess)))), 1e-300)
        while True:
            try:
                chol = np.linalg.cholesky(hess + mu * scale * np.eye(u.size))
                step = -np.linalg.solve(chol.T, np.linalg.solve(chol, grad))
                trial_cost, trial_grad = fun(u + step)
                if np.isfinite(trial_cost) and trial_cost <= cost:
                    break
            except np.linalg.LinAlgError:
                pass
            mu = max(10.0 * mu, 1e-12)
            if mu > 1e8:
                return OptimizeResult(x=u, fun=cost, jac=grad, nit=it, success=False,
                                      message="no descent step (Hessian damping exhausted)")
        u, cost, grad = u + step, trial_cost, trial_grad
        mu = mu / 100.0 if mu > 1e-10 else 0.0
    return OptimizeResult(x=u, fun=cost, jac=grad, nit=it, success=message.startswith("gradient"),
                          message=message)


def optimize_coefficients(
    lagrangian: CompiledLagrangian,
    make_expansion: Callable[[int], Expansion],
    *,
    order_min: int,
    order_max: int,
    order_step: int = 1,
    max_iter: int = 2000,
    seed: int = 0,
    method: str = "bfgs",
    quadrature_points: int | None = None,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> ParamOptResult:
    """Successive minimization of eq. 23 for N = order_min .. order_max (sec. 2.2).

    Parameters
    ----------
    lagrangian : CompiledLagrangian
    make_expansion : callable
        ``make_expansion(N)`` returns the :class:`Expansion` of order N.
    order_min, order_max, order_step : int
        Orders visited; the last is always ``order_max``.
    max_iter : int
        BFGS iteration limit per order.
    seed : int
        Seed of the random initial coefficients at ``order_min``.
    method : {"bfgs", "newton"}
        SciPy's BFGS, or damped Newton with the exact Hessian (:func:`_damped_newton`).
    quadrature_points : int, optional
        Gauss-Legendre points; default grows with N.
    progress : callable, optional
        Called with ``{"stage": "paramopt", "order": N, "cost": C}`` after each order.
    should_stop : callable, optional
        Polled between orders; True stops with ``cancelled=True``.

    Returns
    -------
    ParamOptResult
    """
    orders = list(range(order_min, order_max + 1, order_step))
    if orders[-1] != order_max:
        orders.append(order_max)
    rng = np.random.default_rng(seed)
    coeffs: np.ndarray | None = None
    history: list[tuple[int, float]] = []
    iterations = 0
    result = None
    expansion = make_expansion(orders[0])
    for order in orders:
        expansion = make_expansion(order)
        n, size = expansion.n, expansion.basis.size
        if coeffs is None:
            coeffs = 1e-3 * rng.standard_normal((n, size))
        else:
            padded = np.zeros((n, size))
            padded[:, : coeffs.shape[1]] = coeffs
            coeffs = padded
        fun = ExpansionCost(lagrangian, expansion, quadrature_points)
        c0, g0 = fun(pack(coeffs))
        gtol = 1e-9 * max(1.0, abs(c0), float(np.max(np.abs(g0))))
        if method == "newton":
            result = _damped_newton(fun, pack(coeffs), gtol, max_iter)
        else:
            result = minimize(
                fun, pack(coeffs), jac=True, method="BFGS", options={"gtol": gtol, "maxiter": max_iter}
            )
        coeffs = unpack(result.x, n).copy()
        iterations += int(result.nit)
        history.append((order, float(result.fun)))
        if progress:
            progress({"stage": "paramopt", "order": order, "cost": float(result.fun)})
        if should_stop and should_stop():
            return ParamOptResult(
                expansion, coeffs, float(result.fun), order, iterations, False,
                "cancelled", history, cancelled=True,
            )
    assert result is not None and coeffs is not None
    return ParamOptResult(
        expansion, coeffs, float(result.fun), orders[-1], iterations,
        bool(result.success), str(result.message), history,
    )


def make_expansion_factory(
    kind: str, m: int, particular: np.ndarray, duration: float
) -> Callable[[int], Expansion]:
    """``N -> Expansion`` for the discrete (Jacobi, eq. 5) or rhythmic (Fourier, eq. 17) scheme."""
    if kind == "discrete":
        return lambda order: Expansion(JacobiBasis(m, order), particular, duration)
    return lambda order: Expansion(FourierBasis(order), particular, duration)
