"""The dashboard sends the API token it was given (servers with ARMOPT_API_TOKENS set)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from service.api import create_app
from service.core.config import ROOT
from service.core.db import migrate
from tests.service.conftest import Backend, make_settings
from tests.web.conftest import WEB_FAST_SPEC, serve

TOKEN = "lab-secret-token"


@pytest.fixture(scope="module")
def protected_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """An API whose writes need ``TOKEN`` (no worker: jobs stay queued)."""
    tmp = tmp_path_factory.mktemp("web-token")
    backend = Backend.embedded(tmp)
    settings = make_settings(backend, tmp, web_dir=str(ROOT / "web"), api_tokens=TOKEN)
    migrate(settings.database_url)
    try:
        with serve(create_app(settings)) as url:
            yield url
    finally:
        backend.close()


def test_writes_carry_the_token_set_in_the_page(browser: Any, protected_url: str) -> None:
    context = browser.new_context(base_url=protected_url)
    page = context.new_page()
    try:
        page.goto("/")
        submit = "spec => armopt.api('/v1/jobs', {method: 'POST', body: JSON.stringify(spec)}).then(j => j.state, e => e.status)"
        assert page.evaluate(submit, WEB_FAST_SPEC) == 401
        page.once("dialog", lambda dialog: dialog.accept(TOKEN))
        page.click("#token-button")
        assert "active" in (page.get_attribute("#token-button", "class") or "")
        assert page.evaluate(submit, WEB_FAST_SPEC) == "queued"
    finally:
        context.close()
