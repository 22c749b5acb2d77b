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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.linalg import splu

from solver.derivation.euler_lagrange import CompiledLagrangian
from solver.method.dense_output import DenseFlow
from solver.method.shooting import BoundaryConditions, _jacobian, flow, unpack_nodes

__all__ = ["IntegrationError", "integration_error", "refinement"]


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
    """

    q: float
    state: float
    cost: float
    phi: np.ndarray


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
    defects = np.concatenate([(y_fine - y_coarse).T.reshape(-1), np.zeros(dim)])
    try:
        delta = unpack_nodes(splu(_jacobian(phi, bc, p, dim).tocsc()).solve(-defects), dim)
    except RuntimeError:
        delta = np.full_like(nodes, np.inf)
    corrected = nodes + delta
    _, _, c_fine, _ = flow(lagrangian, times[:-1], h, corrected[:-1].T, 2 * substeps, False)
    scale = np.maximum(1.0, np.max(np.abs(nodes), axis=0))
    return IntegrationError(
        q=max(
            float(np.max(np.abs(delta[:, :n]))),
            dense.interpolation_error(lagrangian, n) if dense else 0.0,
        ),
        state=float(np.max(np.abs(delta) / scale)),
        cost=float(abs(np.sum(c_fine) - cost)),
        phi=phi,
    )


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
