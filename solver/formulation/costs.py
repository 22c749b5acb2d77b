"""Lagrangians ``F`` of the paper's performance indices, built from the problem spec.

Two registries map the spec's ``type`` strings to their definitions:

- :data:`solver.formulation.models.MODELS` (``planar2``, ``arm4``, ``path``, ``planar``, ``free``):
  the
  :class:`~solver.formulation.models.base.Model` objects (coordinates, hand position, energies,
  torques);
- :data:`COSTS` (``msd``, ``path_jerk``, ``mctc``, ``geodesic``, ``sum``): the models a
  cost applies to, its order ``m``, the builder of ``F`` and its title.

:func:`build_lagrangian` combines one of each into a :class:`Lagrangian`. ``F`` is a SymPy
expression in the symbols of a :class:`~solver.formulation.problem.JetSymbols`; time derivatives of
the
hand or the torques are taken with :func:`~solver.formulation.problem.total_derivative` on the small
kinematic/dynamic expressions and are never expanded or simplified.

References
----------
Biess A, Nagurka M, Flash T (2006) Simulating discrete and rhythmic multi-joint human arm
movements by optimization of nonlinear performance indices. Biological Cybernetics
94:373-391.
"""

from __future__ import annotations

import json
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from solver.contract.expression import ExpressionError, canonical, parse
from solver.contract.spec import (
    COST_SPECS,
    LIMITS,
    CostSpec,
    ExpressionSpec,
    FreeSpec,
    GeodesicSpec,
    MctcSpec,
    ModelSpec,
    MsdSpec,
    PathJerkSpec,
    SumSpec,
)
from solver.contract.unions import TypedSpec, tag_of
from solver.formulation.models import CAPABILITIES, MODELS, Model
from solver.formulation.problem import JetSymbols, total_derivative
from solver.formulation.symbols import SymbolTable, check_expression, expression_lagrangian

if TYPE_CHECKING:
    import sympy as sp
else:
    from solver.support.lazy import sympy as sp

__all__ = [
    "CostEntry",
    "MODELS",
    "COSTS",
    "register_cost",
    "Lagrangian",
    "build_lagrangian",
    "check_cost",
    "check_determined",
    "conditions",
    "expression_symbols",
    "symbol_table",
]


def _squared_hand_derivative(model: Any, jet: JetSymbols, m: int) -> sp.Expr:
    hand = MODELS[model.type].hand_expr(model, jet.q[0])
    return sp.Add(*[total_derivative(x, jet, m) ** 2 for x in hand])


def _msd(model: Any, cost: Any, jet: JetSymbols) -> sp.Expr:
    return _squared_hand_derivative(model, jet, cost.m)


def _path_jerk(model: Any, cost: Any, jet: JetSymbols) -> sp.Expr:
    return _squared_hand_derivative(model, jet, 3)


def _torques(
    model: Any, cost: Any
) -> Callable[[Sequence[sp.Expr], Sequence[sp.Expr], Sequence[sp.Expr]], list[sp.Expr]]:
    """Commanded torques ``tau(q, q', q'')`` of eq. 60 with the plane, viscosity and g of an
    ``mctc`` or ``expression`` spec."""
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
    return lambda q, dq, ddq: entry.torque_expr(model, q, dq, ddq, B, g)


def _mctc(model: Any, cost: Any, jet: JetSymbols) -> sp.Expr:
    tau = _torques(model, cost)(jet.q[0], jet.q[1], jet.q[2])
    return sp.Add(*[total_derivative(t, jet) ** 2 for t in tau])


def symbol_table(model: Any, m: int, cost: Any = None) -> SymbolTable:
    """The symbols an expression Lagrangian of order ``m`` may use on a model.

    The torques (on the models ``mctc`` applies to) are those of the built-in ``mctc`` with
    the ``plane``, ``viscosity`` and ``g`` of ``cost`` (an ``expression`` spec; ``None``:
    the defaults of ``mctc``).
    """
    entry = MODELS[model.type]
    torque = None
    if "torques" in entry.capabilities:
        torque = _torques(model, cost if cost is not None else MctcSpec(type="mctc"))
    return SymbolTable(
        n=entry.n(model),
        m=m,
        coordinate_names=tuple(getattr(model, "names", None) or ()),
        hand=(lambda q: entry.hand_expr(model, q)) if entry.dim else None,
        hand_names=("x", "y", "z")[: entry.dim],
        torque=torque,
    )


def _expression(model: Any, cost: Any, jet: JetSymbols) -> sp.Expr:
    return expression_lagrangian(cost.lagrangian, symbol_table(model, cost.m, cost), jet)[0]


def _geodesic(model: Any, cost: Any, jet: JetSymbols) -> sp.Expr:
    entry = MODELS[model.type]
    F = entry.kinetic_energy_expr(model, jet.q[0], jet.q[1])
    if cost.gravity_weight != 0:
        F += cost.gravity_weight * entry.potential_expr(model, jet.q[0], cost.g)
    return F


def _sum(model: Any, cost: Any, jet: JetSymbols) -> sp.Expr:
    _check_sum(model, cost)
    parts = []
    for k, term in enumerate(cost.terms):
        if term.weight == 0:
            continue
        try:
            parts.append(_weight(term.weight) * COSTS[term.cost.type].build(model, term.cost, jet))
        except ExpressionError as exc:
            raise exc.at(f"cost.terms[{k}].cost.lagrangian") from None
    return sp.Add(*parts)


def _check_sum(model: Any, cost: Any) -> None:
    for k, term in enumerate(cost.terms):
        _check_applies(model, term.cost, f"cost.terms[{k}].cost")
    top = _order(cost)
    if sum(t.weight for t in cost.terms if _order(t.cost) == top) == 0:
        raise ValueError(
            f"cost.terms: the terms of the highest order m = {top} have total weight 0, so F "
            f"does not depend on q^({top}) and the Euler-Lagrange equations (eq. 2) have no "
            f"order 2m; give one of them a weight > 0"
        )


def check_cost(model: Any, cost: Any) -> None:
    """The checks of :func:`build_lagrangian` that need no symbolic derivation.

    The cost applies to the model (each term of a sum too), a sum's top-order terms have a
    positive weight, and expression texts pass :func:`~solver.formulation.symbols.check_expression`.

    Raises
    ------
    ValueError
        Naming the field (``cost``, ``cost.terms[k].cost``, ``cost.lagrangian``, ...).
    """
    _check_applies(model, cost, "cost")
    if cost.type == "sum":
        _check_sum(model, cost)
        for k, term in enumerate(cost.terms):
            if term.cost.type == "expression":
                table = symbol_table(model, term.cost.m, term.cost)
                check_expression(term.cost.lagrangian, table, f"cost.terms[{k}].cost.lagrangian")
    elif cost.type == "expression":
        check_expression(cost.lagrangian, symbol_table(model, cost.m, cost))


def _weight(w: float) -> sp.Expr:
    return sp.Integer(int(w)) if float(w).is_integer() else sp.Float(w)


@dataclass(frozen=True)
class CostEntry:
    """A performance index: everything about it is registered here, once.

    Attributes
    ----------
    spec : type
        The pydantic spec class of the cost (a :class:`~solver.contract.unions.TypedSpec`
        whose ``type`` is the cost's name).
    order : callable ``(cost_spec) -> int``
        Highest derivative ``m`` in ``F``.
    build : callable ``(model_spec, cost_spec, jet) -> sympy.Expr``
        The Lagrangian in the jet symbols.
    title : str
        What the cost is, in a few words (the catalog and the dashboard show it).
    requires : frozenset of str
        The model capabilities ``F`` is built from (:data:`~solver.formulation.models.CAPABILITIES`:
        ``hand``, ``dynamics``, ``torques``, ``path``): the cost applies to the models that
        have them all (:attr:`models`).
    hand_only : bool
        ``F`` depends on the joints only through the hand position (``msd``,
        ``path_jerk``): on its own it is singular on an arm with more joints than hand
        coordinates (:func:`check_determined` refuses it there; as a term of a ``sum`` with a
        joint term it is fine, and :func:`conditions` says so for the catalog).
    """

    spec: type[TypedSpec]
    order: Callable[[Any], int]
    build: Callable[[Any, Any, JetSymbols], sp.Expr]
    title: str = ""
    requires: frozenset[str] = frozenset()
    hand_only: bool = False

    def applies_to(self, model: Model[Any]) -> bool:
        """Whether the cost is defined for ``model``: it has every required capability (a
        hand-only cost on more joints than hand coordinates only inside a ``sum``:
        :func:`check_determined`)."""
        return self.requires <= model.capabilities

    @property
    def models(self) -> frozenset[str]:
        """The registered model types the cost applies to (:meth:`applies_to`)."""
        return frozenset(name for name, model in MODELS.items() if self.applies_to(model))


def _order(cost: Any) -> int:
    return COSTS[cost.type].order(cost)


def _check_applies(model: Any, cost: Any, field: str) -> None:
    entry = COSTS.get(cost.type)
    if entry is None:
        raise ValueError(f"{field}: unknown cost type {cost.type!r}; known: {sorted(COSTS)}")
    if model.type not in entry.models:
        raise ValueError(
            f"{field}: cost {cost.type!r} is not defined for model {model.type!r} "
            f"(it applies to: {', '.join(sorted(entry.models))})"
        )


def _undetermined(cost_type: str, model_type: str) -> str:
    """Why a hand-only cost alone is singular on a model with more joints than hand
    coordinates, and what to do instead."""
    dim = MODELS[model_type].dim
    return (
        f"cost {cost_type!r} depends on the joint angles only through the {dim} hand "
        f"coordinates, so on an arm with more than {dim} joints d^2F/d(q^(m))^2 = J^T J has "
        f"rank {dim} (the Legendre matrix is singular: the hand leaves the joints "
        "undetermined and eq. 24 cannot be solved for q^(2m)); use it as a term of a 'sum' "
        "with a joint-space term of the same order m (geodesic for m = 1, mctc for m = 3, or "
        "an expression in the joint derivatives of order m)"
    )


def check_determined(model: Any, cost: Any, field: str = "cost") -> None:
    """Refuse a hand-only cost on its own (not as a term of a ``sum``) on a model with more
    joints than hand coordinates (a planar arm of 3 or 4 links).

    Raises
    ------
    ValueError
        ``"<field>: ..."`` with the reason (:func:`_undetermined`).
    """
    entry = COSTS[cost.type]
    n = MODELS[model.type].n(model)
    if entry.hand_only and n > MODELS[model.type].dim:
        raise ValueError(
            f"{field}: not defined for model {model.type!r} with {n} joints: "
            + _undetermined(cost.type, model.type)
        )


def conditions(cost_type: str) -> dict[str, str]:
    """Per model type, the condition under which the cost applies, where it does not apply
    to every spec of the model (the catalog shows it): a hand-only cost on a model whose
    specs may have more joints than hand coordinates."""
    entry = COSTS[cost_type]
    out = {}
    for name in sorted(entry.models):
        model = MODELS[name]
        low, high = model.coordinate_counts()
        if entry.hand_only and high > model.dim:
            has = f"{low}" if low == high else f"{low} to {high}"
            out[name] = (
                f"on its own only with at most {model.dim} coordinates ({name} has {has}): "
                + _undetermined(cost_type, name)
            )
    return out


#: Costs by spec ``type``, in catalog order.
COSTS: dict[str, CostEntry] = {}


def register_cost(entry: CostEntry) -> CostEntry:
    """Add a cost to :data:`COSTS` under its spec class's ``type``, and the spec class to
    the spec's ``cost`` union (:data:`solver.contract.spec.COST_SPECS`: a term of a sum may
    be any cost but the sum).

    Raises
    ------
    ValueError
        Another cost has the same name, or ``requires`` names an unknown capability.
    """
    name = tag_of(entry.spec)
    if COSTS.get(name, entry) is not entry:
        raise ValueError(f"a cost of type {name!r} is registered already")
    unknown = entry.requires - set(CAPABILITIES)
    if unknown:
        raise ValueError(f"cost {name!r} requires unknown capabilities {sorted(unknown)}")
    COST_SPECS.register(entry.spec)
    COSTS[name] = entry
    return entry


for _entry in (
    CostEntry(
        MsdSpec,
        lambda c: c.m,
        _msd,
        "mean-squared derivative of the hand",
        requires=frozenset({"hand"}),
        hand_only=True,
    ),
    CostEntry(
        PathJerkSpec,
        lambda c: 3,
        _path_jerk,
        "squared jerk of the hand along a path",
        requires=frozenset({"path"}),
        hand_only=True,
    ),
    CostEntry(
        MctcSpec,
        lambda c: 3,
        _mctc,
        "minimum commanded torque change",
        requires=frozenset({"torques"}),
    ),
    CostEntry(
        GeodesicSpec,
        lambda c: 1,
        _geodesic,
        "kinetic-energy geodesic, plus weighted potential energy",
        requires=frozenset({"dynamics"}),
    ),
    CostEntry(ExpressionSpec, lambda c: c.m, _expression, "Lagrangian written as an expression"),
    CostEntry(
        SumSpec, lambda c: max(_order(t.cost) for t in c.terms), _sum, "weighted sum of costs"
    ),
):
    register_cost(_entry)


@dataclass(frozen=True)
class Lagrangian:
    """The integrand ``F(t, q, ..., q^(m))`` of eq. 1 for one model and cost.

    Attributes
    ----------
    expr : sympy.Expr
        ``F`` in the symbols of ``jet`` (derivatives up to order ``m``).
    jet : JetSymbols
        Jet of ``n`` coordinates and order ``2 m``, long enough for the Euler-Lagrange
        operator (eq. 2) to be applied with :func:`~solver.formulation.problem.total_derivative`.
    m : int
        Highest derivative in ``F``.
    n : int
        Number of coordinates.
    key : str
        Canonical JSON of the model and cost specs (defaults filled in, keys sorted,
        expression texts replaced by their canonical parse): equal keys mean equal
        Lagrangians, for caching derived functions.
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
    model : Planar2Spec, Arm4Spec, PathSpec, PlanarSpec or FreeSpec
        Mechanical model.
    cost : MsdSpec, PathJerkSpec, MctcSpec, GeodesicSpec, ExpressionSpec or SumSpec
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
    - ``msd``: ``F = |d^m x_hand / dt^m|^2`` (eq. 47), any model with a hand; on arm4 (and
      planar arms of more than 2 links) only as a term of a ``sum`` with a joint term of
      the same order: alone its Legendre matrix ``J^T J`` has rank 3 (:func:`check_determined`).
    - ``path_jerk``: ``F = |d^3 x' / dt^3|^2`` in the shape frame (eqs 75, 77), path
      models; for the ellipse this is eq. 80 in physical time, i.e. without the
      ``a^2 / T^5`` factor of normalized time.
    - ``mctc``: ``F = |d tau / dt|^2`` (eq. 59) with ``tau`` of eq. 60, planar arms;
      ``horizontal``: ``B_h`` (eq. 70), ``N = 0``; ``vertical``: ``B_v`` (eq. 71) and
      gravity ``g`` along -y (eq. 63). A ``viscosity`` in the spec overrides ``B``. On arm4
      ``tau`` are the torques of its Lagrangian (eqs 87, 102;
      :func:`solver.formulation.models.arm4.torque_expr`), without joint viscosity (the
      paper gives none); ``vertical``: gravity ``g`` along -z.
    - ``geodesic``: ``F = 1/2 q'^T M(q) q' + w V(q)`` (eq. 97 and eq. 103 as corrected:
      the potential inside the integral), ``m = 1``; arm4 (eqs 87, 102) or planar2
      (eq. 61 and the potential of the arm in the vertical plane).
    - ``expression``: the user's text (:mod:`solver.contract.expression`) with the symbols of
      :func:`symbol_table` substituted; any model.
    - ``sum``: ``F = sum_k w_k F_k`` over the terms with ``w_k > 0``; ``m`` is the highest
      order of the terms, whose total weight must be positive.

    Built Lagrangians are cached by ``key`` (expression texts keyed by their canonical
    parse), so equal expressions are derived once per process.
    """
    if model.type not in MODELS:
        raise ValueError(f"unknown model type {model.type!r}; known: {sorted(MODELS)}")
    _check_applies(model, cost, "cost")
    key = json.dumps(
        {"model": model.model_dump(mode="json"), "cost": _canonical_cost(cost)},
        sort_keys=True,
        separators=(",", ":"),
    )
    with _BUILT_LOCK:
        cached = _BUILT.get(key)
        if cached is not None:
            _BUILT.move_to_end(key)
            return cached
    cost_entry = COSTS[cost.type]
    m = cost_entry.order(cost)
    n = MODELS[model.type].n(model)
    jet = JetSymbols(n, 2 * m)
    lag = Lagrangian(expr=cost_entry.build(model, cost, jet), jet=jet, m=m, n=n, key=key)
    with _BUILT_LOCK:
        _BUILT[key] = lag
        if len(_BUILT) > _BUILT_MAX:
            _BUILT.popitem(last=False)
    return lag


#: Derivation cache: built Lagrangians by their canonical key (least recently used first
#: out); API threads share it.
_BUILT: OrderedDict[str, Lagrangian] = OrderedDict()
_BUILT_MAX = 128
_BUILT_LOCK = threading.Lock()


def _canonical_cost(cost: Any) -> dict[str, Any]:
    """The cost spec as JSON with each expression text replaced by its canonical parse."""
    data = cost.model_dump(mode="json")
    if cost.type == "expression":
        data["lagrangian"] = canonical(parse(cost.lagrangian))
    elif cost.type == "sum":
        for term, spec in zip(data["terms"], cost.terms, strict=True):
            term["cost"] = _canonical_cost(spec.cost)
    return cast("dict[str, Any]", data)


# --- expression symbols (GET /v1/catalog) ------------------------------------------------


def expression_symbols(model: str | Any, m: int = LIMITS["msd_m"]) -> list[str]:
    """The canonical symbol names of expression costs on a model, up to order ``m``.

    Parameters
    ----------
    model : str or model spec
        A model type (its default spec; a free model with the most coordinates) or a spec.
    m : int
        Highest derivative (default: the largest allowed).

    Returns
    -------
    list of str
        ``q1, dq1, .., x, dx, .., tau1, .., t, pi`` (aliases such as ``d2q1`` not listed).
    """
    if isinstance(model, str):
        spec = (
            FreeSpec(type="free", coordinates=LIMITS["coordinates"])
            if model == "free"
            else MODELS[model].default()
        )
    else:
        spec = model
    return symbol_table(spec, m).names()
