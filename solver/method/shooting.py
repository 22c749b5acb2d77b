"""Multiple shooting (sec. 2.3, eqs 40-46) on the canonical Euler-Lagrange system.

Unknowns: the node states ``s_0, ..., s_p`` (each of dimension ``D = 2mn``, canonical
layout of :mod:`solver.derivation.euler_lagrange`), flattened node by node (:func:`pack_nodes`,
:func:`unpack_nodes` are the one pair that slices it). Equations (eq. 45): the continuity
defects ``Y(t_{k+1}; t_k, s_k) - s_{k+1}`` and the boundary conditions ``R(s_0, s_p)``.

All p subintervals are integrated at once, vectorized, by the explicit 8th-order
Dormand-Prince tableau (DOP853) with fixed steps; the Jacobian blocks ``dY/ds_k`` are the
exact derivatives of that discrete flow (internal differentiation), so Newton converges
quadratically. The block-bidiagonal Jacobian is factorized by a sparse LU.

Boundary conditions in canonical variables:

- discrete (eqs 30-31): ``q^(j)(0)``, ``q^(j)(T)`` for ``j < m`` are the first ``mn``
  components of ``s_0`` and ``s_p``;
- rhythmic (eqs 33-35): ``q(0) = q0``, ``q(T) = qf`` and periodicity of
  ``q', ..., q^(m-1)`` and of ``P_2, ..., P_m``. For a Lagrangian invariant under
  ``q -> q + (qf - q0)`` (checked by :func:`solver.method.hybrid.solve`) this is equivalent to the
  periodicity of ``q', ..., q^(2m-2)`` of eq. 35 and it is the natural (transversality)
  condition of the variational problem.

References
----------
Biess A, Nagurka M, Flash T (2006) Biological Cybernetics 94:373-391.
Stoer J, Bulirsch R (1980) Introduction to numerical analysis. Springer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple, cast

import numpy as np
import scipy.sparse as sparse
from scipy.sparse.linalg import splu

from solver.contract.status import Status
from solver.derivation.euler_lagrange import CompiledLagrangian
from solver.formulation.problem import BoundaryKind
from solver.method import dop853 as _dop
from solver.support.control import Control

__all__ = [
    "BoundaryConditions",
    "ShootingResult",
    "conditioning",
    "flow",
    "interval_sensitivity",
    "multiple_shooting",
    "pack_nodes",
    "rising_residual",
    "unpack_nodes",
]

_STAGES = _dop.N_STAGES
_A = _dop.A
_B = _dop.B
_C = _dop.C


def pack_nodes(nodes: np.ndarray) -> np.ndarray:
    """(p + 1, D) node states -> flat unknown vector."""
    return np.ascontiguousarray(nodes).reshape(-1)


def unpack_nodes(s: np.ndarray, dim: int) -> np.ndarray:
    """Flat unknown vector -> (p + 1, D) node states."""
    return s.reshape(-1, dim)


@dataclass(frozen=True)
class BoundaryConditions:
    """Linear boundary conditions ``R = A0 s_0 + Ap s_p - c = 0`` (eq. 44).

    Attributes
    ----------
    a0, ap : ndarray, shape (D, D)
    c : ndarray, shape (D,)
    """

    a0: np.ndarray
    ap: np.ndarray
    c: np.ndarray

    @classmethod
    def build(
        cls, kind: BoundaryKind, m: int, n: int, start: np.ndarray, end: np.ndarray
    ) -> BoundaryConditions:
        """Conditions for discrete (``start``, ``end``: (m, n)) or rhythmic ((1, n)) movements."""
        dim, mn = 2 * m * n, m * n
        a0 = np.zeros((dim, dim))
        ap = np.zeros((dim, dim))
        c = np.zeros(dim)
        if kind is BoundaryKind.DISCRETE:
            a0[np.arange(mn), np.arange(mn)] = 1.0
            ap[mn + np.arange(mn), np.arange(mn)] = 1.0
            c[:mn] = np.asarray(start).reshape(-1)
            c[mn:] = np.asarray(end).reshape(-1)
            return cls(a0, ap, c)
        a0[np.arange(n), np.arange(n)] = 1.0
        ap[n + np.arange(n), np.arange(n)] = 1.0
        c[:n] = np.asarray(start).reshape(-1)
        c[n : 2 * n] = np.asarray(end).reshape(-1)
        periodic = np.concatenate([np.arange(n, mn), np.arange(mn + n, dim)])
        rows = 2 * n + np.arange(periodic.size)
        ap[rows, periodic] = 1.0
        a0[rows, periodic] = -1.0
        return cls(a0, ap, c)

    def residual(self, s0: np.ndarray, sp: np.ndarray) -> np.ndarray:
        return cast("np.ndarray", self.a0 @ s0 + self.ap @ sp - self.c)


def flow(
    lagrangian: CompiledLagrangian,
    t0: np.ndarray,
    h: float | np.ndarray,
    y0: np.ndarray,
    substeps: int,
    jacobian: bool,
    dense: bool = False,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray | None]:
    """Integrate the canonical system over ``[t0, t0 + h]`` for a batch of start states.

    Parameters
    ----------
    lagrangian : CompiledLagrangian
    t0 : ndarray, shape (B,)
        Start times.
    h : float or ndarray, shape (B,)
        Interval length (one for all, or one per start state).
    y0 : ndarray, shape (D, B)
        Start states.
    substeps : int
        Fixed DOP853 steps per interval.
    jacobian : bool
        Also propagate ``dY/dy0`` (exact derivative of the discrete flow).
    dense : bool
        Also return the states at the substep points.

    Returns
    -------
    y1 : ndarray, shape (D, B)
    phi : ndarray, shape (D, D, B) or None
    cost : ndarray, shape (B,)
        ``int F dt`` over each interval (integrated alongside the state).
    states : ndarray, shape (substeps + 1, D, B) or None
    """
    dim, b = y0.shape
    y = y0.copy()
    phi = np.repeat(np.eye(dim)[:, :, None], b, axis=2) if jacobian else None
    cost = np.zeros(b)
    states: list[np.ndarray] = [y.copy()] if dense else []
    dt = h / substeps
    k = np.empty((_STAGES, dim, b))
    kc = np.empty((_STAGES, b))
    kphi = np.empty((_STAGES, dim, dim, b)) if jacobian else None
    for step in range(substeps):
        ts = t0 + step * dt
        for i in range(_STAGES):
            yi = y + dt * np.tensordot(_A[i, :i], k[:i], axes=1) if i else y
            if phi is not None and kphi is not None:  # the variational equation, (dG/dy) Pi
                pi = phi + dt * np.tensordot(_A[i, :i], kphi[:i], axes=1) if i else phi
                k[i], kphi[i], kc[i] = lagrangian.rhs_tangent(ts + _C[i] * dt, yi, pi)
            else:
                k[i], _, kc[i] = lagrangian.rhs(ts + _C[i] * dt, yi, False)
        y = y + dt * np.tensordot(_B, k, axes=1)
        cost = cost + dt * (_B @ kc)
        if phi is not None and kphi is not None:
            phi = phi + dt * np.tensordot(_B, kphi, axes=1)
        if dense:
            states.append(y.copy())
    return y, phi, cost, (np.stack(states) if dense else None)


@dataclass
class ShootingResult:
    """Outcome of the multiple shooting Newton iteration.

    Attributes
    ----------
    nodes : ndarray, shape (p + 1, D)
        Node states ``s_k``.
    status : Status
        ``CONVERGED``, ``MAX_ITERATIONS``, ``SINGULAR_JACOBIAN``, ``DIVERGED``,
        ``CANCELLED`` or ``TIME_LIMIT`` (:data:`solver.contract.status.MESSAGES`, stage
        ``shooting``).
    iterations : int
    defect : float
        Max-norm of the continuity defects (eq. 43), scaled per component.
    boundary_residual : float
        Max-norm of ``R(s_0, s_p)`` (eq. 44).
    cost : float
        ``int_0^T F dt`` along the flow from the final nodes (integrated with the state).
    history : list of float
        Scaled residual norm before each Newton step.
    reason : str
        Why a ``diverged`` iteration stopped early (:func:`rising_residual`), else ``""``.
    sensitivities : ndarray, shape (D, D, p), or None
        ``dY/ds_k`` at the final nodes when the last evaluation computed them.
    """

    nodes: np.ndarray
    status: Status
    iterations: int
    defect: float
    boundary_residual: float
    cost: float
    history: list[float] = field(default_factory=list)
    reason: str = ""
    sensitivities: np.ndarray | None = None


#: Newton stops (``diverged``) when the residual rose in this many successive steps and is
#: above the best residual so far.
RISING_STEPS = 3


def rising_residual(history: list[float], steps: int = RISING_STEPS) -> str:
    """Why to stop a Newton iteration whose residual keeps rising, or ``""``.

    Parameters
    ----------
    history : list of float
        Residual norms before each step, the current one last.
    steps : int
        Successive rises that end the iteration.
    """
    if len(history) <= steps:
        return ""
    tail = history[-steps - 1 :]
    if all(b > a for a, b in zip(tail, tail[1:], strict=False)) and tail[-1] > min(history):
        return (
            f"the residual rose in {steps} successive Newton steps, from {tail[0]:.3g} to "
            f"{tail[-1]:.3g} (best {min(history):.3g})"
        )
    return ""


class _Evaluation(NamedTuple):
    """Scaled residual of eq. 45, its sensitivities (or None) and the cost at some nodes."""

    res: np.ndarray
    phi: np.ndarray | None
    cost: float


def _jacobian(phi: np.ndarray, bc: BoundaryConditions, p: int, dim: int) -> sparse.csc_matrix:
    """Block-bidiagonal Jacobian of eq. 45: rows k: [.. Phi_k, -I ..]; last: [A0 .. Ap]."""
    rows, cols, vals = [], [], []
    ii, jj = np.meshgrid(np.arange(dim), np.arange(dim), indexing="ij")
    for k in range(p):
        rows.append((k * dim + ii).ravel())
        cols.append((k * dim + jj).ravel())
        vals.append(phi[:, :, k].ravel())
        rows.append(k * dim + np.arange(dim))
        cols.append((k + 1) * dim + np.arange(dim))
        vals.append(-np.ones(dim))
    for block, col in ((bc.a0, 0), (bc.ap, p)):
        nz = np.nonzero(block)
        rows.append(p * dim + nz[0])
        cols.append(col * dim + nz[1])
        vals.append(block[nz])
    size = (p + 1) * dim
    return sparse.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(size, size)
    )


def _predicted_last(history: list[float], tol: float) -> bool:
    """Whether quadratic convergence predicts the next residual below ``tol / 10``.

    With ``r_{k+1} ~ C r_k^2`` and ``C`` estimated from the last two residuals, the next
    is about ``r_k^3 / r_{k-1}^2``.
    """
    if len(history) < 2 or not history[-2] > 0.0:
        return False
    return history[-1] ** 3 / history[-2] ** 2 <= 0.1 * tol


def multiple_shooting(
    lagrangian: CompiledLagrangian,
    duration: float,
    bc: BoundaryConditions,
    nodes0: np.ndarray,
    *,
    substeps: int = 1,
    tol: float = 1e-10,
    max_iter: int = 30,
    control: Control | None = None,
) -> ShootingResult:
    """Damped Newton on eq. 45 from the initial guess eq. 46.

    Parameters
    ----------
    lagrangian : CompiledLagrangian
    duration : float
        T in seconds.
    bc : BoundaryConditions
    nodes0 : ndarray, shape (p + 1, D)
        Initial node states (eq. 46, from the parameter optimization).
    substeps : int
        Integration steps per shooting interval.
    tol : float
        Convergence when the scaled max-norm of eq. 45 is below ``tol``.
    max_iter : int
    control : Control, optional
        Receives ``{"stage": "shooting", "iteration": k, "residual": r}`` between
        iterations, and stops them when cancelled (status ``CANCELLED``) or past its
        deadline (``TIME_LIMIT``).

    Returns
    -------
    ShootingResult

    Notes
    -----
    Residual components are scaled by ``max(1, max_k |s_k,j|)`` of the initial guess, so
    that coordinates (rad) and momenta (which may be large) weigh alike. A Newton step is
    halved until it passes the natural monotonicity test of Deuflhard's affine-invariant
    Newton method: the simplified Newton correction at the trial point, computed with the
    same LU factors, must be shorter than ``(1 - lambda/4)`` times the Newton step
    (down to ``lambda = 2^-12``; failing that, the status is ``DIVERGED``). Accepted steps
    whose residual rises :data:`RISING_STEPS` times in a row also end the iteration
    (``diverged``, :func:`rising_residual`) instead of running to ``max_iter``.
    """
    p = nodes0.shape[0] - 1
    dim = nodes0.shape[1]
    h = duration / p
    t0 = np.arange(p) * h
    scale = np.maximum(1.0, np.max(np.abs(nodes0), axis=0))
    row_scale = np.concatenate([np.tile(scale, p), np.ones(dim)])

    def residual(nodes: np.ndarray, jacobian: bool) -> _Evaluation:
        y1, phi, cost, _ = flow(lagrangian, t0, h, nodes[:-1].T, substeps, jacobian)
        defects = (y1.T - nodes[1:]).reshape(-1)
        res = np.concatenate([defects, bc.residual(nodes[0], nodes[-1])])
        return _Evaluation(res / row_scale, phi, float(np.sum(cost)))

    def summary(
        nodes: np.ndarray, ev: _Evaluation, status: Status, it: int, history: list[float]
    ) -> ShootingResult:
        defect = float(np.max(np.abs(ev.res[:-dim]))) if p else 0.0
        bres = float(np.max(np.abs(ev.res[-dim:])))
        return ShootingResult(
            nodes, status, it, defect, bres, ev.cost, history, sensitivities=ev.phi
        )

    control = control or Control()

    def diverged(it: int, why: str = "") -> ShootingResult:
        """A diverged run, its reason with the figures of the linearization's conditioning."""
        result = summary(nodes, ev, Status.DIVERGED, it, history)
        result.reason = "; ".join(r for r in (why, conditioning(ev.phi, lu)) if r)
        return result

    nodes = nodes0.copy()
    history: list[float] = []
    ev = residual(nodes, True)
    lu: Any = None
    for it in range(max_iter + 1):
        norm = float(np.max(np.abs(ev.res)))
        history.append(norm)
        control.report(stage="shooting", iteration=it, residual=norm)
        if not np.isfinite(norm):
            return summary(nodes, ev, Status.DIVERGED, it, history)
        if norm <= tol:
            return summary(nodes, ev, Status.CONVERGED, it, history)
        if it == max_iter:
            break
        rising = rising_residual(history)
        if rising:
            return diverged(it, rising)
        stop = control.stop_reason()
        if stop:
            status = Status.CANCELLED if stop == "cancelled" else Status.TIME_LIMIT
            return summary(nodes, ev, status, it, history)
        assert ev.phi is not None  # dropped only at a converged point, returned above
        jac = sparse.diags(1.0 / row_scale) @ _jacobian(ev.phi, bc, p, dim)
        try:
            lu = splu(jac.tocsc())
        except RuntimeError:
            return summary(nodes, ev, Status.SINGULAR_JACOBIAN, it, history)
        step = lu.solve(-ev.res)
        if not np.all(np.isfinite(step)):
            return summary(nodes, ev, Status.SINGULAR_JACOBIAN, it, history)
        step_norm = float(np.linalg.norm(step))
        lam = 1.0
        while True:
            trial = nodes + lam * unpack_nodes(step, dim)
            # full steps are usually accepted: compute their sensitivities right away,
            # unless this step is predicted to be the last (they would go unused)
            ev_t = residual(trial, lam == 1.0 and not _predicted_last(history, tol))
            norm_t = float(np.max(np.abs(ev_t.res)))
            if norm_t <= tol:
                break
            if np.isfinite(norm_t):
                # natural monotonicity test (Deuflhard): simplified Newton correction at the trial
                simplified = float(np.linalg.norm(lu.solve(-ev_t.res)))
                if simplified <= (1.0 - 0.25 * lam) * step_norm:
                    break
            lam *= 0.5
            if lam < 2.0**-12:
                return diverged(it + 1)
        nodes = trial
        ev = ev_t if ev_t.phi is not None or norm_t <= tol else residual(nodes, True)
    return summary(nodes, ev, Status.MAX_ITERATIONS, max_iter, history)


def interval_sensitivity(phi: np.ndarray | None) -> float:
    """``max_k ||dY/ds_k||_inf`` over the intervals' sensitivities (D, D, p); 0 without them."""
    return 0.0 if phi is None or not phi.size else float(np.max(np.abs(phi).sum(axis=1)))


def conditioning(phi: np.ndarray | None, lu: Any) -> str:
    """Figures of a diverged Newton run's linearization: the largest interval sensitivity
    ``max_k ||dY/ds_k||`` (eq. 46's blocks; large: the canonical flow amplifies errors over
    one interval, more intervals shorten it) and the spread of the LU pivots of the last
    shooting Jacobian (a lower bound of its condition number), or ``""`` without them."""
    parts = []
    if phi is not None and phi.size:
        parts.append(
            f"interval sensitivities up to {interval_sensitivity(phi):.2g} (more intervals "
            "shorten them: solver.intervals)"
        )
    if lu is not None:
        pivots = np.abs(lu.U.diagonal())
        spread = float(np.max(pivots) / max(float(np.min(pivots)), 1e-300))
        parts.append(f"Jacobian pivots spread {spread:.2g}")
    return "linearization: " + ", ".join(parts) if parts else ""
