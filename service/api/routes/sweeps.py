"""Parameter sweeps: ``POST /v1/sweeps`` and ``GET /v1/sweeps/{id}``."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Response
from fastapi.concurrency import run_in_threadpool

from service.api.deps import PublisherDep, SettingsDep, ValidatorDep
from service.api.errors import Invalid, NotFound
from service.api.schemas.sweeps import SweepOut, SweepRequest
from service.core.config import Settings
from service.core.db import session_scope
from service.domain import sweeps
from solver.contract.spec import ProblemSpec

__all__ = ["router"]

router = APIRouter(prefix="/sweeps", tags=["sweeps"])


def _load(settings: Settings, sweep_id: str) -> SweepOut:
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
async def create_sweep(
    body: SweepRequest,
    response: Response,
    settings: SettingsDep,
    publisher: PublisherDep,
    validator: ValidatorDep,
) -> SweepOut:
    """One job per point of the grid over one or two parameters (dotted paths into the base
    spec, e.g. ``model.eps``, ``duration``, ``cost.gravity_weight``, ``boundary``), queued
    for all workers. The points are validated in the validation pool, then stored."""
    parameters = [p.model_dump() for p in body.parameters]
    points = await validator.run(lambda: _grid(body.base, parameters, body.label))
    sweep_id, to_enqueue = await run_in_threadpool(_store, settings, body, parameters, points)
    publisher.publish(to_enqueue)  # in bulk, off the request path
    response.headers["Location"] = f"/v1/sweeps/{sweep_id}"
    return await run_in_threadpool(_load, settings, sweep_id)


def _grid(
    base: dict[str, Any], parameters: list[dict[str, Any]], label: str
) -> list[tuple[dict[str, Any], ProblemSpec]]:
    try:
        return sweeps.grid(base, parameters, label)
    except sweeps.SweepError as exc:
        raise Invalid(str(exc), point=exc.point) from exc


def _store(
    settings: Settings,
    body: SweepRequest,
    parameters: list[dict[str, Any]],
    points: list[tuple[dict[str, Any], ProblemSpec]],
) -> tuple[str, list[str]]:
    with session_scope(settings.database_url) as session:
        sweep, to_enqueue = sweeps.create(
            session, body.base, parameters, points, label=body.label, fresh=body.fresh
        )
        return sweep.id, to_enqueue


@router.get("/{sweep_id}", response_model=SweepOut, summary="Get a sweep")
def get_sweep(sweep_id: str, settings: SettingsDep) -> SweepOut:
    """Progress (jobs per state, fraction finished) and the table of (parameters, cost,
    E_max, beta, status), one row per grid point."""
    return _load(settings, sweep_id)
