"""Protections at the edge of the API that every route gets without asking.

- :class:`EdgeMiddleware` (pure ASGI, wraps every request): a NUL character (``%00``) in the
  path is a 404 and in a query parameter a 422 naming the parameter, before any route or
  database sees it; the security headers of :data:`SECURITY_HEADERS` on every response; the
  interactive docs (``/docs``, ``/redoc``, ``/openapi.json``) behind the same token check as
  any read; and an exception that no handler mapped becomes a 500 problem+json *without*
  being re-raised, so the server keeps the client's keep-alive connection open.
- :func:`guard_body`, a dependency of the application: the JSON body of any route with a
  pydantic body is checked before the route runs — no NUL in a string or key, no NaN or
  infinite number (``NaN``, ``Infinity``, ``1e400``) — and validated in pydantic's *strict*
  mode (no ``"1.0"`` for a number, ``true`` for a number or ``"yes"`` for a boolean; a JSON
  integer is still a valid float). Each bad value is a 422 naming its field.
- :func:`guard_query`, a dependency of the application: a numeric query parameter must be
  written as a JSON number (an integer for an ``int``): no ``5.0``, `` 5``, ``+5``, ``5_0``,
  ``NaN`` or ``inf`` (pydantic's lax mode takes some of those).
- :class:`ProblemCORSMiddleware`: a refused CORS preflight is a 400 problem+json.
"""

from __future__ import annotations

import logging
import math
import re
import types
from collections.abc import Iterator
from typing import Any, Union, get_args, get_origin
from urllib.parse import parse_qsl

from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.routing import APIRoute
from pydantic import TypeAdapter, ValidationError
from starlette.responses import JSONResponse, Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api.errors import MEDIA_TYPE, Problem, problem_body, problem_response
from service.api.security import access

__all__ = [
    "SECURITY_HEADERS",
    "DOC_PATHS",
    "EdgeMiddleware",
    "ProblemCORSMiddleware",
    "guard_body",
    "guard_query",
    "body_errors",
]

log = logging.getLogger(__name__)

#: Headers added to every response (unless the route set them itself).
SECURITY_HEADERS: dict[str, str] = {
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Content-Security-Policy": "frame-ancestors 'none'",
    "Referrer-Policy": "no-referrer",
}

#: The generated documentation: readable only with a read token under ARMOPT_PROTECT_READS.
DOC_PATHS = frozenset({"/docs", "/docs/oauth2-redirect", "/redoc", "/openapi.json"})

NUL = "\x00"
NUL_MESSAGE = "must not contain the NUL character (\\u0000)"


def _nul_query_parameters(scope: Scope) -> list[str]:
    query = scope.get("query_string", b"").decode("latin-1")
    if "%00" not in query and NUL not in query:
        return []
    pairs = parse_qsl(query, keep_blank_values=True, encoding="utf-8", errors="replace")
    return sorted({name.replace(NUL, "\\u0000") for name, value in pairs if NUL in name + value})


class EdgeMiddleware:
    """ASGI middleware: NUL in path or query, security headers, docs access, last-resort 500."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def send_with_headers(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
                present = {name.lower() for name, _ in message.get("headers", [])}
                extra = [
                    (name.lower().encode(), value.encode())
                    for name, value in SECURITY_HEADERS.items()
                    if name.lower().encode() not in present
                ]
                message = {**message, "headers": [*message.get("headers", []), *extra]}
            await send(message)

        refusal = await self._refusal(scope)
        if refusal is not None:
            await refusal(scope, receive, send_with_headers)
            return
        try:
            await self.app(scope, receive, send_with_headers)
        except Exception:  # noqa: BLE001 - the last resort: answer, and keep the connection
            log.exception("unhandled error on %s %s", scope.get("method"), scope.get("path"))
            if not started:
                response = problem_response(
                    500,
                    "Internal server error",
                    "an unexpected error occurred",
                    "internal",
                    Request(scope),
                )
                await response(scope, receive, send_with_headers)

    async def _refusal(self, scope: Scope) -> Response | None:
        """The answer to a request refused at the edge, or ``None`` to let it through."""
        request = Request(scope)
        if NUL in scope.get("path", ""):
            return problem_response(
                404,
                "Not found",
                "no resource at a path with a NUL character",
                "not-found",
                request,
            )
        names = _nul_query_parameters(scope)
        if names:
            errors = [
                {"field": name, "message": NUL_MESSAGE, "type": "string_nul"} for name in names
            ]
            return problem_response(
                422,
                "Invalid request",
                f"invalid fields: {', '.join(names)}",
                "validation",
                request,
                errors=errors,
            )
        if scope.get("path") in DOC_PATHS:
            try:
                await access(request)
            except Problem as exc:
                response = problem_response(
                    exc.status, exc.title, exc.detail, exc.kind, request, **exc.extra
                )
                response.headers.update(exc.headers)
                return response
        return None


class ProblemCORSMiddleware(CORSMiddleware):
    """Starlette's CORS middleware, with a refused preflight as problem+json."""

    def preflight_response(self, request_headers: Any) -> Response:
        response = super().preflight_response(request_headers)
        if response.status_code < 400:
            return response
        detail = bytes(response.body).decode(errors="replace")
        headers = {
            name: value
            for name, value in response.headers.items()
            if name.lower() not in ("content-type", "content-length")
        }
        body = problem_body(
            response.status_code, "CORS request refused", detail, "cors-refused", ""
        )
        return JSONResponse(
            body, status_code=response.status_code, headers=headers, media_type=MEDIA_TYPE
        )


def body_errors(value: Any) -> list[dict[str, Any]]:
    """Errors of values no field may hold: NUL in a string or key, NaN or infinite numbers.

    Each error is in pydantic's shape (``loc`` from the root of ``value``, ``msg``, ``type``).
    The walk is iterative, so deep nesting cannot exhaust the stack.
    """
    errors: list[dict[str, Any]] = []
    stack: list[tuple[tuple[Any, ...], Any]] = [((), value)]
    while stack:
        loc, node = stack.pop()
        if isinstance(node, str):
            if NUL in node:
                errors.append({"loc": loc, "msg": NUL_MESSAGE, "type": "string_nul"})
        elif isinstance(node, float):
            if not math.isfinite(node):
                errors.append(
                    {
                        "loc": loc,
                        "msg": "must be a finite number (not NaN or infinite)",
                        "type": "finite_number",
                    }
                )
        elif isinstance(node, dict):
            for key, item in node.items():
                if NUL in str(key):
                    errors.append({"loc": loc, "msg": "keys " + NUL_MESSAGE, "type": "string_nul"})
                    continue
                stack.append(((*loc, key), item))
        elif isinstance(node, list):
            stack.extend(((*loc, i), item) for i, item in enumerate(node))
    return sorted(errors, key=lambda e: [str(p) for p in e["loc"]])


_adapters: dict[int, tuple[APIRoute, TypeAdapter[Any]]] = {}


def _adapter(route: APIRoute, field: Any) -> TypeAdapter[Any]:
    """The (cached) validator of the route's body type (routes are not hashable)."""
    cached = _adapters.get(id(route))
    if cached is None or cached[0] is not route:
        cached = _adapters[id(route)] = (route, TypeAdapter(field.field_info.annotation))
    return cached[1]


async def guard_body(request: Request) -> None:
    """Dependency: the JSON body holds no NUL and no non-finite number, and is valid in
    pydantic's strict mode for the route's body type; otherwise 422 naming each field."""
    route = request.scope.get("route")
    if not isinstance(route, APIRoute) or route.body_field is None:
        return
    if "json" not in request.headers.get("content-type", "application/json"):
        return
    if not await request.body():
        return
    try:
        body = await request.json()
    except (ValueError, RecursionError):
        return  # FastAPI answers the parse error itself
    errors = body_errors(body)
    if not errors:
        try:
            _adapter(route, route.body_field).validate_json(await request.body(), strict=True)
            return
        except ValidationError as exc:
            errors = [
                {"loc": tuple(e["loc"]), "msg": e["msg"], "type": e["type"]}
                for e in exc.errors(include_url=False, include_input=False)
            ]
    raise RequestValidationError([{**e, "loc": ("body", *e["loc"])} for e in errors], body=body)


_INTEGER = re.compile(r"-?[0-9]+")
_NUMBER = re.compile(r"-?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?")


def _numeric(annotation: Any) -> type | None:
    """``int`` or ``float`` if the parameter's type is one of them (or optional), else None."""
    if get_origin(annotation) in (Union, types.UnionType):
        kinds = {_numeric(arg) for arg in get_args(annotation) if arg is not type(None)}
        return kinds.pop() if len(kinds) == 1 else None
    if annotation is bool:
        return None
    return annotation if annotation in (int, float) else None


def _query_fields(dependant: Any) -> Iterator[Any]:
    yield from dependant.query_params
    for sub in dependant.dependencies:
        yield from _query_fields(sub)


async def guard_query(request: Request) -> None:
    """Dependency: numeric query parameters are strict JSON numbers; otherwise 422."""
    route = request.scope.get("route")
    if not isinstance(route, APIRoute) or not request.query_params:
        return
    errors = []
    for field in _query_fields(route.dependant):
        kind = _numeric(field.field_info.annotation)
        if kind is None:
            continue
        pattern, what = (_INTEGER, "an integer") if kind is int else (_NUMBER, "a number")
        for value in request.query_params.getlist(field.alias):
            if not pattern.fullmatch(value):
                errors.append(
                    {
                        "loc": ("query", field.alias),
                        "msg": f"must be {what}",
                        "type": f"{kind.__name__}_type",
                    }
                )
    if errors:
        raise RequestValidationError(errors)
