"""The safe Lagrangian parser: what it builds, what it refuses (with token and position),
injection attempts, and a hypothesis fuzz (never anything but a SymPy expression or an
ExpressionError, never evaluation of the text)."""

from __future__ import annotations

import ast
import builtins

import pydantic
import pytest
import sympy as sp
import sympy.parsing.sympy_parser as sympy_parser
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from solver.contract.expression import MAX_LENGTH, ExpressionError, canonical, jet_names, parse
from solver.contract.spec import ExpressionSpec

q1, dq1, d3q1 = sp.symbols("q1 dq1 d3q1", real=True)
t = sp.Symbol("t", real=True)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("dq1**2 - 25*q1**2", dq1**2 - 25 * q1**2),
        ("d3q1**2 / 2", d3q1**2 / 2),
        (
            "sin(q1)*cos(t) + exp(-t) - log(2) + sqrt(q1**2 + 1) + tanh(dq1) + tan(q1)",
            sp.sin(q1) * sp.cos(t)
            + sp.exp(-t)
            - sp.log(2)
            + sp.sqrt(q1**2 + 1)
            + sp.tanh(dq1)
            + sp.tan(q1),
        ),
        ("pi * q1 ** 0.5", sp.pi * q1 ** sp.Float(0.5)),
        ("+q1 - -q1", 2 * q1),
        ("q1**-2", q1**-2),
        ("(\n q1\n + dq1)", q1 + dq1),
    ],
)
def test_builds_the_sympy_expression(text, expected):
    assert parse(text) == expected


def test_equal_expressions_have_one_canonical_text():
    a = canonical(parse("dq1**2 - 25*q1**2"))
    assert a == canonical(parse("-25 * q1 ** 2 + dq1**2"))
    assert a == canonical(parse("(dq1)**2 - (5*q1)**2"))
    assert a != canonical(parse("dq1**2 - 24*q1**2"))


@pytest.mark.parametrize(
    "text, reason, token, position",
    [
        ("__import__('os').system('x')", "attribute access is not allowed", ".system", 17),
        ("().__class__.__bases__", "attribute access is not allowed", ".__bases__", 13),
        ("lambda: 0", "lambdas are not allowed", "lambda: 0", 1),
        ("q1.real", "attribute access is not allowed", ".real", 3),
        ("dq1**2 + q1**99999999", "exponent above the limit", "99999999", 14),
        ("9**9**9**9", "exponent above the limit", "9**9", 7),
        ("(q1**12)**12", "exponent above the limit", "(q1**12)**12", 1),
        ("q1**dq1", "exponents must be numbers", "dq1", 5),
        ("__import__('os')", "call of '__import__' is not allowed", "__import__", 1),
        ("eval('1')", "call of 'eval' is not allowed", "eval", 1),
        ("q1 + __builtins__", "dunder names are not allowed", "__builtins__", 6),
        ("q1 + 'x'", "only numbers are allowed", "'x'", 6),
        ("q1[0]", "subscripts are not allowed", "q1[0]", 1),
        ("q1 + (1 if q1 else 2)", "ifexp is not allowed", "1 if q1 else 2", 7),
        ("q1 < 1", "compare is not allowed", "q1 < 1", 1),
        ("[q1]", "list is not allowed", "[q1]", 1),
        ("q1 ^ 2", "operator not allowed", "q1 ^ 2", 1),
        ("sin(q1, 2)", "sin takes exactly one argument", "sin(q1, 2)", 1),
        ("sin(x=q1)", "sin takes exactly one argument", "sin(x=q1)", 1),
        ("cos", "function 'cos' must be called", "cos", 1),
        ("True * q1", "only numbers are allowed", "True", 1),
        ("q1 * 1j", "only numbers are allowed", "1j", 6),
        ("q1 / 0", "division by zero", "q1 / 0", 1),
        ("log(0) * q1", "not a finite real number", "log(0)", 1),
        ("sqrt(-1) * q1", "not a finite real number", "sqrt(-1)", 1),
        ("exp(1000) * q1", "number out of range", "exp(1000)", 1),
        ("1e999 * q1", "number out of range", "1e999", 1),
        ("é + q1.imag", "attribute access is not allowed", ".imag", 7),
        ("q1 +", "syntax error", "q1 +", 1),
        ("import os", "syntax error", "import os", 1),
        ("q1; q1", "syntax error", "; q1", 3),
        ("(q1 := 3)", "namedexpr is not allowed", "q1 := 3", 2),
        ("-" * 60 + "q1", "nested deeper than 50", "q1", 61),
    ],
)
def test_refuses_with_token_and_position(text, reason, token, position):
    with pytest.raises(ExpressionError) as info:
        parse(text)
    exc = info.value
    assert exc.field == "cost.lagrangian"
    assert exc.reason.startswith(reason), exc.reason
    assert (exc.token, exc.position) == (token, position)
    assert str(exc) == f"cost.lagrangian: {exc.reason} {token!r} at position {position}"


def test_refuses_text_longer_than_the_limit_and_empty_text():
    with pytest.raises(ExpressionError, match=f"longer than {MAX_LENGTH} characters"):
        parse("q1" + "+q1" * 700)
    with pytest.raises(ExpressionError, match="empty expression"):
        parse("   ")
    with pytest.raises(ExpressionError, match="null bytes"):
        parse("q1\x00")


def test_unknown_names_are_refused_with_a_table():
    with pytest.raises(ExpressionError) as info:
        parse("dq1**2 + x", names={"q1", "dq1"})
    assert (info.value.reason, info.value.token, info.value.position) == ("unknown name", "x", 10)


def test_the_spec_reports_the_field_and_position():
    with pytest.raises(pydantic.ValidationError) as info:
        ExpressionSpec.model_validate({"type": "expression", "m": 1, "lagrangian": "q1.real"})
    (error,) = info.value.errors()
    assert error["loc"] == ("lagrangian",)
    assert "attribute access is not allowed '.real' at position 3" in error["msg"]


def test_jet_names_accept_the_aliases():
    assert jet_names("q1", 3) == {
        "q1": 0,
        "dq1": 1,
        "ddq1": 2,
        "d3q1": 3,
        "d1q1": 1,
        "d2q1": 2,
        "dddq1": 3,
    }


# --- fuzz ---------------------------------------------------------------------------------

_ATOMS = ["q1", "dq1", "t", "pi", "2", "0.5", "0", "1e308", "x", "__class__", "'s'", "()"]
_TOKENS = _ATOMS + [
    "+",
    "-",
    "*",
    "/",
    "**",
    "(",
    ")",
    ".",
    ",",
    "[",
    "]",
    "lambda",
    ":",
    "sin(",
    "exp(",
    "__import__(",
    "if",
    "else",
    "=",
    ";",
    "\n",
    " ",
]


def _no_evaluation(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make eval, exec and SymPy's text parser fail loudly if the parser ever reaches them."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the parser evaluated its input")

    for name in ("eval", "exec"):
        monkeypatch.setattr(builtins, name, forbidden)
    monkeypatch.setattr(sympy_parser, "parse_expr", forbidden)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.sampled_from(_TOKENS), max_size=40).map("".join))
def test_fuzz_token_soup_is_an_expression_or_an_expression_error(text):
    try:
        out = parse(text, names={"q1", "dq1", "x"})
    except ExpressionError as exc:
        assert exc.field == "cost.lagrangian"
        assert 0 <= exc.position <= len(text) + 1
        return
    assert isinstance(out, sp.Expr)
    assert out.free_symbols <= {sp.Symbol(n, real=True) for n in ("q1", "dq1", "t", "x")}
    assert not out.has(sp.zoo, sp.nan, sp.oo, sp.I)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=80))
def test_fuzz_arbitrary_text_never_escapes(text):
    try:
        out = parse(text)
    except ExpressionError:
        return
    assert isinstance(out, sp.Expr)


_leaf = st.sampled_from(["q1", "dq1", "t", "pi", "3", "0.25"])


def _node(children):
    return st.one_of(
        st.tuples(children, st.sampled_from(["+", "-", "*"]), children).map(
            lambda p: f"({p[0]} {p[1]} {p[2]})"
        ),
        st.tuples(children, st.integers(-3, 3)).map(lambda p: f"({p[0]})**{p[1]}"),
        st.tuples(st.sampled_from(["sin", "cos", "tanh"]), children).map(
            lambda p: f"{p[0]}({p[1]})"
        ),
    )


@settings(max_examples=150, deadline=None)
@given(st.recursive(_leaf, _node, max_leaves=12))
def test_fuzz_valid_expressions_match_sympy_on_the_same_tree(text):
    """Grammatical texts parse to the expression SymPy builds from the same AST by hand."""
    try:
        out = parse(text)
    except ExpressionError as exc:  # 0**-k, exponent growth: refused, never crashes
        assert exc.reason.startswith(
            ("division by zero", "exponent above", "not a finite", "number out of range")
        ), exc.reason
        return

    env = {"q1": q1, "dq1": dq1, "t": t, "pi": sp.pi}
    funcs = {"sin": sp.sin, "cos": sp.cos, "tanh": sp.tanh}

    def build(node):
        if isinstance(node, ast.Constant):
            return sp.Integer(node.value) if isinstance(node.value, int) else sp.Float(node.value)
        if isinstance(node, ast.Name):
            return env[node.id]
        if isinstance(node, ast.UnaryOp):
            return -build(node.operand)
        if isinstance(node, ast.Call):
            return funcs[node.func.id](build(node.args[0]))
        a, b = build(node.left), build(node.right)
        if isinstance(node.op, ast.Add):
            return a + b
        if isinstance(node.op, ast.Sub):
            return a - b
        return a * b if isinstance(node.op, ast.Mult) else a**b

    assert out == build(ast.parse(text, mode="eval").body)


def test_parse_never_calls_eval_or_sympify(monkeypatch):
    _no_evaluation(monkeypatch)
    assert parse("dq1**2 + sin(q1)") == dq1**2 + sp.sin(q1)
    with pytest.raises(ExpressionError):
        parse("__import__('os').system('true')")
