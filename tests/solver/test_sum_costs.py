"""Weighted sums of costs: the Lagrangian is sum_k w_k F_k, the cost is the weighted sum of
the terms' values (``analysis.terms``), and the order rules of the method are enforced."""

from __future__ import annotations

import functools
import json

import pydantic
import pytest
import sympy as sp
from conftest import exact_cost, table1_spec

from solver import solve_spec, validate_spec
from solver.contract.spec import GeodesicSpec, MsdSpec, Planar2Spec, SumSpec
from solver.formulation.costs import build_lagrangian

TABLE1_ARM = Planar2Spec(type="planar2", l1=0.30, l2=0.32)


def _sum_spec(*terms: tuple[float, dict]) -> dict:
    spec = table1_spec(3)
    spec["cost"] = {"type": "sum", "terms": [{"weight": w, "cost": c} for w, c in terms]}
    return spec


@functools.cache
def _solve(terms_json: str) -> dict:
    return solve_spec(_sum_spec(*json.loads(terms_json)))


def _solve_terms(*terms: tuple[float, dict]) -> dict:
    return _solve(json.dumps(terms))


def test_lagrangian_is_the_weighted_sum_and_m_the_highest_order():
    cost = SumSpec.model_validate(
        {
            "type": "sum",
            "terms": [
                {"weight": 0.8, "cost": {"type": "msd", "m": 3}},
                {"weight": 0.25, "cost": {"type": "geodesic"}},
            ],
        }
    )
    lag = build_lagrangian(TABLE1_ARM, cost)
    msd = build_lagrangian(TABLE1_ARM, MsdSpec(type="msd", m=3))
    geo = build_lagrangian(TABLE1_ARM, GeodesicSpec(type="geodesic"))
    assert (lag.m, lag.jet.order) == (3, 6)
    assert sp.simplify(lag.expr - (sp.Float(0.8) * msd.expr + sp.Float(0.25) * geo.expr)) == 0


def test_half_plus_half_min_jerk_is_min_jerk():
    """0.5 msd(3) + 0.5 msd(3) = msd(3): Table 1's C* = 796.6359937596 (to 1e-9)."""
    result = _solve_terms((0.5, {"type": "msd", "m": 3}), (0.5, {"type": "msd", "m": 3}))
    assert result["success"], result["message"]
    assert result["cost_type"] == "sum" and result["m"] == 3
    assert exact_cost(3) == pytest.approx(796.6359937596, rel=1e-12)
    assert result["cost"] == pytest.approx(exact_cost(3), rel=1e-9)
    terms = result["analysis"]["terms"]
    assert [t["type"] for t in terms] == ["msd", "msd"]
    for t in terms:
        assert t["weight"] == 0.5
        assert t["value"] == pytest.approx(exact_cost(3), rel=1e-9)
        assert t["weighted"] == pytest.approx(0.5 * t["value"], rel=1e-15)
    assert sum(t["weighted"] for t in terms) == pytest.approx(result["cost"], rel=1e-10)


def test_min_jerk_plus_geodesic_trades_one_term_against_the_other():
    """msd(3) + 10 geodesic (order 1): a converged minimum whose jerk term exceeds the
    jerk minimum C*_3 and whose terms add up to the cost."""
    result = _solve_terms((1.0, {"type": "msd", "m": 3}), (10.0, {"type": "geodesic"}))
    assert result["success"], result["message"]
    sh, po = result["stages"]["shooting"], result["stages"]["paramopt"]
    assert sh["status"] == "converged" and sh["cost"] <= po["cost"] * (1 + 1e-12)
    jerk, geo = result["analysis"]["terms"]
    assert jerk["value"] > exact_cost(3) * (1 + 1e-6)
    assert geo["value"] > 0
    assert jerk["weighted"] + geo["weighted"] == pytest.approx(result["cost"], rel=1e-10)
    assert result["cost"] > exact_cost(3)


@pytest.mark.parametrize(
    "terms, field",
    [
        ([], "cost.terms"),
        ([(0.0, {"type": "msd", "m": 3})], "cost"),
        ([(-0.1, {"type": "msd", "m": 3}), (1.0, {"type": "msd", "m": 3})], "cost.terms.0.weight"),
        ([(float("inf"), {"type": "msd", "m": 3})], "cost.terms.0.weight"),
        (
            [(1.0, {"type": "sum", "terms": [{"weight": 1, "cost": {"type": "msd"}}]})],
            "cost.terms.0.cost",
        ),
    ],
    ids=["no-terms", "all-zero", "negative", "infinite", "nested-sum"],
)
def test_bad_terms_fail_the_schema(terms, field):
    with pytest.raises(pydantic.ValidationError) as info:
        validate_spec(_sum_spec(*terms))
    locs = {
        ".".join(str(p) for p in e["loc"] if p not in ("sum", "msd")) for e in info.value.errors()
    }
    assert any(loc.startswith(field) for loc in locs), locs


def test_a_zero_weight_top_order_term_is_rejected():
    spec = _sum_spec((0.0, {"type": "msd", "m": 3}), (1.0, {"type": "geodesic"}))
    with pytest.raises(
        ValueError,
        match=r"cost.terms: the terms of the highest order m = 3 "
        r"have total weight 0",
    ):
        validate_spec(spec)


def test_a_term_not_defined_for_the_model_is_named():
    spec = _sum_spec((1.0, {"type": "msd", "m": 3}), (1.0, {"type": "path_jerk"}))
    with pytest.raises(
        ValueError,
        match=r"cost.terms\[1\].cost: cost 'path_jerk' is not "
        r"defined for model 'planar2'",
    ):
        validate_spec(spec)
