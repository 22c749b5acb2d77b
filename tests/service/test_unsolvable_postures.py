"""Specs the solver cannot solve are refused before queueing (422 naming the field)."""

from __future__ import annotations

import copy

import pytest

from tests.service.conftest import FAST_SPEC, Stack


def _with(**boundary) -> dict:
    spec = copy.deepcopy(FAST_SPEC)
    spec["label"] = "unsolvable"
    spec["boundary"] = boundary
    return spec


@pytest.mark.parametrize(
    "spec, field, reason",
    [
        (
            _with(type="discrete", start={"q": [0.5, 0.0]}, end={"q": [1.0, 1.0]}),
            "boundary.start.q",
            "singular",
        ),
        (
            _with(type="discrete", start={"q": [0.5, 1.0]}, end={"q": [1.0, 3.141592653589793]}),
            "boundary.end.q",
            "singular",
        ),
        (
            _with(type="rhythmic", start={"q": [0.0, 1.0]}, end={"q": [6.283185307179586, 1.0]}),
            "boundary.type",
            "m >= 2",
        ),
    ],
)
def test_unsolvable_spec_is_422_before_queueing(
    stack: Stack, spec: dict, field: str, reason: str
) -> None:
    response = stack.client.post("/v1/jobs", json=spec)
    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    assert detail.startswith(f"{field}: ") and reason in detail
