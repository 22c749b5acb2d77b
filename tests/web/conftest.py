"""Fixtures of the browser tests: a live API (uvicorn in a thread) with a real worker, and
Debian's Chromium driven by Playwright.

The backend is the embedded one of :mod:`tests.service.conftest` (SQLite and the kombu
SQLAlchemy broker in a temporary directory; a ``python -m service worker`` subprocess).
A missing Chromium or Playwright is an error, never a skip: install them with

    .venv/bin/pip install -e '.[dev]' && apt-get install -y chromium
"""

from __future__ import annotations

import contextlib
import os
import socket
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import httpx
import pytest
import uvicorn

from service.api import create_app
from service.core.config import ROOT
from service.core.db import migrate
from tests.service.conftest import (
    FAST_SPEC,
    Backend,
    Worker,
    make_settings,
    settings_env,
    warm_cache,
)

CHROMIUM = os.environ.get("ARMOPT_TEST_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
#: Where the browser tests save their screenshots: ``docs/`` when ARMOPT_SCREENSHOTS=1
#: (to refresh the README's pictures), else a scratch folder, so a test run leaves the tree clean.
DOCS = (
    ROOT / "docs"
    if os.environ.get("ARMOPT_SCREENSHOTS") == "1"
    else Path(tempfile.mkdtemp(prefix="armopt-shots-"))
)

#: The fast spec of the browser tests: msd m = 1 with a low order and few intervals.
WEB_FAST_SPEC: dict[str, Any] = {**FAST_SPEC, "label": "web test msd m=1"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class LiveServer:
    url: str
    client: httpx.Client
    worker: Worker

    def submit(self, spec: dict[str, Any]) -> dict[str, Any]:
        response = self.client.post("/v1/jobs", json=spec)
        assert response.status_code == 202, response.text
        return response.json()

    def wait(self, job_id: str, timeout: float = 120.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        while True:
            job = self.client.get(f"/v1/jobs/{job_id}").json()
            if job["state"] in ("succeeded", "failed", "cancelled"):
                return job
            if time.monotonic() > deadline:
                raise AssertionError(f"job stuck: {job}\n{self.worker.log.read_text()[-3000:]}")
            time.sleep(0.2)


@pytest.fixture(scope="session")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """The API with the dashboard on a free port, a migrated SQLite DB and one worker."""
    from service.api.web import mount_web

    tmp = tmp_path_factory.mktemp("web")
    backend = Backend.embedded(tmp)
    settings = make_settings(backend, tmp, web_dir=str(ROOT / "web"))
    migrate(settings.database_url)
    app = create_app(settings)
    mount_web(app)  # a no-op if the app factory already calls it
    with serve(app) as url:
        warm_cache(settings)
        worker = Worker.start(settings_env(settings), tmp / "worker.log")
        try:
            with httpx.Client(base_url=url, timeout=30) as client:
                yield LiveServer(url, client, worker)
        finally:
            worker.kill()
            backend.close()


@contextlib.contextmanager
def serve(app: Any) -> Iterator[str]:
    """Run ``app`` with uvicorn in a thread on a free loopback port; yields its URL."""
    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=10)


@pytest.fixture(scope="session")
def browser() -> Iterator[Any]:
    """Headless Debian Chromium; fails (does not skip) when it is not installed."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:  # pragma: no cover - environment error
        pytest.fail(
            f"playwright is not installed ({exc}); run: .venv/bin/pip install -e '.[dev]'",
            pytrace=False,
        )
    if not Path(CHROMIUM).is_file():
        pytest.fail(
            f"Chromium not found at {CHROMIUM}; run: apt-get update && apt-get install -y chromium",
            pytrace=False,
        )
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture()
def page(browser: Any, live_server: LiveServer) -> Iterator[Any]:
    """A fresh page on the dashboard; JavaScript errors fail the test."""
    context = browser.new_context(
        viewport={"width": 1400, "height": 1000}, base_url=live_server.url
    )
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.set_default_timeout(30_000)
    try:
        yield page
    finally:
        context.close()
    assert not errors, f"JavaScript errors on the page: {errors}"


@pytest.fixture()
def offline(page: Any, live_server: LiveServer) -> list[str]:
    """Abort every request that leaves the live server; the list of those requests."""
    outside: list[str] = []
    host = urlparse(live_server.url).netloc

    def handle(route: Any) -> None:
        if urlparse(route.request.url).netloc == host:
            route.continue_()
        else:
            outside.append(route.request.url)
            route.abort()

    page.route("**/*", handle)
    return outside


#: What a picture for the README must not show: the page's error banner, a failed search,
#: a job warning, the submit view's error box (unless the picture is of field errors).
ERROR_SELECTORS = ("#banner", "#similar-result .error", "#job-warning", "#compare-message .error")


def screenshot(page: Any, name: str, *, field_errors: bool = False) -> Path:
    """Save a full-page screenshot to :data:`DOCS` after checking that it shows no error banner
    (``docs/dashboard-compare.png`` once showed "POST /v1/search answered 405")."""
    selectors = ERROR_SELECTORS if field_errors else (*ERROR_SELECTORS, "#submit-errors")
    for selector in selectors:
        visible = page.eval_on_selector_all(
            selector,
            "els => els.filter(e => e.offsetParent !== null && e.textContent.trim())"
            ".map(e => e.textContent)",
        )
        assert not visible, f"{name} would show an error ({selector}): {visible}"
    DOCS.mkdir(exist_ok=True)
    path = DOCS / name
    page.screenshot(path=str(path), full_page=True)
    return path
