"""Parameter optimization (sec. 2.2): minimize eq. 23 over the expansion coefficients.

The cost ``C(u) = T int_0^1 F(t, q_N, ..., q_N^(m)) dtau`` is computed by Gauss-Legendre
quadrature; its exact gradient is

    dC/dc_il = T sum_q w_q sum_r (dF/dq_i^(r))(tau_q) (d^r phi_l/dtau^r)(tau_q) / T^r,

with ``dF/dq^(r)`` from the compiled backend (:mod:`solver.derivation.kernels`) or forward-mode AD.
The default minimizer is damped Newton with the exact Hessian over doubling orders, stopped
when the coefficients have converged; the paper's BFGS (SciPy) over N = N_min, ..., N_max
is ``method="bfgs"``. Each order is warm-started from the previous optimum padded with
zeros; order N_min starts from small random perturbations around zero with a fixed seed.

Flat layout of the unknown vector (the one pack/unpack pair is :func:`pack` and
:func:`unpack`): coefficients of coordinate 0, then coordinate 1, ...; shape (n * size,).

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np

if TYPE_CHECKING:
    from scipy.optimize import OptimizeResult

from solver.contract.status import Status
from solver.derivation.autodiff import Dual
from solver.derivation.euler_lagrange import CompiledLagrangian
from solver.expansion.basis import Expansion, basis_for, gauss_legendre
from solver.method.stopping import IterationMonitor, unbounded_direction
from solver.support.control import Control

__all__ = [
    "COEFFICIENT_TOL",
    "ParamOptResult",
    "coefficients_converged",
    "newton_orders",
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
        The optimizer's own words.
    history : list of (int, float)
        (order, cost) after each order.
    cancelled : bool
    stopped : str
        Why the optimization ended early: ``""`` (it did not), ``"cancelled"``,
        ``"time_limit"`` or ``"unbounded"`` (the cost runs away along a direction of
        negative curvature, :func:`unbounded_direction`).
    status : Status
        The stage's status (:data:`solver.contract.status.MESSAGES`, stage ``paramopt``):
        ``CONVERGED``, ``MAX_ITERATIONS``, ``DIVERGED``, ``CANCELLED``, ``TIME_LIMIT`` or
        ``UNBOUNDED``.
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
    stopped: str = ""
    status: Status = Status.CONVERGED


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
        self,
        lagrangian: CompiledLagrangian,
        expansion: Expansion,
        quadrature_points: int | None = None,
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
        # design[q, (r, i), (i, l)] = d^r phi_l / dt^r (tau_q): the jet is linear in the
        # coefficients, so gradient and Hessian are products with this one matrix
        n, size, k = self.n, self.mats.shape[2], (m + 1) * self.n
        design = np.zeros((tau.size, m + 1, n, n, size))
        for i in range(n):
            design[:, :, i, i, :] = np.moveaxis(self.mats, 1, 0)
        self.design = design.reshape(tau.size, k, n * size)
        self._last: tuple[bytes, Dual] | None = None

    def with_particular(self, expansion: Expansion) -> ExpansionCost:
        """The same cost on ``expansion``, which must have this one's basis and duration
        (only the particular part, the boundary, differs): the quadrature and the design
        matrices are shared, not recomputed."""
        out = copy.copy(self)
        tau = self.t / expansion.duration
        base = expansion.particular_jet(tau, self.m)
        for r in range(self.m + 1):
            base[r] /= expansion.duration**r
        out.base, out._last = base, None
        return out

    def _derivatives(self, u: np.ndarray, second_order: bool) -> Dual:
        key = u.tobytes()
        if (
            self._last is not None
            and self._last[0] == key
            and (self._last[1].h is not None or not second_order)
        ):
            return self._last[1]
        c = unpack(u, self.n)
        jet = self.base + np.swapaxes(self.mats @ c.T, 1, 2)
        d = self.lagrangian.derivatives(self.t, jet, second_order=second_order)
        self._last = (key, d)
        return d

    def __call__(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        """Cost and gradient."""
        d = self._derivatives(u, False)
        g = (d.g * self.weights).T.reshape(-1)  # (q, (r, i))
        grad = g @ self.design.reshape(g.size, -1)
        return float(np.dot(d.v, self.weights)), grad

    def hessian(self, u: np.ndarray) -> np.ndarray:
        """Exact Hessian, shape (n size, n size): ``sum_q D_q^T (w_q d2F(tau_q)) D_q``,
        computed per block of the design (``D`` is block diagonal over the coordinates:
        ``B_r`` for each), not with the dense ``D``."""
        d = self._derivatives(u, True)
        m1, n, size = self.m + 1, self.n, self.mats.shape[2]
        h = (d.hessian * self.weights).reshape(m1, n, m1, n, -1)  # (r, i, s, j, q)
        left = np.einsum("risjq,sqp->riqjp", h, self.mats, optimize=True)
        out = np.einsum("rql,riqjp->iljp", self.mats, left, optimize=True)
        return cast("np.ndarray", out.reshape(n * size, n * size))


@dataclass
class NewtonResult:
    """Outcome of :func:`_damped_newton`, with the fields of SciPy's ``OptimizeResult`` that
    the order loop reads (a local type: importing ``scipy.optimize`` costs half a second of
    a cold start, and only the BFGS path needs it)."""

    x: np.ndarray
    fun: float
    jac: np.ndarray | None = None
    nit: int = 0
    success: bool = False
    message: str = ""


def _damped_newton(
    fun: ExpansionCost,
    u0: np.ndarray,
    gtol: float,
    max_iter: int,
    callback: Callable[[NewtonResult], None] | None = None,
) -> NewtonResult:
    """Newton's method with the exact Hessian, Levenberg-damped until the cost decreases.

    The step solves ``(H + mu I) du = -g`` by Cholesky; ``mu`` grows tenfold while the
    matrix is not positive definite or the step does not lower the cost, and shrinks after a
    successful step. Stops when ``max |g| <= gtol``, when ``callback`` (called after
    every step with the current ``x`` and ``fun``, as SciPy's) raises ``StopIteration``, or
    when the Hessian is indefinite along a direction in which the cost is unbounded below
    (:func:`solver.method.stopping.unbounded_direction`, checked at the first indefinite step and
    every fifth after it). It also stops, successfully, when the full Newton step would
    lower the cost by less than :data:`ROUNDOFF` times the cost: the gradient is then at its
    round-off floor, which can lie above ``gtol`` when its terms cancel (mctc-h-T1-T6 at
    N = 4: max |g| 2.7e-6 against a tolerance of 2.2e-7, predicted decrease 1e-18).
    """
    u = u0.copy()
    cost, grad = fun(u)
    mu = 0.0
    it = 0
    indefinite = 0
    message = "gradient below tolerance"

    def stop(message: str, success: bool = False) -> NewtonResult:
        return NewtonResult(x=u, fun=cost, jac=grad, nit=it, success=success, message=message)

    while np.max(np.abs(grad)) > gtol:
        if it == max_iter:
            message = "iteration limit"
            break
        it += 1
        hess = fun.hessian(u)
        scale = max(float(np.max(np.abs(np.diag(hess)))), 1e-300)
        if mu == 0.0 and not _positive_definite(hess):
            indefinite += 1
            if indefinite % 5 == 1 and unbounded_direction(fun, u)[0]:
                return stop("indefinite Hessian along which the cost is unbounded")
        while True:
            try:
                chol = np.linalg.cholesky(hess + mu * scale * np.eye(u.size))
                step = -np.linalg.solve(chol.T, np.linalg.solve(chol, grad))
                if mu == 0.0 and -0.5 * float(grad @ step) <= ROUNDOFF * max(1.0, abs(cost)):
                    return stop(ROUNDOFF_MESSAGE, success=True)
                trial_cost, trial_grad = fun(u + step)
                if np.isfinite(trial_cost) and trial_cost <= cost:
                    break
            except np.linalg.LinAlgError:
                pass
            mu = max(10.0 * mu, 1e-12)
            if mu > 1e8:
                return stop("no descent step (Hessian damping exhausted)")
        u, cost, grad = u + step, trial_cost, trial_grad
        mu = mu / 100.0 if mu > 1e-10 else 0.0
        if callback is not None:
            try:
                callback(NewtonResult(x=u, fun=cost))
            except StopIteration:
                message = "stopped by callback"
                break
    return stop(message, success=message.startswith("gradient"))


#: Newton has converged when its full step predicts a relative cost decrease below this.
ROUNDOFF = 1e-15
ROUNDOFF_MESSAGE = "cost decrease below round-off"


def _positive_definite(matrix: np.ndarray) -> bool:
    try:
        np.linalg.cholesky(matrix)
    except np.linalg.LinAlgError:
        return False
    return True


#: Coefficients have converged when raising the order changes none of them, and adds none,
#: by more than this times the largest coefficient (:func:`coefficients_converged`).
COEFFICIENT_TOL = 1e-10

#: Newton stops early only at orders from this one on: below it, symmetry can make
#: successive orders agree trivially (the cloverleaf's first harmonics are all zero).
MIN_CONVERGED_ORDER = 8


def coefficients_converged(
    previous: np.ndarray, current: np.ndarray, tol: float = COEFFICIENT_TOL
) -> bool:
    """Whether the expansion has converged between two orders.

    Parameters
    ----------
    previous : ndarray, shape (n, size_lo)
        Optimal coefficients at the lower order.
    current : ndarray, shape (n, size_hi)
        Optimal coefficients at the higher order (``size_hi >= size_lo``).
    tol : float

    Returns
    -------
    bool
        ``max |current - padded previous| <= tol * max(1, max |current|)``: the common
        coefficients agree and the added ones are negligible.
    """
    padded = np.zeros_like(current)
    padded[:, : previous.shape[1]] = previous
    return bool(np.max(np.abs(current - padded)) <= tol * max(1.0, float(np.max(np.abs(current)))))


def newton_orders(order_min: int, order_max: int, order_step: int) -> list[int]:
    """Orders Newton visits: doubling (by ``order_step`` at least) up to ``order_max``."""
    orders = [order_min]
    while orders[-1] < order_max:
        orders.append(min(order_max, max(orders[-1] + order_step, 2 * orders[-1])))
    return orders


def _ladder(order_min: int, order_max: int, order_step: int) -> list[int]:
    """The paper's successive orders N = order_min, order_min + step, ..., order_max."""
    orders = list(range(order_min, order_max + 1, order_step))
    if orders[-1] != order_max:
        orders.append(order_max)
    return orders


def optimize_coefficients(
    lagrangian: CompiledLagrangian,
    make_expansion: Callable[[int], Expansion],
    *,
    order_min: int,
    order_max: int,
    order_step: int = 1,
    max_iter: int = 2000,
    seed: int = 0,
    method: str = "newton",
    quadrature_points: int | None = None,
    control: Control | None = None,
) -> ParamOptResult:
    """Successive minimization of eq. 23 over increasing orders N (sec. 2.2).

    Parameters
    ----------
    lagrangian : CompiledLagrangian
    make_expansion : callable
        ``make_expansion(N)`` returns the :class:`Expansion` of order N.
    order_min, order_max, order_step : int
        ``bfgs`` visits N = order_min, order_min + step, ..., order_max (the paper);
        ``newton`` visits :func:`newton_orders` and stops at the first order whose
        coefficients have converged (:func:`coefficients_converged`), at most order_max.
    max_iter : int
        Iteration limit per order.
    seed : int
        Seed of the random initial coefficients at ``order_min``.
    method : {"newton", "bfgs"}
        Damped Newton with the exact Hessian (:func:`_damped_newton`; at an order where
        it does not converge, BFGS takes over from the same start), or SciPy's BFGS at
        every order of the ladder, as in the paper.
    quadrature_points : int, optional
        Gauss-Legendre points; default grows with N.
    control : Control, optional
        Receives ``{"stage": "paramopt", "order": N, "cost": C}`` after each order; its
        cancel check and deadline are asked after every iteration (``stopped`` is
        ``"cancelled"`` or ``"time_limit"``).

    Notes
    -----
    An order that ends without convergence is checked for a cost unbounded below
    (:func:`solver.method.stopping.unbounded_direction`); coefficients growing a million-fold
    within an order end it early (:class:`solver.method.stopping.IterationMonitor`).

    Returns
    -------
    ParamOptResult
    """
    if method not in ("newton", "bfgs"):
        raise ValueError(f"paramopt must be 'newton' or 'bfgs', got {method!r}")
    newton = method == "newton"
    orders = (
        newton_orders(order_min, order_max, order_step)
        if newton
        else _ladder(order_min, order_max, order_step)
    )
    rng = np.random.default_rng(seed)
    coeffs: np.ndarray | None = None
    history: list[tuple[int, float]] = []
    iterations = 0
    result = None
    expansion = make_expansion(orders[0])
    control = control or Control()
    monitor = IterationMonitor(control)
    for order in orders:
        expansion = make_expansion(order)
        n, size = expansion.n, expansion.basis.size
        previous = coeffs
        if coeffs is None:
            coeffs = 1e-3 * rng.standard_normal((n, size))
        else:
            padded = np.zeros((n, size))
            padded[:, : coeffs.shape[1]] = coeffs
            coeffs = padded
        fun = ExpansionCost(lagrangian, expansion, quadrature_points)
        c0, g0 = fun(pack(coeffs))
        gtol = 1e-9 * max(1.0, abs(c0), float(np.max(np.abs(g0))))
        monitor.start(pack(coeffs))
        result = _damped_newton(fun, pack(coeffs), gtol, max_iter, monitor) if newton else None
        if result is None or (
            not result.success and not monitor.reason and not unbounded_direction(fun, result.x)[0]
        ):
            start = pack(coeffs)
            if result is not None:
                iterations += int(result.nit)
                monitor.start(start)
            from scipy.optimize import minimize

            result = minimize(
                fun,
                start,
                jac=True,
                method="BFGS",
                callback=monitor,
                options={"gtol": gtol, "maxiter": max_iter},
            )
        coeffs = unpack(result.x, n).copy()
        iterations += int(result.nit)
        history.append((order, float(result.fun)))
        control.report(stage="paramopt", order=order, cost=float(result.fun))
        reason = monitor.reason or monitor.check()
        if reason in ("", "runaway") and not result.success:
            unbounded, lam = unbounded_direction(fun, result.x)
            if unbounded:
                reason = "unbounded"
                result.message = (
                    f"the cost is unbounded below at order {order}: the Hessian of eq. 23 has "
                    f"the eigenvalue {lam:.4g} and the cost falls to {float(result.fun):.6g} and "
                    "beyond along its eigenvector"
                )
        if reason in ("cancelled", "time_limit", "unbounded"):
            return ParamOptResult(
                expansion,
                coeffs,
                float(result.fun),
                order,
                iterations,
                False,
                reason if reason != "unbounded" else str(result.message),
                history,
                cancelled=reason == "cancelled",
                stopped=reason,
                status=Status[reason.upper()],
            )
        if (
            newton
            and previous is not None
            and order >= MIN_CONVERGED_ORDER
            and result.success
            and coefficients_converged(previous, coeffs)
        ):
            break
    assert result is not None and coeffs is not None
    return ParamOptResult(
        expansion,
        coeffs,
        float(result.fun),
        history[-1][0],
        iterations,
        bool(result.success),
        str(result.message),
        history,
        status=_status(result),
    )


def _status(result: NewtonResult | OptimizeResult) -> Status:
    """Status of the minimizer's result at the final order (SciPy's ``status`` 1 or the
    damped Newton's ``"iteration limit"``: its iteration limit; any other failure: no
    descent step, as SciPy's precision loss)."""
    if result.success:
        return Status.CONVERGED
    if getattr(result, "status", None) == 1 or result.message == "iteration limit":
        return Status.MAX_ITERATIONS
    return Status.DIVERGED


def make_expansion_factory(
    kind: str, m: int, particular: np.ndarray, duration: float, basis: str | None = None
) -> Callable[[int], Expansion]:
    """``N -> Expansion`` in the basis for the boundary type ``kind``: ``basis`` by name, or
    the registered default (:func:`~solver.expansion.basis.basis_for`: Jacobi, eq. 5, for
    discrete movements; Fourier, eq. 17, for rhythmic ones)."""
    cls = basis_for(kind, basis)
    return lambda order: Expansion(cls.create(m, order), particular, duration)
