"""Issue 15: every attack on the API is a 4xx (never a 500), on both backends."""

from __future__ import annotations

import base64
import copy
import json
from typing import Any

import pytest

from tests.service.conftest import FAST_SPEC, Stack

PROBLEM = "application/problem+json"


def _spec(label: str, **changes: Any) -> dict[str, Any]:
    return {**copy.deepcopy(FAST_SPEC), "label": label, **changes}


def _cursor(value: Any) -> str:
    return base64.urlsafe_b64encode(json.dumps(value).encode()).decode().rstrip("=")


def _fields(response: Any) -> set[str]:
    return {error["field"] for error in response.json().get("errors", [])}


@pytest.mark.parametrize(
    ("method", "url", "body", "status", "field"),
    [
        ("POST", "/v1/jobs", _spec("a\u0000b"), 422, "label"),
        ("GET", "/v1/jobs?label=%00", None, 422, "label"),
        ("GET", "/v1/jobs?model=%00", None, 422, "model"),
        ("GET", "/v1/jobs?cost=x%00y", None, 422, "cost"),
        ("GET", "/v1/jobs/%00", None, 404, None),
        ("GET", "/v1/jobs/%00/result", None, 404, None),
        ("GET", "/v1/jobs/%00/trajectory.csv", None, 404, None),
        ("POST", "/v1/jobs/%00:cancel", None, 404, None),
        ("GET", "/v1/sweeps/%00", None, 404, None),
        ("POST", "/v1/search", {"job_id": "\u0000"}, 422, "job_id"),
        ("POST", "/v1/search", {"vector": [0.0], "signature": "s", "label": "\u0000"}, 422,
         "label"),
        ("POST", "/v1/search", {"vector": [0.0], "signature": "s", "model": "x\u0000"}, 422,
         "model"),
        ("POST", "/v1/search", {"vector": [0.0], "signature": "\u0000"}, 422, "signature"),
        ("POST", "/v1/sweeps", {"base": _spec("b\u0000"), "parameters": [
            {"path": "duration", "values": [1.0]}]}, 422, "base.label"),
        ("POST", "/v1/sweeps", {"base": _spec("b"), "parameters": [
            {"path": "duration", "values": [1.0], "names": ["\u0000"]}]}, 422,
         "parameters[0].names[0]"),
        ("POST", "/v1/sweeps", {"base": _spec("b"), "label": "\u0000", "parameters": [
            {"path": "duration", "values": [1.0]}]}, 422, "label"),
    ],
)
def test_nul_is_rejected_at_the_edge(
    stack: Stack, method: str, url: str, body: Any, status: int, field: str | None
) -> None:
    response = stack.client.request(method, url, json=body)
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == PROBLEM
    if field is not None:
        assert field in _fields(response), response.json()


@pytest.mark.parametrize(
    "cursor",
    [
        _cursor(["2020-01-01", "x"]),  # naive datetime
        _cursor(["0001-01-01T00:00:00+14:00", "x"]),  # underflows in UTC
        _cursor(["9999-12-31T23:59:59-14:00", "x"]),  # overflows in UTC
        _cursor(["2020-01-01T00:00:00+00:00"]),
        _cursor({"a": 1}),
        _cursor(["2020-01-01T00:00:00+00:00", ["x"]]),
        base64.urlsafe_b64encode(b"[" * 2000 + b"]" * 2000).decode(),
        "not base64 at all!",
        "%00",
    ],
)
def test_invalid_cursor_is_400(stack: Stack, cursor: str) -> None:
    response = stack.client.get("/v1/jobs", params={"cursor": cursor})
    assert response.status_code == 400, response.text
    assert response.headers["content-type"] == PROBLEM
    assert response.json()["detail"].startswith("invalid cursor")
