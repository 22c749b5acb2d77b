"""Access control and request limits of the API.

- :func:`access`, a dependency of every route: when ``ARMOPT_API_TOKENS`` is set, writes
  (any method but GET/HEAD/OPTIONS: submit, cancel, sweeps) need one of those bearer tokens;
  reads need a token of ``ARMOPT_API_TOKENS`` or ``ARMOPT_READ_TOKENS`` only when
  ``ARMOPT_PROTECT_READS`` is true. No token: 401 (``WWW-Authenticate: Bearer``); a token
  that is not allowed to do this: 403. A POST that only reads (a search) is declared with
  ``openapi_extra=READ_ONLY``. The probes (``/healthz``, ``/readyz``) are always open.
- :class:`BodyLimitMiddleware`: request bodies beyond ``ARMOPT_MAX_BODY_BYTES`` are refused
  with 413 problem+json, whether announced by ``Content-Length`` or streamed.
"""

from __future__ import annotations

import hmac
import json
from typing import Any, cast

from fastapi import Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.exceptions import HTTPException as StarletteHTTPException

from service.api.errors import MEDIA_TYPE, TYPE_BASE, Problem
from service.core.config import Settings

__all__ = ["READ_ONLY", "OPEN", "access", "BodyLimitMiddleware", "Unauthorized", "Forbidden"]

#: ``openapi_extra`` of a POST route that only reads (e.g. a search): it needs a read token.
READ_ONLY: dict[str, Any] = {"x-armopt-access": "read"}
#: ``openapi_extra`` of a route that needs no token at all (the probes).
OPEN: dict[str, Any] = {"x-armopt-access": "open"}

READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})

bearer = HTTPBearer(
    auto_error=False,
    description="A token of ARMOPT_API_TOKENS (read and write) or ARMOPT_READ_TOKENS (read).",
)


class Unauthorized(Problem):
    """No (or an unknown) bearer token where one is needed."""

    status = 401
    title = "Unauthorized"
    kind = "unauthorized"
    headers = {"WWW-Authenticate": 'Bearer realm="armopt"'}


class Forbidden(Problem):
    """A valid token that may not do this (a read token on a write)."""

    status = 403
    title = "Forbidden"
    kind = "forbidden"


def _known(token: str, allowed: frozenset[str]) -> bool:
    # Compare against every token, in constant time each.
    found = False
    for candidate in allowed:
        found |= hmac.compare_digest(token.encode(), candidate.encode())
    return found


def _mode(request: Request) -> str:
    route = request.scope.get("route")
    extra = getattr(route, "openapi_extra", None) or {}
    declared = extra.get("x-armopt-access")
    if declared in ("read", "open"):
        return str(declared)
    return "read" if request.method in READ_METHODS else "write"


async def access(request: Request) -> None:
    """Dependency: check the bearer token of the request against the settings."""
    settings: Settings = request.app.state.settings
    writers = settings.write_token_set
    if not writers:
        return
    mode = _mode(request)
    if mode == "open" or (mode == "read" and not settings.protect_reads):
        return
    credentials: HTTPAuthorizationCredentials | None = await bearer(request)
    if credentials is None:
        raise Unauthorized(f"this {mode} needs a bearer token (Authorization: Bearer ...)")
    token = credentials.credentials
    if mode == "write":
        if _known(token, writers):
            return
        if _known(token, settings.read_token_set):
            raise Forbidden("this token may read but not write")
        raise Unauthorized("unknown token")
    if not _known(token, settings.read_token_set):
        raise Unauthorized("unknown token")


class _TooLarge(StarletteHTTPException):
    """A streamed body passed the limit (FastAPI re-raises HTTP exceptions of body reads)."""


class BodyLimitMiddleware:
    """ASGI middleware: refuse request bodies larger than ``limit`` bytes with 413.

    ``paths`` gives routes a limit of their own, with the setting that holds it (the
    recordings of ``/v1/movements:upload``: ``max_upload_bytes``); the 413 names the setting.
    """

    def __init__(
        self, app: Any, limit: int, paths: dict[str, tuple[str, int]] | None = None
    ) -> None:
        self.app = app
        self.limit = limit
        self.paths = dict(paths or {})

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        setting, limit = self.paths.get(scope.get("path", ""), ("max_body_bytes", self.limit))
        headers = dict(scope.get("headers") or [])
        length = headers.get(b"content-length")
        if length is not None:
            try:
                announced = int(length)
            except ValueError:
                announced = -1
            if announced > limit:
                await self._refuse(scope, send, setting, limit)
                return
        received = 0
        started = False

        async def limited_receive() -> dict[str, Any]:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise _TooLarge(413, f"the request body exceeds the limit {setting}={limit}")
            return cast("dict[str, Any]", message)

        async def tracking_send(message: dict[str, Any]) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except _TooLarge:
            if not started:
                await self._refuse(scope, send, setting, limit)

    async def _refuse(self, scope: dict[str, Any], send: Any, setting: str, limit: int) -> None:
        body = json.dumps(
            {
                "type": TYPE_BASE + "body-too-large",
                "title": "Request body too large",
                "status": 413,
                "detail": f"the request body exceeds the limit {setting}={limit} "
                f"(ARMOPT_{setting.upper()})",
                "instance": scope.get("path", ""),
                "limit": {setting: limit},
            }
        ).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [
                    (b"content-type", MEDIA_TYPE.encode()),
                    (b"content-length", str(len(body)).encode()),
                    (b"connection", b"close"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})
