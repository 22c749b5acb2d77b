"""Errors as problem details (RFC 9457), mapped in this one place.

Handlers raise :class:`Problem` (or a subclass); request validation errors, HTTP errors of
the router (404, 405) and unexpected exceptions are converted here too, so every error
response is ``application/problem+json`` with ``type``, ``title``, ``status`` and ``detail``.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DataError, DBAPIError
from starlette.exceptions import HTTPException as StarletteHTTPException

from service.core.db import UNAVAILABLE, unreachable
from service.core.logs import first_line

__all__ = [
    "Problem",
    "NotFound",
    "Conflict",
    "Invalid",
    "Unavailable",
    "problem_body",
    "problem_response",
    "install_error_handlers",
]

log = logging.getLogger(__name__)

MEDIA_TYPE = "application/problem+json"
TYPE_BASE = "https://armopt.example/problems/"


class Problem(Exception):
    """An error response: HTTP ``status``, a short ``title`` and a specific ``detail``.

    ``kind`` names the problem type (its URI is ``TYPE_BASE + kind``); ``extra`` members
    are added to the problem object.
    """

    status = 400
    title = "Bad request"
    kind = "bad-request"
    headers: dict[str, str] = {}

    def __init__(self, detail: str, **extra: Any) -> None:
        super().__init__(detail)
        self.detail = detail
        self.extra = extra


class NotFound(Problem):
    """The resource does not exist."""

    status = 404
    title = "Not found"
    kind = "not-found"


class Conflict(Problem):
    """The request conflicts with the resource's current state."""

    status = 409
    title = "Conflict"
    kind = "conflict"


class Invalid(Problem):
    """The request is well-formed but cannot be processed (an unsolvable spec, ...)."""

    status = 422
    title = "Invalid request"
    kind = "invalid-request"


class Unavailable(Problem):
    """A dependency (database, broker) is unreachable."""

    status = 503
    title = "Service unavailable"
    kind = "unavailable"


def problem_body(
    status: int, title: str, detail: str, kind: str, instance: str, **extra: Any
) -> dict[str, Any]:
    """The problem object of one error."""
    return {
        "type": TYPE_BASE + kind,
        "title": title,
        "status": status,
        "detail": detail,
        "instance": instance,
        **extra,
    }


def problem_response(
    status: int, title: str, detail: str, kind: str, request: Request, **extra: Any
) -> JSONResponse:
    """The problem+json response of one error."""
    body = problem_body(status, title, detail, kind, request.url.path, **extra)
    return JSONResponse(body, status_code=status, media_type=MEDIA_TYPE)


def _child(node: Any, part: Any) -> Any:
    if isinstance(node, dict):
        return node.get(part)
    if isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
        return node[part]
    return None


def _field(loc: tuple[Any, ...], body: Any) -> str:
    """Dotted name of the field at ``loc``, e.g. ``("body", "cost", "msd", "m") -> "cost.m"``.

    Tagged unions put the tag (the value of the field ``type``) into the location; it is
    dropped by walking the submitted body alongside.
    """
    parts: list[str] = []
    node = body
    for part in loc[1:] if loc and loc[0] == "body" else loc:
        if isinstance(node, dict) and part not in node and node.get("type") == part:
            continue
        parts.append(f"[{part}]" if isinstance(part, int) else str(part))
        node = _child(node, part)
    return ".".join(parts).replace(".[", "[")


def _retry_after(request: Request) -> int:
    return int(getattr(request.app.state.settings, "retry_after", 5))


async def _on_problem(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, Problem)
    extra = dict(exc.extra)
    if exc.status == 503:
        extra.setdefault("retry_after", _retry_after(request))
    response = problem_response(exc.status, exc.title, exc.detail, exc.kind, request, **extra)
    response.headers.update(exc.headers)
    if exc.status == 503:
        response.headers["Retry-After"] = str(extra["retry_after"])
    return response


async def _on_database_error(request: Request, exc: Exception) -> JSONResponse:
    """A database error, classified: 503 with ``Retry-After`` only when the database is
    unreachable (or SQLite is locked); a value the driver refuses (``DataError``) is a 422;
    anything else (a bad statement, a broken limit) is a 500, logged."""
    if isinstance(exc, DataError):
        log.warning("data error on %s %s: %s", request.method, request.url.path, first_line(exc))
        return problem_response(
            422,
            "Invalid request",
            "a value of the request cannot be stored or compared",
            "invalid-value",
            request,
        )
    if isinstance(exc, DBAPIError) and not unreachable(exc):
        return await _on_unexpected(request, exc)
    log.warning(
        "database unavailable on %s %s: %s",
        request.method,
        request.url.path,
        first_line(exc),
    )
    retry = _retry_after(request)
    response = problem_response(
        503,
        "Service unavailable",
        "the database is unreachable; retry later",
        "database-unavailable",
        request,
        retry_after=retry,
    )
    response.headers["Retry-After"] = str(retry)
    return response


async def _on_validation(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = [
        {"field": _field(tuple(e["loc"]), exc.body), "message": e["msg"], "type": e["type"]}
        for e in exc.errors()
    ]
    fields = ", ".join(sorted({e["field"] or "(body)" for e in errors}))
    return problem_response(
        422, "Invalid request", f"invalid fields: {fields}", "validation", request, errors=errors
    )


async def _on_http(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    if exc.status_code == 405 and ":" in request.url.path.rsplit("/", 1)[-1]:
        # ``/v1/jobs/{id}:CANCEL`` or any other unknown action: no such resource.
        action = request.url.path.rsplit(":", 1)[-1]
        return problem_response(
            404, "Not found", f"no action {action!r} here", "not-found", request
        )
    title = {404: "Not found", 405: "Method not allowed", 413: "Request body too large"}.get(
        exc.status_code, "HTTP error"
    )
    response = problem_response(
        exc.status_code, title, str(exc.detail), title.lower().replace(" ", "-"), request
    )
    response.headers.update(exc.headers or {})
    return response


async def _on_unexpected(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unhandled error on %s %s", request.method, request.url.path)
    return problem_response(
        500, "Internal server error", "an unexpected error occurred", "internal", request
    )


def install_error_handlers(app: FastAPI) -> None:
    """Register the problem+json handlers of every error on ``app``."""
    app.add_exception_handler(Problem, _on_problem)
    app.add_exception_handler(RequestValidationError, _on_validation)
    app.add_exception_handler(StarletteHTTPException, _on_http)
    for error in (*UNAVAILABLE, DBAPIError):
        app.add_exception_handler(error, _on_database_error)
    app.add_exception_handler(Exception, _on_unexpected)
