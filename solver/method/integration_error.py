"""A-posteriori estimate of the global integration error of a converged shooting solution.

The nodes returned by multiple shooting (eq. 45) solve the *discrete* boundary value
problem of the fixed-step DOP853 flow with ``substeps`` steps per interval. The flow with
twice as many steps is 2^8 times more accurate, so its continuity defects at the converged
nodes, ``d_k = Y_2s(t_k+1; s_k) - Y_s(t_k+1; s_k)``, are the local errors of the coarse
flow. One Newton correction of the fine discrete problem with the Jacobian of the coarse
one, ``J delta = -(d, 0)`` (the boundary conditions (eq. 44) are linear and already hold),
moves the nodes to the fine solution to first order: ``delta`` is the global error of the
returned trajectory at the nodes, and the fine cost at ``s + delta`` minus the returned
cost is the error of the cost.

Both flows sample F and its derivatives only at their stages. A Lagrangian that depends on
t explicitly may have a feature in t (a narrow bump of a coefficient) that falls between
them, and then both flows agree on the same wrong trajectory. For such Lagrangians the
right-hand side and F are also integrated along the dense output by a composite
Gauss-Legendre rule of :data:`SAMPLES` points over ``[0, T]``, independent of the step
size: its difference from the flow's increment over each interval is a second set of local
errors (through the same Newton correction), and its cost integral a second cost error. The
larger of the two estimates is returned.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.sparse.linalg import splu

from solver.derivation.euler_lagrange import CompiledLagrangian
from solver.expansion.basis import gauss_legendre
from solver.method.dense_output import DenseFlow
from solver.method.shooting import BoundaryConditions, _jacobian, flow, unpack_nodes

__all__ = [
    "IntegrationError",
    "SAMPLES",
    "cost_quadrature",
    "integration_error",
    "refinement",
    "sampled_increments",
]

#: Points of the composite Gauss-Legendre rule along the dense output (explicit-time F).
SAMPLES = 2**15
#: Points of each Gauss-Legendre panel of that rule.
_PANEL = 8


@dataclass(frozen=True)
class IntegrationError:
    """Estimated error of a shooting solution caused by the fixed-step integration.

    Attributes
    ----------
    q : float
        Max over the trajectory and coordinates of ``|q_fine - q|`` (units of q, rad): the
        node errors, and the dense output's error inside the substeps.
    state : float
        Max over all canonical components, scaled like the shooting residual.
    cost : float
        ``|C_fine - C|`` (units of the cost).
    phi : ndarray, shape (D, D, p)
        Sensitivities ``dY/ds_k`` of the coarse flow at the nodes (the accessory equation
        over each interval, reused by :mod:`solver.method.certificate`).
    amplitude : float
        Peak-to-peak range of the coordinates over the nodes, max over the coordinates (rad):
        it sets the scale of the tolerance on ``q`` (:meth:`scale`).
    sampled : bool
        Whether F's explicit time dependence was sampled along the dense output.
    """

    q: float
    state: float
    cost: float
    phi: np.ndarray
    amplitude: float = 0.0
    sampled: bool = False

    @property
    def scale(self) -> float:
        """``max(1, amplitude / 2 pi)`` rad: the unit of the tolerance on ``q``.

        Movements within one turn keep the absolute tolerance in rad; larger ones are
        judged relative to their amplitude, in turns.
        """
        return max(1.0, self.amplitude / (2.0 * np.pi))

    def within(self, tol: float, cost: float) -> bool:
        """Whether the error is within the relative tolerance ``tol``: ``q <= tol scale``
        and ``cost <= tol max(1, |C|)``."""
        return self.q <= tol * self.scale and self.cost <= tol * max(1.0, abs(cost))

    def relative_q(self) -> float:
        """``q / scale``, the error compared with the tolerance."""
        return self.q / self.scale


def integration_error(
    lagrangian: CompiledLagrangian,
    times: np.ndarray,
    bc: BoundaryConditions,
    nodes: np.ndarray,
    *,
    substeps: int,
    cost: float,
    dense: DenseFlow | None = None,
    phi: np.ndarray | None = None,
) -> IntegrationError:
    """Global integration error of the shooting trajectory through ``nodes``.

    Parameters
    ----------
    lagrangian : CompiledLagrangian
    times : ndarray, shape (p + 1,)
        Node times.
    bc : BoundaryConditions
    nodes : ndarray, shape (p + 1, D)
        Converged node states.
    substeps : int
        DOP853 steps per interval of the returned solution.
    cost : float
        Its cost (eq. 1) as integrated with the flow.
    dense : DenseFlow, optional
        The continuous extension the trajectory is sampled with; its error inside the
        substeps enters ``q``, so that ``q`` bounds the error between the nodes too.
    phi : ndarray, shape (D, D, p), optional
        The shooting sensitivities at ``nodes``, if the Newton iteration has them
        (otherwise they are computed).

    Returns
    -------
    IntegrationError
    """
    p, dim = nodes.shape[0] - 1, nodes.shape[1]
    n = lagrangian.n
    h = np.diff(times)
    y_coarse, phi_new, _, _ = flow(lagrangian, times[:-1], h, nodes[:-1].T, substeps, phi is None)
    phi = phi if phi is not None else phi_new
    assert phi is not None  # computed when not given
    y_fine, _, _, _ = flow(lagrangian, times[:-1], h, nodes[:-1].T, 2 * substeps, False)
    local = [y_fine - y_coarse]
    sampled = lagrangian.explicit_time and dense is not None
    cost_sampled = 0.0
    if sampled:
        assert dense is not None  # checked above
        g, f = sampled_increments(lagrangian, dense, times)
        local.append(g - (y_coarse - nodes[:-1].T))
        cost_sampled = float(abs(np.sum(f) - cost))
    try:
        lu = splu(_jacobian(phi, bc, p, dim).tocsc())
        deltas = [
            unpack_nodes(lu.solve(-np.concatenate([d.T.reshape(-1), np.zeros(dim)])), dim)
            for d in local
        ]
    except RuntimeError:
        deltas = [np.full_like(nodes, np.inf)]
    _, _, c_fine, _ = flow(
        lagrangian, times[:-1], h, (nodes + deltas[0])[:-1].T, 2 * substeps, False
    )
    scale = np.maximum(1.0, np.max(np.abs(nodes), axis=0))
    q = max(float(np.max(np.abs(d[:, :n]))) for d in deltas)
    return IntegrationError(
        q=max(q, dense.interpolation_error(lagrangian, n) if dense else 0.0),
        state=max(float(np.max(np.abs(d) / scale)) for d in deltas),
        cost=max(float(abs(np.sum(c_fine) - cost)), cost_sampled),
        phi=phi,
        amplitude=float(np.max(np.ptp(nodes[:, :n], axis=0))),
        sampled=sampled,
    )


def sampled_increments(
    lagrangian: CompiledLagrangian, dense: DenseFlow, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``int G(t, y(t)) dt`` and ``int F dt`` over every interval along the dense output.

    A composite Gauss-Legendre rule with :data:`SAMPLES` points in all (panels of
    :data:`_PANEL` points, at least one per interval) samples the canonical right-hand side
    ``G`` and F independently of the integrator's stages.

    Returns
    -------
    increments : ndarray, shape (D, p)
    cost : ndarray, shape (p,)
    """
    p = len(times) - 1
    x, weights = _composite(max(1, -(-SAMPLES // (_PANEL * p))))
    h = np.diff(times)
    t = (times[:-1, None] + h[:, None] * x[None, :]).ravel()
    g, _, f = lagrangian.rhs(t, dense(t), False)
    increments = np.einsum("dpk,k->dp", g.reshape(g.shape[0], p, x.size), weights) * h
    return increments, (f.reshape(p, x.size) @ weights) * h


def refinement(
    error: float,
    tol: float,
    *,
    substeps: int,
    intervals: int,
    max_substeps: int,
    max_intervals: int,
) -> tuple[int, int] | None:
    """Finer ``(substeps, intervals)`` expected to bring an error of 8th order below ``tol``.

    Substeps grow first (the nodes stay where they are); when they are at their limit the
    intervals grow (the trajectory is resampled). Returns None when both are at their limit.
    """
    factor = 1.25 * (error / tol) ** (1.0 / 8.0) if np.isfinite(error) else 2.0
    factor = max(2.0, factor)
    if substeps < max_substeps:
        return min(max_substeps, int(np.ceil(substeps * factor))), intervals
    if intervals < max_intervals:
        return substeps, min(max_intervals, int(np.ceil(intervals * factor)))
    return None


def _composite(panels: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights on ``[0, 1]`` of ``panels`` equal Gauss-Legendre panels."""
    tau, w = gauss_legendre(_PANEL)
    x = ((np.arange(panels)[:, None] + tau[None, :]) / panels).ravel()
    return x, np.tile(w, panels) / panels


def cost_quadrature(
    lagrangian: CompiledLagrangian,
    jet: Callable[[np.ndarray, int], np.ndarray],
    duration: float,
    panels: int | None = None,
) -> tuple[float, float]:
    """Eq. 1 along a trajectory by composite Gauss-Legendre, with an error estimate.

    Parameters
    ----------
    lagrangian : CompiledLagrangian
    jet : callable
        ``jet(t, m)``: ``q^(0..m)`` at times ``t``, shape (m + 1, n, K).
    duration : float
    panels : int, optional
        Panels of :data:`_PANEL` points; default :data:`SAMPLES` points in all for an F
        that depends on t explicitly, else 64 panels.

    Returns
    -------
    cost : float
        The rule with ``panels`` panels.
    error : float
        Its difference from the rule with half as many panels (the second rule).
    """
    panels = panels or (SAMPLES // _PANEL if lagrangian.explicit_time else 64)
    x, w = _composite(panels)
    t = duration * x
    f = lagrangian.value(t, jet(t, lagrangian.m)) * duration
    x2, w2 = _composite(max(1, panels // 2))
    t2 = duration * x2
    coarse = float(lagrangian.value(t2, jet(t2, lagrangian.m)) @ w2) * duration
    cost = float(f @ w)
    return cost, abs(cost - coarse)
