"""User-built costs over HTTP: 422 naming ``cost.lagrangian`` (with token and position) or
the sum's term, and jobs of expression / sum costs on the free and planar2 models solved by a
real worker, with ``analysis.terms`` in the result."""

from __future__ import annotations

import copy
import math
from typing import Any

import pytest

from tests.service.conftest import FAST_SPEC, Stack

FREE_SPEC: dict[str, Any] = {
    "model": {"type": "free", "coordinates": 1},
    "cost": {"type": "expression", "lagrangian": "dq1**2 - 25*q1**2", "m": 1},
    "duration": 0.5,
    "boundary": {"type": "discrete", "start": {"q": [0.0]}, "end": {"q": [1.0]}},
}


def _with_cost(cost: dict[str, Any], spec: dict[str, Any] = FAST_SPEC) -> dict[str, Any]:
    return {**copy.deepcopy(spec), "cost": cost}


def test_a_lagrangian_outside_the_whitelist_is_422_naming_the_field(stack: Stack) -> None:
    spec = _with_cost({"type": "expression", "lagrangian": "__import__('os').system('x')", "m": 1})
    response = stack.client.post("/v1/jobs", json=spec)
    assert response.status_code == 422, response.text
    (error,) = response.json()["errors"]
    assert error["field"] == "cost.lagrangian"
    assert "attribute access is not allowed '.system' at position 17" in error["message"]


def test_a_lagrangian_with_unknown_symbols_is_422_naming_the_field(stack: Stack) -> None:
    spec = _with_cost({"type": "expression", "lagrangian": "dq1**2 + x", "m": 1}, FREE_SPEC)
    response = stack.client.post("/v1/jobs", json=spec)
    assert response.status_code == 422, response.text
    problem = response.json()
    assert problem["detail"].startswith("cost.lagrangian: unknown name (symbols: q1, dq1, t, pi)")
    (error,) = problem["errors"]
    assert error["field"] == "cost.lagrangian" and error["message"].endswith("'x' at position 10")


def test_a_non_positive_hessian_is_422(stack: Stack) -> None:
    spec = _with_cost({"type": "expression", "lagrangian": "-dq1**2", "m": 1}, FREE_SPEC)
    response = stack.client.post("/v1/jobs", json=spec)
    assert response.status_code == 422, response.text
    assert "is not positive definite" in response.json()["errors"][0]["message"]


def test_bad_sum_terms_are_422_naming_the_term(stack: Stack) -> None:
    spec = _with_cost(
        {
            "type": "sum",
            "terms": [
                {"weight": -1, "cost": {"type": "msd", "m": 1}},
                {"weight": 1, "cost": {"type": "expression", "lagrangian": "q1.real", "m": 1}},
            ],
        }
    )
    response = stack.client.post("/v1/jobs", json=spec)
    assert response.status_code == 422, response.text
    fields = {e["field"] for e in response.json()["errors"]}
    assert fields == {"cost.terms[0].weight", "cost.terms[1].cost.lagrangian"}


@pytest.mark.slow
def test_expression_and_sum_jobs_solve(stack: Stack) -> None:
    free = stack.submit({**copy.deepcopy(FREE_SPEC), "label": "free", "fresh": True})
    both = stack.submit(
        _with_cost(
            {
                "type": "sum",
                "terms": [
                    {"weight": 1.0, "cost": {"type": "msd", "m": 1}},
                    {
                        "weight": 0.5,
                        "cost": {"type": "expression", "lagrangian": "dq1**2 + dq2**2", "m": 1},
                    },
                ],
            }
        )
        | {"label": "sum", "fresh": True}
    )
    done = stack.wait(free["id"])
    assert done["state"] == "succeeded", done
    result = stack.client.get(f"/v1/jobs/{free['id']}/result").json()
    assert result["success"] and result["model"] == "free"
    assert math.isclose(result["cost"], 5.0 / math.tan(2.5), rel_tol=1e-9)
    done = stack.wait(both["id"])
    assert done["state"] == "succeeded", done
    result = stack.client.get(f"/v1/jobs/{both['id']}/result").json()
    assert result["cost_type"] == "sum"
    terms = result["analysis"]["terms"]
    assert [t["type"] for t in terms] == ["msd", "expression"]
    assert math.isclose(sum(t["weighted"] for t in terms), result["cost"], rel_tol=1e-8)
