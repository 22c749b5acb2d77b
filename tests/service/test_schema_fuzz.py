"""Schemathesis against the OpenAPI schema: every operation, a bounded number of generated
requests each, no 5xx and every response as the schema says."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import not_a_server_error, response_schema_conformance

from service.api import create_app
from service.db import migrate
from tests.service.conftest import Stack, make_backend, make_settings

#: Examples per operation; the whole run stays well under a minute.
MAX_EXAMPLES = 12


@pytest.fixture(scope="module")
def api_schema(stack: Stack, tmp_path_factory: pytest.TempPathFactory) -> Iterator[object]:
    """The schema of an app on its own database, with a queue that no worker consumes."""
    tmp: Path = tmp_path_factory.mktemp("fuzz")
    backend = make_backend(stack.name, tmp)
    try:
        app_settings = make_settings(backend, tmp)
        migrate(app_settings.database_url)
        yield schemathesis.openapi.from_asgi("/openapi.json", create_app(app_settings))
    finally:
        backend.close()


def test_api_conforms_to_its_schema(api_schema: schemathesis.BaseSchema) -> None:
    operations = [result.ok() for result in api_schema.get_all_operations()]
    assert len(operations) >= 6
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

        check()
