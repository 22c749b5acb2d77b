"""GET /v1/jobs/{id}/result is typed: OpenAPI carries the ResultDocument schema."""

from __future__ import annotations

from solver.contract.result import ResultDocument
from tests.service.conftest import FAST_SPEC, Stack


def test_openapi_declares_the_result_document(stack: Stack) -> None:
    schema = stack.client.get("/openapi.json").json()
    ok = schema["paths"]["/v1/jobs/{job_id}/result"]["get"]["responses"]["200"]
    assert ok["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/ResultDocument"
    }
    document = schema["components"]["schemas"]["ResultDocument"]
    assert {"success", "status", "stages", "coefficients", "trajectory", "solver_version"} <= set(
        document["required"]
    )
    assert document["additionalProperties"] is True


def test_served_result_validates_as_a_document(stack: Stack) -> None:
    job = stack.client.post("/v1/jobs", json={**FAST_SPEC, "label": "typed", "fresh": True}).json()
    assert stack.wait(job["id"])["state"] == "succeeded"
    body = stack.client.get(f"/v1/jobs/{job['id']}/result").json()
    doc = ResultDocument.model_validate(body)
    assert doc.success and doc.label == "typed"
    assert doc.coefficients.signature == "jacobi/m1/N10/n2/v1"
    assert "redundancy" not in body
