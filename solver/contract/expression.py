"""A safe parser of user Lagrangians: a whitelist over the Python AST, built into SymPy.

User text is never evaluated: :func:`parse` reads it with :func:`ast.parse` (which only
parses) and builds the SymPy expression node by node from a whitelist — numbers, names of
the symbol table, ``+ - * / **`` with numeric exponents, and calls of
``sin cos tan exp log sqrt tanh`` with one argument. Everything else (attribute access,
other calls, keywords, strings, lambdas, subscripts, comparisons, dunder names, exponents
above :data:`MAX_EXPONENT`, text longer than :data:`MAX_LENGTH`, nesting deeper than
:data:`MAX_DEPTH`, more than :data:`MAX_NODES` nodes, numbers that are not finite reals)
raises :class:`ExpressionError` naming the field, the offending token and its position
(1-based character). ``sympify`` and ``parse_expr`` are not used: they evaluate their input.

Complexity budgets: a text passes :data:`MAX_NODES` before any SymPy object is built; the
Lagrangian derived from it (in the jet, through the forward kinematics and torques) is
bounded by :data:`MAX_DERIVED` nodes (:func:`tree_size`) and by :data:`MAX_HESSIAN`, an
estimate of the size of its second derivatives (:func:`derivative_sizes`), which the
compiled kernels differentiate symbolically (:mod:`solver.derivation.kernels`).

Names follow one grammar: a base (``q1`` .. ``qn``, ``x``, ``y``, ``z``, ``tau1``, ...)
with an optional derivative prefix ``d`` (1st), ``dd`` (2nd) or ``d<k>`` (k-th); ``dddq1``,
``d1q1`` and ``d2q1`` are accepted too (:func:`jet_names`).
"""

from __future__ import annotations

import ast
import math
import re
import warnings
from collections.abc import Container
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import sympy as sp
else:
    from solver.support.lazy import sympy as sp


__all__ = [
    "ExpressionError",
    "FUNCTIONS",
    "MAX_LENGTH",
    "MAX_DEPTH",
    "MAX_EXPONENT",
    "MAX_NODES",
    "MAX_DERIVED",
    "MAX_HESSIAN",
    "RESERVED",
    "canonical",
    "derivative_name",
    "derivative_sizes",
    "jet_names",
    "parse",
    "tree_size",
]

#: Longest accepted text (characters).
MAX_LENGTH = 2000
#: Deepest accepted nesting of the expression tree.
MAX_DEPTH = 50
#: Largest accepted ``|p|`` of a power ``a**p``.
MAX_EXPONENT = 12
#: Largest magnitude of a numeric constant or constant subexpression.
MAX_NUMBER = 1e300
#: Most nodes of the parsed text (operators, calls, names and numbers of its syntax tree).
MAX_NODES = 500
#: Most nodes (:func:`tree_size`) of a Lagrangian or of a hand or torque derivative derived
#: from a text (arm4, ``d4x**2 + d4y**2 + d4z**2``: 25 356).
MAX_DERIVED = 40_000
#: Largest estimated size of the second derivatives of a derived Lagrangian
#: (:func:`derivative_sizes`; arm4 with m = 4: 1.2e6, whose kernels take minutes to
#: generate; a product of 100 sines: 3.1e6).
MAX_HESSIAN = 1_500_000

#: The functions a Lagrangian may call, by their SymPy names (all supported by the compiled
#: evaluation).
FUNCTIONS = ("sin", "cos", "tan", "exp", "log", "sqrt", "tanh")

#: Names with a fixed meaning: time and pi (and the functions).
RESERVED = frozenset({"t", "pi", *FUNCTIONS})


class ExpressionError(ValueError):
    """A Lagrangian text the parser rejects.

    Attributes
    ----------
    field : str
        Spec field, e.g. ``cost.lagrangian``.
    reason : str
        What is wrong.
    token : str
        The offending text (shortened to 40 characters).
    position : int
        1-based character position of the token in the text (0 when not located).
    """

    def __init__(self, field: str, reason: str, token: str = "", position: int = 0) -> None:
        self.field, self.reason, self.token, self.position = field, reason, token[:40], position
        super().__init__(f"{field}: {self.detail}")

    @property
    def detail(self) -> str:
        """The message without the field name."""
        where = f" {self.token!r} at position {self.position}" if self.position else ""
        return f"{self.reason}{where}"

    def at(self, field: str) -> ExpressionError:
        """The same error for another field name (a term inside a sum)."""
        return ExpressionError(field, self.reason, self.token, self.position)


def derivative_name(base: str, k: int) -> str:
    """The canonical name of the k-th time derivative: ``q1, dq1, ddq1, d3q1, ...``."""
    return {0: base, 1: f"d{base}", 2: f"dd{base}"}.get(k, f"d{k}{base}")


def jet_names(base: str, order: int) -> dict[str, int]:
    """Every accepted name of ``base`` and its derivatives up to ``order``, with its order.

    Canonical names (:func:`derivative_name`) and the aliases ``d1``, ``d2``, ``ddd``.
    """
    out = {derivative_name(base, k): k for k in range(order + 1)}
    for k in range(1, order + 1):
        out[f"d{k}{base}"] = k
    if order >= 3:
        out[f"ddd{base}"] = 3
    return out


def canonical(expr: sp.Expr) -> str:
    """A canonical text of a parsed expression (equal for equal SymPy expressions)."""
    return str(sp.srepr(expr))


class _Builder:
    def __init__(self, text: str, field: str, names: Container[str] | None) -> None:
        self.text, self.field, self.names = text, field, names
        self._line_starts = [0]
        for line in text.split("\n")[:-1]:
            self._line_starts.append(self._line_starts[-1] + len(line) + 1)
        self._lines = text.split("\n")

    # --- errors ---------------------------------------------------------------------

    def position(self, node: ast.AST) -> int:
        return self._offset(getattr(node, "lineno", 1), getattr(node, "col_offset", 0))

    def _offset(self, lineno: int, col_offset: int) -> int:
        """1-based character position of a (1-based line, UTF-8 byte column) of the text."""
        raw = self._lines[lineno - 1].encode("utf-8")[:col_offset]
        return self._line_starts[lineno - 1] + len(raw.decode("utf-8", errors="ignore")) + 1

    def error(self, node: ast.AST, reason: str) -> ExpressionError:
        token = ast.get_source_segment(self.text, node) or type(node).__name__
        position = self.position(node)
        if isinstance(node, ast.Attribute) and node.end_col_offset is not None:
            token = f".{node.attr}"
            position = self._offset(node.end_lineno or 1, node.end_col_offset) - len(token)
        return ExpressionError(self.field, reason, token, position)

    # --- numbers --------------------------------------------------------------------

    def number(self, node: ast.AST, value: sp.Expr) -> sp.Expr:
        """Check a constant (symbol-free) subexpression: a finite real of bounded size."""
        try:
            v = float(value)
        except (TypeError, OverflowError, ValueError):
            raise self.error(node, "not a finite real number") from None
        if not math.isfinite(v) or abs(v) > MAX_NUMBER:
            raise self.error(node, f"number out of range (|value| <= {MAX_NUMBER:g})")
        return value

    def checked(self, node: ast.AST, value: sp.Expr) -> sp.Expr:
        if not value.free_symbols:
            return self.number(node, value)
        if value.has(sp.zoo, sp.oo, -sp.oo, sp.nan, sp.I):
            raise self.error(node, "not a finite real expression")
        return value

    # --- the tree -------------------------------------------------------------------

    def build(self, node: ast.AST) -> sp.Expr:
        if isinstance(node, ast.Constant):
            value = node.value
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise self.error(node, "only numbers are allowed as constants")
            if isinstance(value, int):
                if abs(value) > 10**300:
                    raise self.error(node, f"number out of range (|value| <= {MAX_NUMBER:g})")
                return sp.Integer(value)
            return self.number(node, sp.Float(value))
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
            operand = self.build(node.operand)
            return operand if isinstance(node.op, ast.UAdd) else -operand
        if isinstance(node, ast.BinOp) and isinstance(
            node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)
        ):
            return self.binop(node)
        if isinstance(node, ast.Call):
            return self.call(node)
        raise self.error(node, self._refusal(node))

    @staticmethod
    def _refusal(node: ast.AST) -> str:
        if isinstance(node, ast.Attribute):
            return "attribute access is not allowed"
        if isinstance(node, ast.Lambda):
            return "lambdas are not allowed"
        if isinstance(node, (ast.Subscript, ast.Slice)):
            return "subscripts are not allowed"
        if isinstance(node, (ast.BinOp, ast.UnaryOp)):
            return "operator not allowed (use + - * / **)"
        return f"{type(node).__name__.lower()} is not allowed in a Lagrangian"

    def name(self, node: ast.Name) -> sp.Expr:
        name = node.id
        if name.startswith("__") or name.endswith("__"):
            raise self.error(node, "dunder names are not allowed")
        if name in FUNCTIONS:
            raise self.error(node, f"function {name!r} must be called with one argument")
        if name == "pi":
            return sp.pi
        if name == "t":
            return sp.Symbol("t", real=True)
        if self.names is not None and name not in self.names:
            raise self.error(node, "unknown name")
        return sp.Symbol(name, real=True)

    def binop(self, node: ast.BinOp) -> sp.Expr:
        left = self.build(node.left)
        if isinstance(node.op, ast.Pow):
            exponent = self.build(node.right)
            if exponent.free_symbols:
                raise self.error(node.right, "exponents must be numbers")
            p = float(exponent)
            if abs(p) > MAX_EXPONENT:
                raise self.error(node.right, f"exponent above the limit |p| <= {MAX_EXPONENT}")
            if not left.free_symbols:
                base = abs(float(left))
                if base == 0 and p < 0:
                    raise self.error(node, "division by zero")
                if base > 0 and p * math.log10(base) > math.log10(MAX_NUMBER):
                    raise self.error(node, f"number out of range (|value| <= {MAX_NUMBER:g})")
            out = left**exponent
            if isinstance(out, sp.Pow) and out.exp.is_Number and abs(out.exp) > MAX_EXPONENT:
                raise self.error(node, f"exponent above the limit |p| <= {MAX_EXPONENT}")
            return self.checked(node, out)
        right = self.build(node.right)
        if isinstance(node.op, ast.Add):
            return left + right
        if isinstance(node.op, ast.Sub):
            return left - right
        if isinstance(node.op, ast.Mult):
            return self.checked(node, left * right)
        if not right.free_symbols and float(right) == 0.0:
            raise self.error(node, "division by zero")
        return self.checked(node, left / right)

    def call(self, node: ast.Call) -> sp.Expr:
        func = node.func
        if not isinstance(func, ast.Name):
            raise self.error(func, self._refusal(func))
        if func.id not in FUNCTIONS:
            raise self.error(
                func, f"call of {func.id!r} is not allowed; functions: {', '.join(FUNCTIONS)}"
            )
        if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
            raise self.error(node, f"{func.id} takes exactly one argument")
        return self.checked(node, getattr(sp, func.id)(self.build(node.args[0])))


#: Names, numbers and arithmetic operators of a text: each one is a node of its syntax tree.
_TOKENS = re.compile(r"\*\*|[A-Za-z_]\w*|(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+*/]")


def _shape(tree: ast.AST) -> tuple[int, ast.AST, int]:
    """Depth of the tree, its deepest node and its number of nodes, without recursion."""
    deepest, node_at, count = 0, tree, 0
    stack = [(tree, 1)]
    while stack:
        node, d = stack.pop()
        count += 1
        if d > deepest:
            deepest, node_at = d, node
        stack.extend(
            (child, d + 1) for child in ast.iter_child_nodes(node) if hasattr(child, "lineno")
        )
    return deepest, node_at, count


def parse(
    text: str, names: Container[str] | None = None, field: str = "cost.lagrangian"
) -> sp.Expr:
    """Parse a Lagrangian text into SymPy, through the whitelist only.

    Parameters
    ----------
    text : str
        The expression, e.g. ``"d3q1**2 + d3q2**2"``.
    names : container of str, optional
        Accepted symbol names (besides ``t`` and ``pi``); ``None`` accepts any identifier
        that is not a dunder or function name (the syntax-only check of the spec).
    field : str
        Spec field named in errors.

    Returns
    -------
    sympy.Expr
        In ``Symbol(name, real=True)`` for each name used and ``Symbol("t", real=True)``.

    Raises
    ------
    ExpressionError
        The text is too long, not an expression, too deep, or uses anything outside the
        whitelist; the message names the token and its position.
    """
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            field, f"longer than {MAX_LENGTH} characters", text[MAX_LENGTH:], MAX_LENGTH + 1
        )
    if not text.strip():
        raise ExpressionError(field, "empty expression")
    tokens = len(_TOKENS.findall(text))
    if tokens > MAX_NODES:  # each is a node of the tree: refused before the (slower) parse
        raise _too_complex(field, f"{tokens} names, numbers and operators")
    try:
        with warnings.catch_warnings():  # e.g. "invalid decimal literal": refused below anyway
            warnings.simplefilter("ignore")
            tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        line = (exc.lineno or 1) - 1
        lines = text.split("\n")
        start = sum(len(s) + 1 for s in lines[:line])
        column = max(exc.offset or 1, 1)
        token = lines[line][column - 1 : column + 9] if line < len(lines) else ""
        raise ExpressionError(
            field, f"syntax error ({exc.msg})", token or text[-10:], start + column
        ) from None
    except (ValueError, MemoryError, RecursionError) as exc:
        raise ExpressionError(field, f"not an expression ({exc})") from None
    depth, node, count = _shape(tree.body)
    builder = _Builder(text, field, names)
    if depth > MAX_DEPTH:
        raise builder.error(node, f"nested deeper than {MAX_DEPTH}")
    if count > MAX_NODES:
        raise _too_complex(field, f"{count} nodes (operators, calls, names, numbers)")
    return builder.build(tree.body)


def _too_complex(field: str, counted: str) -> ExpressionError:
    return ExpressionError(field, f"too complex: {counted}; at most {MAX_NODES} nodes are allowed")


def tree_size(expr: sp.Basic, limit: int | None = None) -> int:
    """Number of nodes of ``expr`` as a tree (shared subexpressions counted each time),
    counting stops past ``limit`` (then ``limit + 1`` is returned, in O(limit))."""
    count = 0
    for _ in sp.preorder_traversal(expr):
        count += 1
        if limit is not None and count > limit:
            break
    return count


def _sizes(node: sp.Basic, parts: list[tuple[int, int, int]]) -> tuple[int, int, int]:
    """:func:`derivative_sizes` of a node from those of its arguments."""
    if not parts:
        return 1, int(bool(node.is_Symbol)), 0
    size = 1 + sum(p[0] for p in parts)
    if node.is_Add:
        return size, 1 + sum(p[1] for p in parts), 1 + sum(p[2] for p in parts)
    if node.is_Mul:  # the product rule: a term per factor, per pair of factors
        first = second = 1
        for i, (s, d1, d2) in enumerate(parts):
            rest = size - s
            if d1:
                first += 1 + d1 + rest
            if d2:
                second += 1 + d2 + rest
            for s_j, d1_j, _ in parts[i + 1 :]:
                if d1 and d1_j:
                    second += 1 + d1 + d1_j + rest - s_j
        return size, first, second
    d1, d2 = sum(p[1] for p in parts), sum(p[2] for p in parts)
    if not d1:
        return size, 0, 0
    # the chain rule of f(u): f'(u) u' and f''(u) u'^2 + f'(u) u''
    return size, 2 + size + d1, 3 + 2 * size + 2 * d1 + d2


def derivative_sizes(expr: sp.Basic) -> tuple[int, int, int]:
    """Tree size of ``expr`` and estimates of the tree sizes of its first and second
    derivatives by one variable, as SymPy's product and chain rules write them out
    (unsimplified; every symbol counted as that variable), in one pass over the shared
    subexpressions.

    Returns
    -------
    size, first, second : int
    """
    memo: dict[sp.Basic, tuple[int, int, int]] = {}
    stack: list[tuple[sp.Basic, bool]] = [(expr, False)]
    while stack:
        node, ready = stack.pop()
        if node in memo:
            continue
        if not ready:
            stack.append((node, True))
            stack.extend((arg, False) for arg in node.args if arg not in memo)
            continue
        memo[node] = _sizes(node, [memo[arg] for arg in node.args])
    return memo[expr]
