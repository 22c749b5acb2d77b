"""The dashboard's routes: static ``web/`` at ``/``, Plotly from its package, the examples.

:func:`mount_web` adds

- ``GET /static/plotly.min.js``: the ``plotly.min.js`` shipped inside the ``plotly`` Python
  package (no copy in the repository, no CDN: the dashboard works offline), gzip-compressed
  when the client accepts it, with an ETag of its version and a day of caching;
- ``/docs`` and ``/redoc`` from local assets (:mod:`service.api.offline_docs`);
- ``GET /v1/examples``: the names of ``examples/*.json``; ``GET /v1/examples/{name}``: one spec;
- ``web/`` as static files at ``/`` (unless :func:`service.api.create_app` mounted it already).

A mount at ``/`` matches every path, so the routes added here are moved in front of it.
"""

from __future__ import annotations

import gzip
import json
import re
from functools import lru_cache
from pathlib import Path

from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import Response
from fastapi.staticfiles import StaticFiles
from starlette.routing import BaseRoute, Mount

from service.api.errors import NotFound
from service.api.offline_docs import mount_docs
from service.api.schemas.health import ExampleList, ExampleRef, ExampleSpec
from service.core.config import WEB_DIR
from solver.support.resources import EXAMPLES_DIR

__all__ = ["mount_web", "plotly_js_path", "plotly_js_version", "EXAMPLES_DIR", "WEB_DIR"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


def plotly_js_path() -> Path:
    """The ``plotly.min.js`` bundled in the installed ``plotly`` package."""
    import plotly

    path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    if not path.is_file():  # pragma: no cover - a broken plotly install
        raise FileNotFoundError(f"plotly.min.js not found at {path}")
    return path


def _examples() -> list[Path]:
    return sorted(EXAMPLES_DIR.glob("*.json"))


router = APIRouter(tags=["web"])


@lru_cache(maxsize=1)
def _plotly_bundle() -> tuple[bytes, bytes]:
    """The bundle and its gzip compression (once per process: about 4.8 MB to 1.4 MB)."""
    raw = plotly_js_path().read_bytes()
    return raw, gzip.compress(raw, compresslevel=6, mtime=0)


def plotly_js_version() -> str:
    """The plotly.js version in the bundle's header comment (``/** plotly.js v4.1.1 ...``)."""
    match = re.search(rb"plotly\.js v(\d+\.\d+\.\d+)", _plotly_bundle()[0][:300])
    return match.group(1).decode() if match else "unknown"


@router.get("/static/plotly.min.js", include_in_schema=False)
def plotly_js(request: Request) -> Response:
    """Plotly, from the installed Python package; gzip when accepted, revalidated by ETag."""
    etag = f'"plotly.js-{plotly_js_version()}"'
    headers = {"Cache-Control": "public, max-age=86400", "ETag": etag, "Vary": "Accept-Encoding"}
    if request.headers.get("if-none-match") == etag:
        return Response(status_code=304, headers=headers)
    raw, compressed = _plotly_bundle()
    if "gzip" in request.headers.get("accept-encoding", ""):
        return Response(
            compressed,
            media_type="application/javascript",
            headers={**headers, "Content-Encoding": "gzip"},
        )
    return Response(raw, media_type="application/javascript", headers=headers)


@router.get("/v1/examples", response_model=ExampleList, summary="List the example specs")
def list_examples() -> ExampleList:
    """The problem specs of the paper's cases (``examples/*.json``), by name and label."""
    items = []
    for path in _examples():
        try:
            label = json.loads(path.read_text()).get("label", "")
        except (OSError, ValueError):
            continue
        items.append(ExampleRef(name=path.stem, label=label, href=f"/v1/examples/{path.stem}"))
    return ExampleList(items=items)


@router.get("/v1/examples/{name}", response_model=ExampleSpec, summary="Get one example spec")
def get_example(name: str) -> ExampleSpec:
    """The spec ``examples/{name}.json``."""
    if name.endswith(".json"):
        name = name[: -len(".json")]
    path = EXAMPLES_DIR / f"{name}.json"
    if not _NAME.match(name) or not path.is_file():
        raise NotFound(f"no example {name!r}")
    return ExampleSpec(json.loads(path.read_text()))


def mount_web(app: FastAPI, web_dir: Path | None = None) -> None:
    """Add the dashboard's routes to ``app`` (idempotent).

    Static files come from ``web_dir``, else ``app.state.settings.web_dir`` when the app has
    settings (``None`` there: no static files, as ``create_app`` does), else ``web/``. Call it
    after the other routers; it keeps any mount at ``/`` last.
    """
    if getattr(app.state, "web_mounted", False):
        return
    app.state.web_mounted = True
    app.include_router(router)
    mount_docs(app)
    routes = app.router.routes
    roots: list[BaseRoute] = [r for r in routes if isinstance(r, Mount) and r.path in ("", "/")]
    if not roots:
        settings = getattr(app.state, "settings", None)
        directory = web_dir or (settings.web_dir if settings is not None else WEB_DIR)
        if directory is not None and Path(directory).is_dir():
            app.mount("/", StaticFiles(directory=directory, html=True), name="web")
            roots = [routes[-1]]
    # Without web/, create_app routes "/" to /docs; that route matches "/" only, no reorder.
    for mount in roots:
        routes.remove(mount)
        routes.append(mount)
