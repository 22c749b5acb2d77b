"""Liveness and readiness probes."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import text

from service.api.deps import CeleryDep, SettingsDep
from service.api.errors import Unavailable
from service.api.schemas.health import Health, Readiness
from service.api.security import OPEN
from service.core.db import get_engine

__all__ = ["router"]

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="Liveness", openapi_extra=OPEN)
async def healthz() -> Health:
    """The process is up (on the event loop: never queued behind busy route handlers)."""
    return Health(status="ok")


@router.get(
    "/readyz",
    response_model=Readiness,
    summary="Readiness",
    openapi_extra=OPEN,
    responses={503: {"description": "The database or the broker is unreachable."}},
)
def readyz(settings: SettingsDep, celery: CeleryDep) -> Readiness:
    """The database and the broker answer."""
    checks: dict[str, str] = {}
    try:
        with get_engine(settings.database_url).connect() as connection:
            connection.execute(text("SELECT 1"))
        checks["database"] = "ok"
    except Exception as exc:  # noqa: BLE001 - any failure means "not ready"
        checks["database"] = f"error: {exc.__class__.__name__}"
    try:
        with celery.connection_for_write() as connection:
            connection.ensure_connection(max_retries=1, timeout=3)
        checks["broker"] = "ok"
    except Exception as exc:  # noqa: BLE001
        checks["broker"] = f"error: {exc.__class__.__name__}"
    if any(value != "ok" for value in checks.values()):
        raise Unavailable("a dependency is unreachable", checks=checks)
    return Readiness(status="ready", checks=checks)
