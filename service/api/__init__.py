"""The HTTP API: :func:`create_app` builds the FastAPI application.

Routers per resource live in :mod:`service.api.routes`; errors are mapped to problem+json in
:mod:`service.api.errors`. The static dashboard (``web/``) is served at ``/`` when present.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from anyio import to_thread
from fastapi import Depends, FastAPI
from fastapi.responses import RedirectResponse

import solver
from service.api.edge import EdgeMiddleware, ProblemCORSMiddleware, guard_body, guard_query
from service.api.errors import install_error_handlers
from service.api.routes import (
    catalog,
    fits,
    health,
    jobs,
    metrics,
    movements,
    similarity,
    sweeps,
)
from service.api.security import BodyLimitMiddleware, access
from service.api.validation import Validator
from service.api.web import mount_web
from service.core.config import Settings, get_settings
from service.core.db import POOL_SIZE
from service.worker.outbox import Publisher
from service.worker.tasks import create_celery

__all__ = ["create_app"]


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    # Route handlers run in anyio's thread pool: no more of them at once than pooled connections.
    to_thread.current_default_thread_limiter().total_tokens = POOL_SIZE
    yield
    app.state.validator.close()
    await to_thread.run_sync(app.state.publisher.close)


def create_app(settings: Settings | None = None) -> FastAPI:
    """The API application for ``settings`` (default: from the environment)."""
    settings = settings or get_settings()
    settings.import_extensions()
    app = FastAPI(
        lifespan=_lifespan,
        title="armopt",
        version=solver.__version__,
        summary="Optimal human arm movements (Biess, Nagurka & Flash 2006) as a service.",
        docs_url="/docs",
        # Token checks on every route (writes when ARMOPT_API_TOKENS is set; reads if asked),
        # then the checks of any JSON body (NUL, non-finite numbers, strict types) and of
        # numeric query parameters (strict numbers).
        dependencies=[Depends(access), Depends(guard_body), Depends(guard_query)],
    )
    app.state.settings = settings
    app.state.celery = create_celery(settings, publisher=True)
    app.state.publisher = Publisher(app.state.celery, settings)
    app.state.validator = Validator(settings)
    install_error_handlers(app)
    app.include_router(health.router)
    app.include_router(metrics.router)
    app.include_router(jobs.router, prefix="/v1")
    app.include_router(similarity.router, prefix="/v1")
    app.include_router(sweeps.router, prefix="/v1")
    app.include_router(fits.router, prefix="/v1")
    app.include_router(catalog.router, prefix="/v1")
    app.include_router(movements.router, prefix="/v1")
    if settings.web_dir is None or not settings.web_dir.is_dir():
        app.add_api_route("/", lambda: RedirectResponse("/docs"), include_in_schema=False)
    mount_web(app)
    if settings.cors_origin_list:
        app.add_middleware(
            ProblemCORSMiddleware,
            allow_origins=settings.cors_origin_list,
            allow_methods=["GET", "POST"],
            allow_headers=["Authorization", "Content-Type", "Idempotency-Key"],
            expose_headers=["Location", "Link", "Retry-After"],
        )
    app.add_middleware(
        BodyLimitMiddleware,
        limit=settings.max_body_bytes,
        paths={"/v1/movements:upload": ("max_upload_bytes", settings.max_upload_bytes)},
    )
    app.add_middleware(EdgeMiddleware)  # outermost: its headers and its 500 cover the rest
    return app
