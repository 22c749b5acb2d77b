"""The symbols of an expression Lagrangian for one model, and the Lagrangian they make.

A :class:`SymbolTable` lists the names a user Lagrangian may use on a model with highest
derivative ``m``:

- the coordinates ``q1 .. qn`` and their derivatives ``dq1, ddq1, d3q1, ... d<m>q1``
  (and the model's own coordinate names, e.g. a free model's ``names``, the same way);
- ``t`` (time, s) and ``pi``;
- on models with a hand: ``x, y`` (and ``z`` in space) and their derivatives up to order
  ``m``, through the model's forward kinematics and total time derivatives;
- on models with dynamics (planar2, planar, arm4): the commanded joint torques ``tau1, tau2``
  of eq. 60 (``tau1 .. tau4`` of the Lagrangian on arm4) and their derivatives up to order
  ``m - 2`` (``tau`` contains ``q''``), exactly as the built-in ``mctc`` cost defines them.

:func:`expression_lagrangian` parses a text with :func:`solver.contract.expression.parse` and
substitutes these definitions, so ``"d3x**2 + d3y**2"`` is the same SymPy expression as the
built-in ``msd`` with ``m = 3`` and ``"dtau1**2 + dtau2**2"`` the same as ``mctc``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from solver.contract.expression import ExpressionError, derivative_name, jet_names, parse
from solver.formulation.problem import JetSymbols, total_derivative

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

    def __post_init__(self) -> None:
        object.__setattr__(self, "_entries", self._build(self.m))

    def _bases(self) -> list[tuple[str, str, int, int]]:
        """``(base name, kind, index, highest order)`` of every symbol family."""
        out = [(f"q{i + 1}", "q", i, 0) for i in range(self.n)]
        out += [(name, "q", i, 0) for i, name in enumerate(self.coordinate_names)]
        if self.hand is not None:
            out += [(name, "hand", j, 0) for j, name in enumerate(self.hand_names)]
        if self.torque is not None:
            out += [(f"tau{j + 1}", "tau", j, 2) for j in range(self.n)]
        return out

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
        entry = self._build(self.m + 8).get(name)
        if entry is None:
            return None
        return entry[2] + (2 if entry[0] == "tau" else 0)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def resolve(self, jet: JetSymbols) -> Callable[[str], sp.Expr]:
        """A function from a name to its SymPy expression in ``jet`` (memoized)."""
        memo: dict[tuple[str, int, int], sp.Expr] = {}

        def value(kind: str, index: int, k: int) -> sp.Expr:
            key = (kind, index, k)
            if key not in memo:
                if kind == "q":
                    memo[key] = jet.q[k][index]
                elif k > 0:
                    memo[key] = total_derivative(value(kind, index, k - 1), jet)
                elif kind == "hand":
                    assert self.hand is not None
                    memo[key] = self.hand(jet.q[0])[index]
                else:
                    assert self.torque is not None
                    memo[key] = self.torque(jet.q[0], jet.q[1], jet.q[2])[index]
            return memo[key]

        return lambda name: value(*self._entries[name])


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
        As :func:`check_expression`.
    """
    parsed = check_expression(text, table, field)
    resolve = table.resolve(jet)
    mapping = {s: resolve(s.name) for s in parsed.free_symbols if s.name != "t"}
    return parsed.xreplace(mapping), parsed
