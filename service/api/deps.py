"""Dependencies of the route handlers: the settings, the Celery app, the publisher and the
validation pool of the application.

All are ``async``: they only read ``app.state``, so they run on the event loop instead of
taking a slot of the thread pool.
"""

from __future__ import annotations

from typing import Annotated, cast

from celery import Celery
from fastapi import Depends, Request

from service.api.validation import Validator
from service.core.config import Settings
from service.worker.outbox import Publisher

__all__ = ["SettingsDep", "CeleryDep", "PublisherDep", "ValidatorDep"]


async def _settings(request: Request) -> Settings:
    return cast("Settings", request.app.state.settings)


async def _celery(request: Request) -> Celery:
    return request.app.state.celery


async def _publisher(request: Request) -> Publisher:
    return cast("Publisher", request.app.state.publisher)


async def _validator(request: Request) -> Validator:
    return cast("Validator", request.app.state.validator)


SettingsDep = Annotated[Settings, Depends(_settings)]
CeleryDep = Annotated[Celery, Depends(_celery)]
PublisherDep = Annotated[Publisher, Depends(_publisher)]
ValidatorDep = Annotated[Validator, Depends(_validator)]
