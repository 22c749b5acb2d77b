"""Parameter sweeps: ``POST /v1/sweeps`` and ``GET /v1/sweeps/{id}``."""

from __future__ import annotations

from fastapi import APIRouter, Response

from service.api.deps import PublisherDep, SettingsDep
from service.api.errors import Invalid, NotFound
from service.api.schemas.sweeps import SweepOut, SweepRequest
from service.core.db import session_scope
from service.domain import sweeps

__all__ = ["router"]

router = APIRouter(prefix="/sweeps", tags=["sweeps"])


def _load(settings: SettingsDep, sweep_id: str) -> SweepOut:
    with session_scope(settings.database_url) as session:
        out = sweeps.report(session, sweep_id)
    if out is None:
        raise NotFound(f"no sweep {sweep_id!r}")
    return SweepOut.model_validate(out)


@router.post(
    "",
    status_code=202,
    response_model=SweepOut,
    summary="Start a sweep",
    responses={422: {"description": "A grid point's spec is invalid (the point is named)."}},
)
def create_sweep(
    body: SweepRequest, response: Response, settings: SettingsDep, publisher: PublisherDep
) -> SweepOut:
    """One job per point of the grid over one or two parameters (dotted paths into the base
    spec, e.g. ``model.eps``, ``duration``, ``cost.gravity_weight``, ``boundary``), queued
    for all workers."""
    parameters = [p.model_dump() for p in body.parameters]
    with session_scope(settings.database_url) as session:
        try:
            sweep, to_enqueue = sweeps.create(
                session, body.base, parameters, label=body.label, fresh=body.fresh
            )
        except sweeps.SweepError as exc:
            raise Invalid(str(exc), point=exc.point) from exc
    publisher.publish(to_enqueue)  # in bulk, off the request path
    response.headers["Location"] = f"/v1/sweeps/{sweep.id}"
    return _load(settings, sweep.id)


@router.get("/{sweep_id}", response_model=SweepOut, summary="Get a sweep")
def get_sweep(sweep_id: str, settings: SettingsDep) -> SweepOut:
    """Progress (jobs per state, fraction finished) and the table of (parameters, cost,
    E_max, beta, status), one row per grid point."""
    return _load(settings, sweep_id)
