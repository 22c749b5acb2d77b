"""The HTTP API end to end: a real worker process solves what the API queues."""

from __future__ import annotations

import copy
import csv
import io
from typing import Any

import pytest
from sqlalchemy import func, select

from service.core.db import session_scope
from service.core.tables import Feature, Job
from tests.service.conftest import FAST_SPEC, Stack

PROBLEM = "application/problem+json"


def labelled(spec: dict[str, Any], label: str, **changes: Any) -> dict[str, Any]:
    """A copy of ``spec`` with ``label`` and top-level ``changes``."""
    return {**copy.deepcopy(spec), "label": label, **changes}


def test_submit_poll_result(stack: Stack) -> None:
    response = stack.client.post("/v1/jobs", json=labelled(FAST_SPEC, "e2e", fresh=True))
    assert response.status_code == 202, response.text
    job = response.json()
    assert response.headers["location"] == f"/v1/jobs/{job['id']}"
    assert job["state"] in ("queued", "running", "succeeded")
    assert job["links"]["result"] == f"/v1/jobs/{job['id']}/result"

    done = stack.wait(job["id"])
    assert done["state"] == "succeeded", done
    assert done["attempts"] == 1
    assert done["started_at"] and done["finished_at"]
    assert done["result"]["success"] and not done["result"]["reused"]
    assert done["error"] is None

    result = stack.client.get(f"/v1/jobs/{job['id']}/result").json()
    assert result["success"] is True
    assert result["cost"] == done["result"]["cost"]
    assert {"stages", "coefficients", "trajectory", "solver_version"} <= result.keys()

    response = stack.client.get(f"/v1/jobs/{job['id']}/trajectory.csv")
    assert response.headers["content-type"].startswith("text/csv")
    rows = list(csv.reader(io.StringIO(response.text)))
    assert rows[0] == ["t", "q1", "q2"]
    assert len(rows) - 1 == len(result["trajectory"]["t"])
    trajectory = result["trajectory"]
    assert [float(v) for v in rows[1]] == [trajectory["t"][0], *trajectory["q"][0]]

    with session_scope(stack.settings.database_url) as session:
        kinds = session.scalars(
            select(Feature.kind).where(Feature.result_id == done["result"]["id"])
        ).all()
    assert "joint" in kinds


def test_invalid_specs_are_422_naming_each_field(stack: Stack) -> None:
    before = _count_jobs(stack)
    bad = labelled(FAST_SPEC, "bad")
    bad["cost"] = {"type": "msd", "m": 99}
    bad["model"] = {"type": "planar2", "l1": -0.3, "l2": 0.32}
    bad["boundary"]["end"] = {"q": [0.0, "x"]}
    bad["surprise"] = 1
    response = stack.client.post("/v1/jobs", json=bad)
    assert response.status_code == 422
    assert response.headers["content-type"] == PROBLEM
    problem = response.json()
    assert problem["status"] == 422 and problem["type"].endswith("/validation")
    fields = {error["field"] for error in problem["errors"]}
    assert fields == {"cost.m", "model.l1", "boundary.end.q[1]", "surprise"}
    for name in fields:
        assert name in problem["detail"]

    for spec, field in [
        ({k: v for k, v in FAST_SPEC.items() if k != "boundary"}, "boundary"),
        ({**FAST_SPEC, "model": {"type": "octopus"}}, "model"),
        ({**FAST_SPEC, "solver": {"order_max": 10_000}}, "solver.order_max"),
    ]:
        response = stack.client.post("/v1/jobs", json=spec)
        assert response.status_code == 422
        assert field in {e["field"] for e in response.json()["errors"]}

    response = stack.client.post(
        "/v1/jobs", content=b"{not json", headers={"content-type": "application/json"}
    )
    assert response.status_code == 422
    assert _count_jobs(stack) == before, "an invalid spec must never become a job"


def test_unsolvable_spec_is_422(stack: Stack) -> None:
    spec = labelled(FAST_SPEC, "unreachable")
    spec["boundary"]["end"] = {"hand": [3.0, 0.0]}  # the arm is 0.62 m long
    response = stack.client.post("/v1/jobs", json=spec)
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == PROBLEM


def test_msd_alone_on_a_redundant_planar_arm_is_422_naming_the_field(stack: Stack) -> None:
    """A hand cost on 3 links leaves the joints undetermined (singular Legendre matrix)."""
    link = {"l": 0.3, "m": 1.0, "r": 0.15, "I": 0.01}
    spec = {
        "label": "msd on three links",
        "model": {"type": "planar", "links": [link] * 3},
        "cost": {"type": "msd", "m": 1},
        "boundary": {
            "type": "discrete",
            "start": {"q": [0.3, 0.6, 0.4]},
            "end": {"q": [0.9, 0.8, 0.6]},
        },
    }
    response = stack.client.post("/v1/jobs", json=spec)
    assert response.status_code == 422, response.text
    (error,) = response.json()["errors"]
    assert error["field"] == "cost"
    assert error["message"].startswith("not defined for model 'planar' with 3 joints")
    assert "rank 2" in error["message"] and "'sum'" in error["message"]
    # with a joint-space term of the same order m, the sum is well posed and accepted
    spec["cost"] = {
        "type": "sum",
        "terms": [
            {"weight": 1.0, "cost": {"type": "msd", "m": 1}},
            {"weight": 0.1, "cost": {"type": "geodesic"}},
        ],
    }
    assert stack.client.post("/v1/jobs", json=spec).status_code == 202


@pytest.mark.slow
def test_idempotency_key(stack: Stack) -> None:
    spec = labelled(FAST_SPEC, "idem", fresh=True)
    first = stack.submit(spec, **{"Idempotency-Key": f"key-{stack.name}"})
    again = stack.submit(spec, **{"Idempotency-Key": f"key-{stack.name}"})
    assert again["id"] == first["id"]
    other = stack.submit(spec)
    assert other["id"] != first["id"]

    changed = labelled(FAST_SPEC, "idem-changed", fresh=True)
    response = stack.client.post(
        "/v1/jobs", json=changed, headers={"Idempotency-Key": f"key-{stack.name}"}
    )
    assert response.status_code == 422
    assert response.json()["job_id"] == first["id"]
    for job in (first, other):
        assert stack.wait(job["id"])["state"] == "succeeded"


def test_identical_specs_reuse_the_result(stack: Stack) -> None:
    spec = labelled(FAST_SPEC, "dedupe", duration=1.25)
    first = stack.wait(stack.submit(spec)["id"])
    assert first["state"] == "succeeded"

    again = stack.submit(labelled(spec, "dedupe, another label"))
    assert again["state"] == "succeeded"
    assert again["result"]["reused"] is True
    assert again["result"]["id"] == first["result"]["id"]
    reused = stack.client.get(f"/v1/jobs/{again['id']}/result").json()
    assert reused["cost"] == first["result"]["cost"]

    fresh = stack.submit(labelled(spec, "dedupe", fresh=True))
    assert fresh["state"] in ("queued", "running")
    fresh = stack.wait(fresh["id"])
    assert fresh["state"] == "succeeded"
    assert fresh["result"]["id"] != first["result"]["id"]
    assert fresh["result"]["reused"] is False


def test_list_filters_and_cursor_pagination(stack: Stack) -> None:
    label = f"page-{stack.name}"
    ids = [stack.submit(labelled(FAST_SPEC, label))["id"] for _ in range(5)]
    for job_id in ids:
        stack.wait(job_id)

    seen: list[str] = []
    cursor = None
    while True:
        params = {"label": label, "limit": 2, **({"cursor": cursor} if cursor else {})}
        response = stack.client.get("/v1/jobs", params=params)
        assert response.status_code == 200
        page = response.json()
        assert len(page["items"]) <= 2
        seen += [item["id"] for item in page["items"]]
        cursor = page["next_cursor"]
        if cursor is None:
            assert "link" not in response.headers
            break
        assert 'rel="next"' in response.headers["link"]
    assert seen == ids[::-1], "newest first, each job once"

    for params, expected in [
        ({"label": label, "state": "succeeded"}, 5),
        ({"label": label, "state": "queued"}, 0),
        ({"label": label, "model": "planar2", "cost": "msd"}, 5),
        ({"label": label, "cost": "mctc"}, 0),
    ]:
        items = stack.client.get("/v1/jobs", params={**params, "limit": 200}).json()["items"]
        assert len(items) == expected, params

    assert stack.client.get("/v1/jobs", params={"cursor": "garbage!"}).status_code == 400
    response = stack.client.get("/v1/jobs", params={"state": "sleeping"})
    assert response.status_code == 422
    assert response.json()["errors"][0]["field"] == "query.state"


def test_not_found_and_conflicts_are_problems(stack: Stack) -> None:
    for method, path in [
        ("GET", "/v1/jobs/nope"),
        ("GET", "/v1/jobs/nope/result"),
        ("GET", "/v1/jobs/nope/trajectory.csv"),
        ("POST", "/v1/jobs/nope:cancel"),
        ("GET", "/v1/nothing-here"),
    ]:
        response = stack.client.request(method, path)
        assert response.status_code == 404, path
        assert response.headers["content-type"] == PROBLEM
        assert response.json()["status"] == 404

    done = stack.wait(stack.submit(labelled(FAST_SPEC, "conflict"))["id"])
    response = stack.client.post(f"/v1/jobs/{done['id']}:cancel")
    assert response.status_code == 409
    assert response.json()["state"] == "succeeded"
    assert stack.client.delete("/v1/jobs").status_code == 405


def test_health_and_readiness(stack: Stack) -> None:
    assert stack.client.get("/healthz").json() == {"status": "ok"}
    ready = stack.client.get("/readyz")
    assert ready.status_code == 200, ready.text
    assert ready.json()["checks"] == {"database": "ok", "broker": "ok"}
    assert "/v1/jobs" in stack.client.get("/openapi.json").json()["paths"]
    assert stack.client.get("/docs").status_code == 200


def _count_jobs(stack: Stack) -> int:
    with session_scope(stack.settings.database_url) as session:
        return session.scalar(select(func.count()).select_from(Job))


def test_every_route_has_a_response_model_in_openapi(stack: Stack) -> None:
    """Each operation's success response names a schema: a component (``$ref``) for JSON,
    a string for the text media types (CSV, Prometheus); none is an untyped object."""
    spec = stack.client.app.openapi()  # type: ignore[attr-defined]
    operations = [
        (method.upper(), path, op)
        for path, ops in spec["paths"].items()
        for method, op in ops.items()
    ]
    assert len(operations) >= 24
    untyped = []
    for method, path, op in operations:
        success = [r for code, r in op["responses"].items() if code.startswith("2")]
        assert len(success) == 1, (method, path)
        content = success[0].get("content", {})
        json_schema = content.get("application/json", {}).get("schema")
        if json_schema is not None:
            if "$ref" not in json_schema:
                untyped.append((method, path, json_schema))
            continue
        assert content and all(c.get("schema") == {"type": "string"} for c in content.values())
    assert untyped == []
    for name in ("FitOut", "FitPage", "Health", "Readiness", "ExampleList", "ExampleSpec"):
        assert name in spec["components"]["schemas"]
