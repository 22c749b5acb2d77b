"""The symbols of an expression Lagrangian for one model, and the Lagrangian they make.

A :class:`SymbolTable` lists the names a user Lagrangian may use on a model with highest
derivative ``m``:

- the coordinates ``q1 .. qn`` and their derivatives ``dq1, ddq1, d3q1, ... d<m>q1``
  (and the model's own coordinate names, e.g. a free model's ``names``, the same way);
- ``t`` (time, s) and ``pi``;
- on models with a hand: ``x, y`` (and ``z`` in space) and their derivatives up to order
  ``m``, through the model's forward kinematics and total time derivatives;
- on models with dynamics (planar2): the commanded joint torques ``tau1, tau2`` of eq. 60
  and their derivatives up to order ``m - 2`` (``tau`` contains ``q''``), exactly as the
  built-in ``mctc`` cost defines them.

:func:`expression_lagrangian` parses a text with :func:`solver.contract.expression.parse` and
substitutes these definitions, so ``"d3x**2 + d3y**2"`` is the same SymPy expression as the
built-in ``msd`` with ``m = 3`` and ``"dtau1**2 + dtau2**2"`` the same as ``mctc``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from solver.contract.expression import (
    MAX_DERIVED,
    MAX_HESSIAN,
    ExpressionError,
    derivative_name,
    derivative_sizes,
    jet_names,
    parse,
    tree_size,
)
from solver.formulation.problem import JetSymbols, total_derivative
from solver.support.budget import BudgetExceeded

if TYPE_CHECKING:
    import sympy as sp
else:
    from solver.support.lazy import sympy as sp

__all__ = ["SymbolTable", "check_expression", "expression_lagrangian"]

#: Which jet entries a name stands for: ("q", i, k), ("hand", j, k) or ("tau", j, k).
Entry = tuple[str, int, int]


@dataclass(frozen=True)
class SymbolTable:
    """The names an expression Lagrangian may use.

    Parameters
    ----------
    n : int
        Number of coordinates.
    m : int
        Highest derivative of the Lagrangian.
    coordinate_names : sequence of str
        Extra names of the coordinates (aliases of ``q1 .. qn``), possibly empty.
    hand : callable ``(q) -> list of sympy.Expr``, optional
        Symbolic hand position (forward kinematics).
    hand_names : sequence of str
        ``("x", "y")`` or ``("x", "y", "z")``; empty without a hand.
    torque : callable ``(q, dq, ddq) -> list of sympy.Expr``, optional
        Commanded joint torques (eq. 60).
    """

    n: int
    m: int
    coordinate_names: Sequence[str] = ()
    hand: Callable[[Sequence[sp.Expr]], list[sp.Expr]] | None = None
    hand_names: Sequence[str] = ()
    torque: (
        Callable[[Sequence[sp.Expr], Sequence[sp.Expr], Sequence[sp.Expr]], list[sp.Expr]] | None
    ) = None
    _entries: dict[str, Entry] = field(init=False, repr=False, compare=False)
    #: The names of every order up to m + 8 (for the messages about orders above m).
    _known: dict[str, Entry] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_entries", self._build(self.m))
        object.__setattr__(self, "_known", self._build(self.m + 8))

    def _bases(self) -> list[tuple[str, str, int, int]]:
        """``(base name, kind, index, highest order)`` of every symbol family."""
        out = [(f"q{i + 1}", "q", i, 0) for i in range(self.n)]
        out += [(name, "q", i, 0) for i, name in enumerate(self.coordinate_names)]
        if self.hand is not None:
            out += [(name, "hand", j, 0) for j, name in enumerate(self.hand_names)]
        if self.torque is not None:
            out += [(f"tau{j + 1}", "tau", j, 2) for j in range(self.n)]
        return out

    def _base(self, kind: str, index: int) -> str:
        """The base name of a hand coordinate or a torque."""
        return self.hand_names[index] if kind == "hand" else f"tau{index + 1}"

    def _build(self, m: int) -> dict[str, Entry]:
        entries: dict[str, Entry] = {}
        for base, kind, index, offset in self._bases():
            if m - offset < 0:
                continue
            for name, k in jet_names(base, m - offset).items():
                entries.setdefault(name, (kind, index, k))
        return entries

    def names(self) -> list[str]:
        """The canonical names (no aliases), plus ``t`` and ``pi``, in catalog order."""
        out = []
        for base, _, _, offset in self._bases():
            out += [derivative_name(base, k) for k in range(self.m - offset + 1)]
        return [*out, "t", "pi"]

    def order_of(self, name: str) -> int | None:
        """The highest derivative of ``q`` that ``name`` contains (at any ``m``)."""
        entry = self._known.get(name)
        if entry is None:
            return None
        return entry[2] + (2 if entry[0] == "tau" else 0)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def resolve(self, jet: JetSymbols, field: str = "cost.lagrangian") -> Callable[[str], sp.Expr]:
        """A function from a name to its SymPy expression in ``jet`` (memoized).

        A derivative ``d<k>x`` is the total derivative of ``d<k-1>x``, each about four to
        six times larger than the one before (arm4: 32, 110, 487, 2170, 11 306, 66 293
        nodes for k = 0 .. 5): a derivative whose size, at four times per order from the
        one it starts from, would pass :data:`~solver.contract.expression.MAX_DERIVED` is
        refused before it is taken, and so is one that does.

        Raises
        ------
        ExpressionError
            Naming ``field``: a derivative past the size budget.
        """
        memo: dict[tuple[str, int, int], tuple[sp.Expr, int]] = {}

        def value(kind: str, index: int, k: int, target: int) -> sp.Expr:
            key = (kind, index, k)
            if key not in memo:
                if kind == "q":
                    expr = jet.q[k][index]
                elif k > 0:
                    expr = total_derivative(value(kind, index, k - 1, target), jet)
                elif kind == "hand":
                    assert self.hand is not None
                    expr = self.hand(jet.q[0])[index]
                else:
                    assert self.torque is not None
                    expr = self.torque(jet.q[0], jet.q[1], jet.q[2])[index]
                memo[key] = expr, 1 if kind == "q" else tree_size(expr, MAX_DERIVED)
            expr, size = memo[key]
            if size * 4 ** (target - k) > MAX_DERIVED:
                name = derivative_name(self._base(kind, index), target)
                raise ExpressionError(
                    field,
                    f"too complex: {name} would have more than {MAX_DERIVED} nodes (the "
                    f"derivative of order {k} has {size})",
                    name,
                )
            return expr

        def named(name: str) -> sp.Expr:
            kind, index, k = self._entries[name]
            return value(kind, index, k, k)

        return named


def check_expression(text: str, table: SymbolTable, field: str = "cost.lagrangian") -> sp.Expr:
    """Parse a Lagrangian against a table, without deriving anything.

    Each name stands for a derivative of ``q`` of known order (``d<k>x``: k, ``d<k>tau1``:
    k + 2), so the orders are checked on the names: none above ``m`` and the highest
    equal to ``m``.

    Returns
    -------
    sympy.Expr
        F in the user's names.

    Raises
    ------
    ExpressionError
        Syntax or whitelist errors, unknown names, derivatives above ``m``, or a highest
        derivative below ``m``.
    """
    try:
        parsed = parse(text, table, field)
    except ExpressionError as exc:
        order = table.order_of(exc.token) if exc.reason == "unknown name" else None
        if order is not None:
            raise ExpressionError(
                field,
                f"derivative of order {order} above m = {table.m}",
                exc.token,
                exc.position,
            ) from None
        if exc.reason == "unknown name":
            raise ExpressionError(
                field,
                f"unknown name (symbols: {', '.join(table.names())})",
                exc.token,
                exc.position,
            ) from None
        raise
    orders = [table.order_of(s.name) for s in parsed.free_symbols if s.name != "t"]
    top = max((k for k in orders if k is not None), default=None)
    if top != table.m:
        highest = "no derivative (nor coordinate)" if top is None else f"order {top}"
        raise ExpressionError(
            field,
            f"the highest derivative in the Lagrangian must be m = {table.m}; it has {highest}",
        )
    return parsed


def expression_lagrangian(
    text: str, table: SymbolTable, jet: JetSymbols, field: str = "cost.lagrangian"
) -> tuple[sp.Expr, sp.Expr]:
    """Parse a Lagrangian and express it in the jet.

    Parameters
    ----------
    text : str
    table : SymbolTable
    jet : JetSymbols
        Of order at least ``2 m``.
    field : str
        Spec field named in errors.

    Returns
    -------
    expr : sympy.Expr
        F in the jet symbols.
    parsed : sympy.Expr
        F in the user's names (its :func:`~solver.contract.expression.canonical` text keys caches).

    Raises
    ------
    ExpressionError
        As :func:`check_expression`; F past the complexity budgets (a derivative or F
        itself with more than :data:`~solver.contract.expression.MAX_DERIVED` nodes, second
        derivatives estimated past :data:`~solver.contract.expression.MAX_HESSIAN`), or a
        derivation that ran past the time budget of its context
        (:func:`solver.support.budget.limited`).
    """
    parsed = check_expression(text, table, field)
    resolve = table.resolve(jet, field)
    names = sorted(
        (s for s in parsed.free_symbols if s.name != "t"),
        key=lambda s: -(table.order_of(s.name) or 0),  # the costliest refused first
    )
    try:
        mapping = {s: resolve(s.name) for s in names}
    except BudgetExceeded as exc:
        raise ExpressionError(field, f"the derivation of F stopped: {exc}") from None
    expr = parsed.xreplace(mapping)
    size = tree_size(expr, MAX_DERIVED)
    if size > MAX_DERIVED:
        raise ExpressionError(
            field, f"too complex: F in the joint derivatives has more than {MAX_DERIVED} nodes"
        )
    second = derivative_sizes(expr)[2]
    if second > MAX_HESSIAN:
        raise ExpressionError(
            field,
            f"too complex: the second derivatives of F, which the compiled kernels write out, "
            f"would have about {second:.2g} nodes; at most {MAX_HESSIAN:.2g} are allowed",
        )
    return expr, parsed
