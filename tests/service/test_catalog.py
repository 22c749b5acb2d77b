"""GET /v1/catalog: the shape agreed with the dashboard, and every entry usable as a spec."""

from __future__ import annotations

from typing import Any

from solver import validate_spec
from solver.contract.spec import LIMITS, ProblemSpec
from solver.formulation.costs import build_lagrangian
from tests.service.conftest import Stack


def _by_type(items: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {item["type"]: item for item in items}


def test_catalog_shape_and_values(stack: Stack) -> None:
    response = stack.client.get("/v1/catalog")
    assert response.status_code == 200, response.text
    body = response.json()
    assert set(body) == {"models", "costs", "bases", "limits", "statuses"}
    models, costs = _by_type(body["models"]), _by_type(body["costs"])
    assert {"planar2", "arm4", "path", "planar"} <= models.keys()
    assert {"msd", "mctc", "geodesic", "path_jerk"} <= costs.keys()

    planar2 = models["planar2"]
    assert planar2["coordinates"] == ["theta1", "theta2"]
    assert planar2["coordinate_units"] == ["rad", "rad"]
    assert planar2["hand"] == ["x", "y"]
    params = {p["name"]: p for p in planar2["parameters"]}
    assert params["l1"] == {
        "name": "l1",
        "default": 0.345,
        "unit": "m",
        "description": "upper-arm length",
        "choices": None,
    }
    assert params["m2"]["default"] == 1.11 and params["m2"]["unit"] == "kg"
    assert params["I1"]["unit"] == "kg m^2"
    assert set(planar2["costs"]) == {"msd", "mctc", "geodesic", "expression", "sum"}
    assert set(models["free"]["costs"]) == {"expression", "sum"}
    assert models["free"]["hand"] == [] and models["free"]["coordinates"] == ["q1"]
    symbols = costs["expression"]["symbols"]
    assert {"q1", "d6q2", "x", "d6y", "tau1", "d4tau2", "t", "pi"} <= set(symbols["planar2"])
    assert {"z", "tau4", "d4tau4"} <= set(symbols["arm4"]) and "tau5" not in symbols["arm4"]
    assert "x" not in symbols["free"] and "q8" in symbols["free"]
    assert models["arm4"]["coordinates"] == ["theta", "eta", "zeta", "phi"]
    assert models["arm4"]["hand"] == ["x", "y", "z"]
    # msd on arm4 alone is singular everywhere (3 hand coordinates, 4 joints): in a sum only
    assert "rank 3" in models["arm4"]["cost_conditions"]["msd"]
    assert set(models["arm4"]["costs"]) == {"msd", "mctc", "geodesic", "expression", "sum"}

    assert costs["msd"]["parameters"] == [
        {
            "name": "m",
            "default": 3,
            "unit": None,
            "description": "derivative order (3: minimum jerk)",
            "choices": None,
        }
    ]
    assert set(costs["mctc"]["models"]) == {"planar2", "planar", "arm4"}
    plane = {p["name"]: p for p in costs["mctc"]["parameters"]}["plane"]
    assert plane["choices"] == ["horizontal", "vertical"] and plane["default"] == "horizontal"
    assert "symbols" not in costs["msd"]

    bases = _by_type(body["bases"])  # and any registered from outside (tests/toys.py)
    assert list(bases)[:2] == ["jacobi", "fourier"]
    assert bases["jacobi"] == {"type": "jacobi", "boundary": ["discrete"]}
    assert bases["fourier"] == {"type": "fourier", "boundary": ["rhythmic", "periodic"]}
    assert body["limits"]["order_max"] == LIMITS["order_max"] == 80
    assert body["limits"]["intervals"] == LIMITS["intervals"] == 400


def test_catalog_says_where_a_cost_applies_only_on_conditions(stack: Stack) -> None:
    """msd is offered on the planar arm, but on its own only with 2 links: the catalog says
    so on both the cost and the model, from the registries (solver.formulation.costs.conditions)."""
    body = stack.client.get("/v1/catalog").json()
    costs, models = _by_type(body["costs"]), _by_type(body["models"])
    assert set(costs["msd"]["conditions"]) == {"planar", "arm4"}
    assert costs["msd"]["conditions"]["arm4"].startswith(
        "on its own only with at most 3 coordinates (arm4 has 4)"
    )
    condition = costs["msd"]["conditions"]["planar"]
    assert condition.startswith("on its own only with at most 2 coordinates (planar has 2 to 4)")
    assert "'sum'" in condition and "rank 2" in condition
    assert models["planar"]["cost_conditions"] == {"msd": condition}
    assert models["planar2"]["cost_conditions"] == {} and costs["mctc"]["conditions"] == {}
    assert costs["path_jerk"]["conditions"] == {}  # the path has one coordinate, two hand ones


def test_catalog_lists_the_status_table(stack: Stack) -> None:
    """One table of statuses and messages (solver.contract.status.MESSAGES), for the dashboard."""
    from solver.contract.status import MESSAGES, Stage, Status

    statuses = {s["status"]: s for s in stack.client.get("/v1/catalog").json()["statuses"]}
    assert list(statuses) == [s.key for s in Status]
    assert statuses["converged"]["code"] == 0 and statuses["unbounded"]["code"] == 9
    assert statuses["max_iterations"]["messages"] == {
        stage.value: MESSAGES[stage][Status.MAX_ITERATIONS]
        for stage in (Stage.SOLVE, Stage.PARAMOPT, Stage.SHOOTING)
    }
    assert set(statuses["minimum"]["messages"]) == {"certificate"}


def test_every_catalog_pair_builds_and_validates(stack: Stack) -> None:
    """Each model with its defaults, and each cost the catalog lists for it, is a valid spec."""
    body = stack.client.get("/v1/catalog").json()
    costs = _by_type(body["costs"])
    for model in body["models"]:
        values = {p["name"]: p["default"] for p in model["parameters"] if p["default"] is not None}
        for p in model["parameters"]:
            if p["default"] is None and p["choices"]:
                values[p["name"]] = p["choices"][0]
        n = len(model["coordinates"])
        for cost_type in model["costs"]:
            assert model["type"] in costs[cost_type]["models"]
            cost = {p["name"]: p["default"] for p in costs[cost_type]["parameters"]}
            # the user-built costs have required parameters: a velocity-squared example
            example = {
                "type": "expression",
                "m": 1,
                "lagrangian": " + ".join(f"dq{i + 1}**2" for i in range(n)),
            }
            if cost_type == "expression":
                cost = {k: v for k, v in example.items() if k != "type"}
            if cost_type == "sum":
                cost = {"terms": [{"weight": 1.0, "cost": example}]}
            if cost_type in model["cost_conditions"]:  # offered in a sum with a joint term
                m = cost.get("m", 3)
                joint = {
                    **example,
                    "m": m,
                    "lagrangian": " + ".join(f"d{m}q{i + 1}**2" for i in range(n)),
                }
                cost_type, cost = (
                    "sum",
                    {
                        "terms": [
                            {"weight": 1.0, "cost": {"type": cost_type, **cost}},
                            {"weight": 1.0, "cost": joint},
                        ]
                    },
                )
            spec = ProblemSpec.model_validate(
                {
                    "model": {"type": model["type"], **values},
                    "cost": {"type": cost_type, **{k: v for k, v in cost.items() if v is not None}},
                    "boundary": {
                        "type": "discrete",
                        "start": {"q": [0.1] * n},
                        "end": {"q": [0.5] * n},
                    },
                }
            )
            lag = build_lagrangian(spec.model, spec.cost)
            assert lag.n == n
            validate_spec(spec)  # every pair the catalog offers is solvable


def test_catalog_is_in_the_openapi_schema(stack: Stack) -> None:
    schema = stack.client.get("/openapi.json").json()
    ok = schema["paths"]["/v1/catalog"]["get"]["responses"]["200"]["content"]["application/json"]
    assert ok["schema"] == {"$ref": "#/components/schemas/Catalog"}
    assert {"ModelInfo", "CostInfo", "BasisInfo", "ParameterInfo"} <= schema["components"][
        "schemas"
    ].keys()
