"""``/docs`` (Swagger UI) and ``/redoc`` from local assets: no CDN, so they render offline.

FastAPI's own pages load Swagger UI and ReDoc from a CDN and are blank without a network.
:func:`mount_docs` replaces them with the same pages (FastAPI's ``get_swagger_ui_html`` and
``get_redoc_html``) pointing at the files the ``fastapi-offline`` package ships, served
under ``/static/docs/``.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse
from starlette.requests import Request
from starlette.routing import Route

__all__ = ["mount_docs", "docs_assets_dir", "DOCS_ASSETS"]

#: The files served under ``/static/docs/`` and their media types.
DOCS_ASSETS = {
    "swagger-ui-bundle.js": "application/javascript",
    "swagger-ui.css": "text/css",
    "redoc.standalone.js": "application/javascript",
    "favicon.png": "image/png",
}


@lru_cache(maxsize=1)
def docs_assets_dir() -> Path:
    """The ``static/`` folder of the installed ``fastapi_offline`` package."""
    import fastapi_offline

    return Path(fastapi_offline.__file__).parent / "static"


def _asset(request: Request) -> FileResponse:
    name = request.path_params["name"]
    if name not in DOCS_ASSETS:
        return HTMLResponse("not found", status_code=404)  # type: ignore[return-value]
    return FileResponse(
        docs_assets_dir() / name,
        media_type=DOCS_ASSETS[name],
        headers={"Cache-Control": "public, max-age=86400"},
    )


def mount_docs(app: FastAPI) -> None:
    """Serve ``/docs`` and ``/redoc`` of ``app`` with the local assets (replacing FastAPI's)."""
    openapi_url = app.openapi_url or "/openapi.json"
    title = app.title

    def swagger(_: Request) -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=openapi_url,
            title=f"{title} - API",
            swagger_js_url="/static/docs/swagger-ui-bundle.js",
            swagger_css_url="/static/docs/swagger-ui.css",
            swagger_favicon_url="/static/docs/favicon.png",
        )

    def redoc(_: Request) -> HTMLResponse:
        page = get_redoc_html(
            openapi_url=openapi_url,
            title=f"{title} - ReDoc",
            redoc_js_url="/static/docs/redoc.standalone.js",
            redoc_favicon_url="/static/docs/favicon.png",
            with_google_fonts=False,
        )
        # ReDoc's sidebar loads its maker's logo from a CDN (and hides it when that fails):
        # images from this server only, so the page never reaches out.
        page.headers["Content-Security-Policy"] = "img-src 'self' data: blob:"
        return page

    routes = app.router.routes
    routes[:] = [r for r in routes if not (isinstance(r, Route) and r.path in ("/docs", "/redoc"))]
    # In front: a mount at "/" (the dashboard) would match these paths too.
    for route in reversed(
        [
            Route("/docs", swagger, include_in_schema=False),
            Route("/redoc", redoc, include_in_schema=False),
            Route("/static/docs/{name}", _asset, include_in_schema=False),
        ]
    ):
        routes.insert(0, route)
