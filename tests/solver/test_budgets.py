"""Complexity and time budgets of user Lagrangians, checked before any work is queued, and
the budget that makes symbolic work stop (solver.support.budget)."""

from __future__ import annotations

import json
import time

import pytest
import sympy as sp

from solver import validate_spec
from solver.contract.expression import (
    MAX_DERIVED,
    MAX_HESSIAN,
    MAX_NODES,
    ExpressionError,
    derivative_sizes,
    parse,
    tree_size,
)
from solver.derivation.cache import lagrangian
from solver.derivation.kernels import generate_source
from solver.formulation.problem import JetSymbols, total_derivative
from solver.support import budget
from solver.support.budget import BudgetExceeded
from tests.heavy_expressions import ARM4_M6, sine_product

ARM4 = {"type": "arm4"}
ARM4_JSON = json.dumps(ARM4, separators=(",", ":"))
PLANAR2 = {"type": "planar2"}


def _spec(model: dict, text: str, m: int) -> dict:
    n = 4 if model["type"] == "arm4" else 2
    return {
        "model": model,
        "cost": {"type": "expression", "lagrangian": text, "m": m},
        "duration": 1.0,
        "boundary": {
            "type": "discrete",
            "start": {"q": [0.1 * (i + 1) for i in range(n)]},
            "end": {"q": [0.2 * (i + 2) for i in range(n)]},
        },
    }


def test_a_product_of_100_sines_is_refused_at_the_parse() -> None:
    text = sine_product(100)
    assert 1500 < len(text) < 2000
    with pytest.raises(
        ExpressionError,
        match=rf"too complex: 707 names, numbers and operators; at most {MAX_NODES} nodes",
    ):
        parse(text)
    with pytest.raises(ValueError, match=r"cost.expression.lagrangian\n  Value error, too complex"):
        validate_spec(_spec(PLANAR2, text, 3))


def test_the_node_count_is_that_of_the_syntax_tree() -> None:
    # each factor sin(a*q1+q2): the call, its name, +, *, a, q1, q2; and a * per factor
    sines = 60
    text = "*".join(f"sin({0.5 + 0.01 * i:.2f}*q1+q2)" for i in range(sines))
    with pytest.raises(ExpressionError, match="nested deeper"):
        parse(text)
    parse(sine_product(60))  # 8 nodes a factor: 480 + the rest, under the budget
    with pytest.raises(ExpressionError, match=r"too complex: 501 nodes \(operators"):
        parse(sine_product(60) + "*sin(q1)*sin(q2)*sin(q1+q2)")  # 427 + 14 tokens, 488 + 13 nodes
    with pytest.raises(ExpressionError, match=r"too complex: 567 names, numbers and operators"):
        parse(sine_product(80))  # counted on the text, before the parse


def test_arm4_m6_is_refused_before_its_derivation() -> None:
    """d6x on arm4 grows about five times per order from x's 32 nodes; deriving it takes
    minutes. The size budget refuses it from x's size alone."""
    started = time.monotonic()
    with pytest.raises(
        ValueError,
        match=r"cost.lagrangian: too complex: d6[xyz] would have more "
        rf"than {MAX_DERIVED} nodes \(the derivative of order 0 has \d\d\)",
    ):
        validate_spec(_spec(ARM4, ARM4_M6, 6))
    assert time.monotonic() - started < 2.0  # no derivative was taken (generous: milliseconds)


def test_the_derivative_sizes_of_arm4_hand_match_the_budget_rule() -> None:
    """The rule refuses d^k x when size(d^j x) * 4^(k - j) passes the budget: 4 is a lower
    bound of the real growth, measured here; d4x (m = 4) passes, d5x does not."""
    from solver.derivation.cache import MODEL_SPEC
    from solver.formulation.models import MODELS

    model = MODEL_SPEC.validate_python(ARM4)
    jet = JetSymbols(4, 6)
    x = MODELS["arm4"].hand_expr(model, jet.q[0])[0]
    sizes = [tree_size(x)]
    for _ in range(4):
        x = total_derivative(x, jet)
        sizes.append(tree_size(x))
    growth = [b / a for a, b in zip(sizes, sizes[1:], strict=False)]
    assert min(growth) > 3.4 and max(growth) < 6.0, (sizes, growth)
    assert sizes[4] < MAX_DERIVED < sizes[4] * 4


def test_the_second_derivative_estimate_follows_sympy() -> None:
    """The estimate against the tree sizes of SymPy's own derivatives of a product of
    sines (an independent count): an upper estimate, by at most 1.5 (first derivative)
    and 1.8 (second; SymPy merges the two orders of a pair of factors, and equal terms)."""
    q = sp.Symbol("q", real=True)
    for n in (3, 6, 12, 20):
        expr = sp.Mul(*[sp.sin((k + 1) * q**2 + 1) for k in range(n)])
        size, first, second = derivative_sizes(expr)
        assert size == tree_size(expr)
        d1, d2 = tree_size(sp.diff(expr, q)), tree_size(sp.diff(expr, q, 2))
        assert 1.0 < first / d1 < 1.5, (n, first, d1)
        assert 1.0 < second / d2 < 1.8, (n, second, d2)


def test_a_short_text_with_huge_second_derivatives_is_refused() -> None:
    """A product of thirteen hand derivatives on arm4: 16 000 nodes in the jet (under
    MAX_DERIVED), second derivatives estimated at 2.3e6 (the product rule over factors of
    up to 2 170 nodes each); without the last factor, 1.3e6 pass."""
    light = "d3x**2+d3y**2+d3z**2+x*y*z*dx*dy*dz*ddx*ddy*ddz*d3x*d3y*d3z"
    with pytest.raises(
        ExpressionError, match=r"cost.lagrangian: too complex: the second derivatives of F"
    ):
        lagrangian(ARM4_JSON, _expression(light + "*(d3x+d3y+d3z)"))
    size, _, second = derivative_sizes(lagrangian(ARM4_JSON, _expression(light)).expr)
    assert size < MAX_DERIVED and 1e6 < second < MAX_HESSIAN


def _expression(text: str, m: int = 3) -> str:
    return json.dumps({"type": "expression", "lagrangian": text, "m": m})


def test_the_derivation_stops_at_its_time_budget_naming_the_field() -> None:
    spec = _spec(ARM4, "d4x**2 + d4y**2 + d4z**2 + d4q1**2", 4)
    lagrangian.cache_clear()
    with (
        budget.limited(0.0),
        pytest.raises(
            ValueError, match=r"cost.lagrangian: the derivation of F stopped: time budget of 0 s"
        ),
    ):
        validate_spec(spec, cache_dir=None)


def test_a_budget_stops_on_cancel_and_deadline_and_nests() -> None:
    budget.check()  # no budget: nothing to check
    with budget.limited(60.0):
        budget.check()
        with budget.limited(should_stop=lambda: True), pytest.raises(BudgetExceeded) as stop:
            budget.check()
        assert stop.value.cancelled
        budget.check()  # the outer budget again
    with budget.limited(0.0), pytest.raises(BudgetExceeded, match="time budget of 0 s") as late:
        budget.check()
    assert not late.value.cancelled


def test_kernel_generation_stops_when_cancelled() -> None:
    lag = lagrangian('{"type":"planar2"}', '{"type":"msd","m":3}')
    symbols = lag.jet.flat(lag.m)
    calls = []

    def should_stop() -> bool:
        calls.append(1)
        return len(calls) > 3

    with budget.limited(should_stop=should_stop), pytest.raises(BudgetExceeded):
        generate_source(lag.expr, symbols, lag.jet.t, lag.n, lag.m, "key")
    assert len(calls) == 4  # stopped at the fourth check: after three gradient entries
    assert generate_source(lag.expr, symbols, lag.jet.t, lag.n, lag.m, "key").startswith("#")


def test_legitimate_heavy_costs_stay_under_the_budgets() -> None:
    for model, cost in (
        ('{"type":"arm4"}', '{"type":"geodesic"}'),
        ('{"type":"planar2"}', '{"type":"mctc"}'),
        ('{"type":"planar2"}', '{"type":"msd","m":3}'),
    ):
        size, _, second = derivative_sizes(lagrangian(model, cost).expr)
        assert size < MAX_DERIVED and second < MAX_HESSIAN / 50, (cost, size, second)
