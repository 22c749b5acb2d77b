"""Lagrangians ``F`` of the paper's performance indices, built from the problem spec.

Two registries map the spec's ``type`` strings to their definitions:

- :data:`solver.models.MODELS` (``planar2``, ``arm4``, ``path``, ``planar``): the
  :class:`~solver.models.base.Model` objects (coordinates, hand position, energies, torques);
- :data:`COSTS` (``msd``, ``path_jerk``, ``mctc``, ``geodesic``): the models a cost
  applies to, its order ``m`` and the builder of ``F``.

:func:`build_lagrangian` combines one of each into a :class:`Lagrangian`. ``F`` is a SymPy
expression in the symbols of a :class:`~solver.problem.JetSymbols`; time derivatives of the
hand or the torques are taken with :func:`~solver.problem.total_derivative` on the small
kinematic/dynamic expressions and are never expanded or simplified.

References
----------
Biess A, Nagurka M, Flash T (2006) Simulating discrete and rhythmic multi-joint human arm
movements by optimization of nonlinear performance indices. Biological Cybernetics
94:373-391.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from solver.models import MODELS
from solver.problem import JetSymbols, total_derivative
from solver.spec import CostSpec, ModelSpec

__all__ = ["CostEntry", "MODELS", "COSTS", "Lagrangian", "build_lagrangian"]


def _squared_hand_derivative(model: Any, jet: JetSymbols, m: int) -> sp.Expr:
    hand = MODELS[model.type].hand_expr(model, jet.q[0])
    return sp.Add(*[total_derivative(x, jet, m) ** 2 for x in hand])


def _msd(model: Any, cost: Any, jet: JetSymbols) -> sp.Expr:
    return _squared_hand_derivative(model, jet, cost.m)


def _path_jerk(model: Any, cost: Any, jet: JetSymbols) -> sp.Expr:
    return _squared_hand_derivative(model, jet, 3)


def _mctc(model: Any, cost: Any, jet: JetSymbols) -> sp.Expr:
    entry = MODELS[model.type]
    if cost.viscosity is None:
        B = entry.default_viscosity(model, cost.plane)
    elif entry.n(model) != 2:
        raise ValueError(
            f"cost.viscosity: the 2 x 2 viscosity applies to two joints, the model has "
            f"{entry.n(model)}; omit it to use the plane's default"
        )
    else:
        v = cost.viscosity
        B = np.array([[v.b11, v.b12], [v.b12, v.b22]])
    g = cost.g if cost.plane == "vertical" else 0.0
    tau = entry.torque_expr(model, jet.q[0], jet.q[1], jet.q[2], B, g)
    return sp.Add(*[total_derivative(t, jet) ** 2 for t in tau])


def _geodesic(model: Any, cost: Any, jet: JetSymbols) -> sp.Expr:
    entry = MODELS[model.type]
    F = entry.kinetic_energy_expr(model, jet.q[0], jet.q[1])
    if cost.gravity_weight != 0:
        F += cost.gravity_weight * entry.potential_expr(model, jet.q[0], cost.g)
    return F


@dataclass(frozen=True)
class CostEntry:
    """A performance index.

    Attributes
    ----------
    models : frozenset of str
        Model types the cost is defined for.
    order : callable ``(cost_spec) -> int``
        Highest derivative ``m`` in ``F``.
    build : callable ``(model_spec, cost_spec, jet) -> sympy.Expr``
        The Lagrangian in the jet symbols.
    """

    models: frozenset[str]
    order: Callable[[Any], int]
    build: Callable[[Any, Any, JetSymbols], sp.Expr]


#: Costs by spec ``type``.
COSTS: dict[str, CostEntry] = {
    "msd": CostEntry(frozenset(MODELS), lambda c: c.m, _msd),
    "path_jerk": CostEntry(frozenset({"path"}), lambda c: 3, _path_jerk),
    "mctc": CostEntry(frozenset({"planar2", "planar"}), lambda c: 3, _mctc),
    "geodesic": CostEntry(frozenset({"planar2", "arm4", "planar"}), lambda c: 1, _geodesic),
}


@dataclass(frozen=True)
class Lagrangian:
    """The integrand ``F(t, q, ..., q^(m))`` of eq. 1 for one model and cost.

    Attributes
    ----------
    expr : sympy.Expr
        ``F`` in the symbols of ``jet`` (derivatives up to order ``m``).
    jet : JetSymbols
        Jet of ``n`` coordinates and order ``2 m``, long enough for the Euler-Lagrange
        operator (eq. 2) to be applied with :func:`~solver.problem.total_derivative`.
    m : int
        Highest derivative in ``F``.
    n : int
        Number of coordinates.
    key : str
        Canonical JSON of the model and cost specs (defaults filled in, keys sorted):
        equal keys mean equal Lagrangians, for caching derived functions.
    """

    expr: sp.Expr
    jet: JetSymbols
    m: int
    n: int
    key: str


def build_lagrangian(model: ModelSpec, cost: CostSpec) -> Lagrangian:
    """Build the Lagrangian ``F`` of a cost for a model.

    Parameters
    ----------
    model : Planar2Spec, Arm4Spec or PathSpec
        Mechanical model.
    cost : MsdSpec, PathJerkSpec, MctcSpec or GeodesicSpec
        Performance index.

    Returns
    -------
    Lagrangian

    Raises
    ------
    ValueError
        If the model or cost type is unknown or the cost is not defined for the model.

    Notes
    -----
    - ``msd``: ``F = |d^m x_hand / dt^m|^2`` (eq. 47), any model with a hand.
    - ``path_jerk``: ``F = |d^3 x' / dt^3|^2`` in the shape frame (eqs 75, 77), path
      models; for the ellipse this is eq. 80 in physical time, i.e. without the
      ``a^2 / T^5`` factor of normalized time.
    - ``mctc``: ``F = |d tau / dt|^2`` (eq. 59) with ``tau`` of eq. 60, planar2 only;
      ``horizontal``: ``B_h`` (eq. 70), ``N = 0``; ``vertical``: ``B_v`` (eq. 71) and
      gravity ``g`` along -y (eq. 63). A ``viscosity`` in the spec overrides ``B``.
    - ``geodesic``: ``F = 1/2 q'^T M(q) q' + w V(q)`` (eq. 97 and eq. 103 as corrected:
      the potential inside the integral), ``m = 1``; arm4 (eqs 87, 102) or planar2
      (eq. 61 and the potential of the arm in the vertical plane).
    """
    model_entry = MODELS.get(model.type)
    cost_entry = COSTS.get(cost.type)
    if model_entry is None:
        raise ValueError(f"unknown model type {model.type!r}; known: {sorted(MODELS)}")
    if cost_entry is None:
        raise ValueError(f"unknown cost type {cost.type!r}; known: {sorted(COSTS)}")
    if model.type not in cost_entry.models:
        raise ValueError(
            f"cost {cost.type!r} is not defined for model {model.type!r} "
            f"(it applies to: {', '.join(sorted(cost_entry.models))})"
        )
    m = cost_entry.order(cost)
    n = model_entry.n(model)
    jet = JetSymbols(n, 2 * m)
    key = json.dumps(
        {"model": model.model_dump(mode="json"), "cost": cost.model_dump(mode="json")},
        sort_keys=True,
        separators=(",", ":"),
    )
    return Lagrangian(
        expr=cost_entry.build(model, cost, jet), jet=jet, m=m, n=n, key=key
    )
