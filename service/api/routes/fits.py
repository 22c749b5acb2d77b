"""Fits of cost mixtures to measured movements: ``POST /v1/fits``, ``GET /v1/fits/{id}``,
``POST /v1/fits/{id}:cancel``, ``GET /v1/fits`` (see :mod:`service.domain.fits`)."""

from __future__ import annotations

import logging
from typing import Annotated

from fastapi import APIRouter, Query, Response
from fastapi.concurrency import run_in_threadpool

from service.api.deps import PublisherDep, SettingsDep, ValidatorDep
from service.api.errors import Invalid, NotFound
from service.api.schemas.fits import FitOut, FitPage, FitRequest
from service.core.config import Settings
from service.core.db import session_scope
from service.domain import fits

__all__ = ["router"]

log = logging.getLogger(__name__)

router = APIRouter(prefix="/fits", tags=["fits"])


def _load(settings: Settings, fit_id: str) -> FitOut:
    with session_scope(settings.database_url) as session:
        out = fits.report(session, fit_id)
    if out is None:
        raise NotFound(f"no fit {fit_id!r}")
    return FitOut.model_validate(out)


@router.post(
    "",
    status_code=202,
    response_model=FitOut,
    summary="Start a fit",
    responses={422: {"description": "Bad samples, terms, model or grid (the field is named)."}},
)
async def create_fit(
    body: FitRequest,
    response: Response,
    settings: SettingsDep,
    publisher: PublisherDep,
    validator: ValidatorDep,
) -> FitOut:
    """Which mixture of the candidate ``terms`` explains the measured movement (``samples``,
    or the stored movement ``movement_id``, whose model is the default): the ``residual``
    (single-level), ``bilevel`` (d_AB over the simplex, fanned out as jobs) or ``auto``
    (both) fit; ``GET`` the ``Location`` for its progress and result.

    Everything the fit task checks is checked here, in the validation pool and outside any
    transaction (:func:`service.domain.fits.validate`); the task is published off the
    request path, and by the reaper if the broker is away."""
    body = await run_in_threadpool(_with_samples, settings, body)
    await validator.run(lambda: _checked(body))
    message = await run_in_threadpool(_store, settings, body)
    publisher.publish_fits([message])
    response.headers["Location"] = f"/v1/fits/{message[0]}"
    return await run_in_threadpool(_load, settings, message[0])


def _with_samples(settings: Settings, body: FitRequest) -> FitRequest:
    with session_scope(settings.database_url) as session:
        try:
            return fits.from_movement(session, body)
        except fits.FitError as exc:
            raise Invalid(str(exc), field=exc.field) from exc


def _checked(body: FitRequest) -> None:
    try:
        fits.validate(body)
    except fits.FitError as exc:
        raise Invalid(str(exc), field=exc.field) from exc


def _store(settings: Settings, body: FitRequest) -> tuple[str, str]:
    with session_scope(settings.database_url) as session:
        return fits.task_message(fits.create(session, body))


@router.get("", response_model=FitPage, summary="List fits")
def list_fits(
    settings: SettingsDep,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    movement_id: Annotated[
        str | None, Query(max_length=36, description="Only the fits of this stored movement.")
    ] = None,
) -> FitPage:
    """The newest fits first, with their verdict, state and raw weights."""
    with session_scope(settings.database_url) as session:
        return FitPage.model_validate(
            {"items": fits.list_fits(session, limit, movement_id=movement_id)}
        )


@router.get("/{fit_id}", response_model=FitOut, summary="Get a fit")
def get_fit(fit_id: str, settings: SettingsDep) -> FitOut:
    """State, progress (jobs finished of the phase) and, when done, the result: its
    ``assessment`` (``verdict``: explained, partly or not_explained, and the reasons; the
    state stays succeeded), ``weights`` (shares of effort), ``raw_weights``, ``distance``,
    ``rms``, ``uncertainty``, ``refinement``, ``landscape``, ``prediction_job_id``,
    ``method``."""
    return _load(settings, fit_id)


@router.post("/{fit_id}:cancel", response_model=FitOut, summary="Cancel a fit")
def cancel_fit(fit_id: str, settings: SettingsDep) -> FitOut:
    """Cancel the fit and every unfinished job it created."""
    with session_scope(settings.database_url) as session:
        if fits.cancel(session, fit_id) is None:
            raise NotFound(f"no fit {fit_id!r}")
    return _load(settings, fit_id)
