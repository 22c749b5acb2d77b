"""The value of each term of a weighted-sum cost on a solution (``analysis.terms``).

Each term ``F_k`` is compiled on its own (the same compile path and cache as any
Lagrangian) and integrated along the returned trajectory, ``C_k = int_0^T F_k dt`` (eq. 1),
by Gauss-Legendre quadrature on the shooting intervals; ``sum_k w_k C_k`` is the cost.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from solver.derivation.euler_lagrange import compile_lagrangian
from solver.formulation.costs import build_lagrangian
from solver.method.hybrid import Trajectory

__all__ = ["integrate_cost", "term_values"]

_GAUSS_POINTS = 8


def integrate_cost(
    model: Any, cost: Any, trajectory: Trajectory, duration: float, intervals: int
) -> float:
    """``int_0^T F dt`` (eq. 1) of one cost along a trajectory.

    Parameters
    ----------
    model, cost : pydantic specs
        The model and the cost whose Lagrangian ``F`` is integrated.
    trajectory : Trajectory
        Provides the jet up to the cost's order ``m``.
    duration : float
        ``T`` in seconds.
    intervals : int
        Number of equal intervals, each with an 8-point Gauss-Legendre rule.

    Returns
    -------
    float
    """
    lag = build_lagrangian(model, cost)
    compiled = compile_lagrangian(lag.expr, lag.jet, lag.m, backend="dual")  # F alone
    x, w = np.polynomial.legendre.leggauss(_GAUSS_POINTS)
    edges = np.linspace(0.0, duration, intervals + 1)
    half = 0.5 * np.diff(edges)
    t = ((edges[:-1] + half)[:, None] + half[:, None] * x[None, :]).ravel()
    weights = (half[:, None] * w[None, :]).ravel()
    values = compiled.value(t, trajectory.jet(t, lag.m))
    return float(np.dot(weights, values))


def term_values(
    model: Any, cost: Any, trajectory: Trajectory, duration: float, intervals: int
) -> list[dict[str, Any]]:
    """``analysis.terms``: each term's spec, weight and value ``C_k`` on the trajectory.

    Returns
    -------
    list of dict
        ``{"type", "weight", "cost", "value", "weighted"}`` per term, in the spec's order;
        ``weighted = weight * value`` (both None if the trajectory is not finite).
    """
    out = []
    for term in cost.terms:
        value = integrate_cost(model, term.cost, trajectory, duration, intervals)
        finite = bool(np.isfinite(value))
        out.append(
            {
                "type": term.cost.type,
                "weight": term.weight,
                "cost": term.cost.model_dump(mode="json"),
                "value": value if finite else None,
                "weighted": term.weight * value if finite else None,
            }
        )
    return out
