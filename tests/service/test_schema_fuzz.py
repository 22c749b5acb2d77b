"""Schemathesis against the OpenAPI schema: every operation (whoever added it), a bounded
number of generated requests each (NUL characters included), no 5xx and every response as
the schema says; then each generated request again with hostile values in place of its
parameters and body fields (NUL, huge and non-finite numbers, huge strings, deep nesting),
sent as raw JSON so that ``NaN`` and ``Infinity`` reach the server: never a 5xx."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import quote

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import not_a_server_error, response_schema_conformance

from service.api import create_app
from service.core.db import migrate
from tests.service.conftest import Stack, make_backend, make_settings

#: Examples per operation; the whole run stays around a minute per backend.
MAX_EXAMPLES = 12
#: Body fields and parameters of one example that get the hostile values.
MUTATED_LEAVES = 3

#: Raw JSON texts sent in place of a value: NUL, non-finite and huge numbers, a huge
#: integer, a long string, deep nesting.
HOSTILE_JSON = (
    '"a\\u0000b"',
    "NaN",
    "-Infinity",
    "1e400",
    "1e308",
    "-1e308",
    "1e-320",
    "9" * 400,
    '"' + "x" * 5000 + '"',
    "[" * 500 + "]" * 500,
)
#: Strings sent in place of a path or query parameter.
HOSTILE_TEXT = ("\x00", "NaN", "1e308", "-1e400", "9" * 400, "x" * 5000, "%00")


@pytest.fixture(scope="module")
def api(stack: Stack, tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Any, Any]]:
    """The schema and app on their own database, with a queue that no worker consumes."""
    tmp: Path = tmp_path_factory.mktemp("fuzz")
    backend = make_backend(stack.name, tmp)
    try:
        app_settings = make_settings(backend, tmp)
        migrate(app_settings.database_url)
        app = create_app(app_settings)
        yield schemathesis.openapi.from_asgi("/openapi.json", app), app
    finally:
        backend.close()


def _leaves(node: Any, loc: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, (*loc, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _leaves(value, (*loc, i))
    else:
        yield loc


_MARK = "__hostile__"


def _with_mark(body: Any, loc: tuple[Any, ...]) -> Any:
    if not loc:
        return _MARK
    copy = json.loads(json.dumps(body))
    node = copy
    for part in loc[:-1]:
        node = node[part]
    node[loc[-1]] = _MARK
    return copy


def _hostile_requests(case: schemathesis.Case) -> Iterator[dict[str, Any]]:
    """Requests derived from ``case`` with one value made hostile each."""
    base = {
        "method": case.method,
        "url": case.formatted_path,
        "params": case.query or {},
        "headers": {
            k: v
            for k, v in (case.headers or {}).items()
            if k.lower() not in ("content-type", "content-length")
        },
    }
    for name in list(case.query or {})[:MUTATED_LEAVES]:
        for text in HOSTILE_TEXT:
            yield {**base, "params": {**base["params"], name: text}}
    for name in list(case.path_parameters or {})[:MUTATED_LEAVES]:
        for text in HOSTILE_TEXT[:3]:
            values = {k: quote(str(v), safe="") for k, v in case.path_parameters.items()}
            values[name] = quote(text, safe="")
            yield {**base, "url": case.operation.path.format(**values)}
    body = case.body
    if case.media_type != "application/json" or not isinstance(body, dict | list):
        return
    for loc in list(_leaves(body))[:MUTATED_LEAVES]:
        template = json.dumps(_with_mark(body, loc))
        for text in HOSTILE_JSON:
            yield {
                **base,
                "content": template.replace(json.dumps(_MARK), text),
                "headers": {**base["headers"], "Content-Type": "application/json"},
            }


@pytest.mark.slow
def test_api_survives_fuzzing(api: tuple[Any, Any]) -> None:
    api_schema, app = api
    client = TestClient(app, raise_server_exceptions=False)
    operations = [result.ok() for result in api_schema.get_all_operations()]
    assert len(operations) >= 6
    statuses: list[int] = []
    for operation in operations:

        @given(case=operation.as_strategy())
        @settings(
            max_examples=MAX_EXAMPLES,
            deadline=None,
            suppress_health_check=list(HealthCheck),
            derandomize=True,
            database=None,
        )
        def check(case: schemathesis.Case) -> None:
            case.call_and_validate(checks=[not_a_server_error, response_schema_conformance])
            for request in _hostile_requests(case):
                response = client.request(**request)
                assert response.status_code < 500, (request, response.text)
                statuses.append(response.status_code)

        check()
    assert len(statuses) > 500, "the hostile values were sent"
    assert {400, 404, 422} <= set(statuses)
