"""The job resource: ``/v1/jobs``."""

from __future__ import annotations

import csv
import io
import logging
import re
from dataclasses import dataclass
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Header, Query, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import PlainTextResponse

import solver
from service.api.deps import PublisherDep, SettingsDep, ValidatorDep
from service.api.errors import Conflict, Invalid, NotFound, Problem
from service.api.schemas.jobs import JobOut, JobPage, JobRequest
from service.core import logs
from service.core.config import Settings
from service.core.db import session_scope
from service.core.tables import Job, JobState
from service.domain import jobs
from solver.contract.result import ResultDocument

__all__ = ["router"]

router = APIRouter(prefix="/jobs", tags=["jobs"])

log = logging.getLogger(__name__)

IdempotencyKey = Annotated[
    str | None,
    Header(
        alias="Idempotency-Key",
        max_length=200,
        description="A retried submission with the same key returns the same job.",
    ),
]


def _load(settings: SettingsDep, job_id: str, *, with_document: bool = False) -> Job:
    with session_scope(settings.database_url) as session:
        job = jobs.get_job(session, job_id, with_result=True, with_document=with_document)
    if job is None:
        raise NotFound(f"no job {job_id!r}")
    return job


_FIELD_PREFIX = re.compile(r"^([a-z_]+(?:\.[a-z_]+|\[\d+\])*): (.+)$", re.DOTALL)


def _field_of(message: str) -> dict[str, Any]:
    """``errors`` naming the field of a solver message ``"<field>: <reason>"`` (as the
    schema's 422 does), so that a client can show the reason next to the field."""
    match = _FIELD_PREFIX.match(message)
    if match is None:
        return {}
    return {"errors": [{"field": match[1], "message": match[2], "type": "value_error"}]}


@router.post(
    "",
    status_code=202,
    response_model=JobOut,
    summary="Submit a problem",
    responses={422: {"description": "Invalid spec; each bad field is named."}},
)
async def submit_job(
    body: JobRequest,
    response: Response,
    settings: SettingsDep,
    publisher: PublisherDep,
    validator: ValidatorDep,
    idempotency_key: IdempotencyKey = None,
) -> JobOut:
    """Queue a solve of the spec, or reuse the stored result of an identical spec.

    The spec is validated in the validation pool (:mod:`service.api.validation`), then
    stored in the route pool: the request holds no thread while a Lagrangian is derived.
    """
    spec = await validator.run(lambda: _validated(body, settings))
    job, out = await run_in_threadpool(_store, settings, spec, body.fresh, idempotency_key)
    if job.needs_enqueue:
        publisher.publish([job.id])  # off the request path: never waits for the broker
    reused = " (result reused)" if job.reused else ""
    log.info(
        "job %s submitted: %s %s, %s%s",
        job.id,
        job.model,
        job.cost,
        job.state,
        reused,
        extra={"job_id": job.id},
    )
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    return out


def _validated(body: JobRequest, settings: Settings) -> solver.ValidatedSpec:
    """The checks beyond the schema (once: :class:`solver.ValidatedSpec`), or a 422."""
    try:
        return solver.validate_spec(body.problem(), cache_dir=settings.cache_dir)
    except ValueError as exc:
        log.info("unsolvable spec: %s", logs.first_line(exc))
        message = jobs.user_message(exc)
        raise Invalid(message, **_field_of(message)) from exc


@dataclass(frozen=True)
class _Stored:
    """What the route logs and publishes of a stored job."""

    id: str
    model: str
    cost: str
    state: str
    reused: bool
    needs_enqueue: bool


def _store(
    settings: Settings, spec: solver.ValidatedSpec, fresh: bool, idempotency_key: str | None
) -> tuple[_Stored, JobOut]:
    with session_scope(settings.database_url) as session:
        try:
            job, needs_enqueue = jobs.submit(
                session, spec, fresh=fresh, idempotency_key=idempotency_key
            )
        except jobs.IdempotencyKeyReused as exc:
            raise Invalid(
                "Idempotency-Key was already used with a different request body",
                job_id=exc.job_id,
            ) from exc
        stored = _Stored(job.id, job.model, job.cost, job.state, job.result_reused, needs_enqueue)
        return stored, JobOut.of(job)


@router.get("", response_model=JobPage, summary="List jobs")
def list_jobs(
    response: Response,
    settings: SettingsDep,
    state: JobState | None = None,
    model: str | None = Query(None, description='Model type, e.g. "planar2".'),
    cost: str | None = Query(None, description='Cost type, e.g. "msd".'),
    label: str | None = Query(None, description="Exact label."),
    limit: int = Query(50, ge=1, le=200),
    cursor: str | None = Query(None, description="``next_cursor`` of the previous page."),
) -> JobPage:
    """Jobs newest first, filtered, one page at a time."""
    filters = jobs.JobFilters(state=state, model=model, cost=cost, label=label)
    with session_scope(settings.database_url) as session:
        try:
            page, next_cursor = jobs.list_jobs(session, filters, limit=limit, cursor=cursor)
        except jobs.InvalidCursor as exc:
            raise Problem(str(exc)) from exc
    if next_cursor is not None:
        query = {
            name: value
            for name, value in (
                ("state", state.value if state else None),
                ("model", model),
                ("cost", cost),
                ("label", label),
                ("limit", limit),
                ("cursor", next_cursor),
            )
            if value is not None
        }
        response.headers["Link"] = f'</v1/jobs?{urlencode(query)}>; rel="next"'
    return JobPage(items=[JobOut.of(job) for job in page], next_cursor=next_cursor)


@router.get("/{job_id}", response_model=JobOut, summary="Get a job")
def get_job(job_id: str, settings: SettingsDep) -> JobOut:
    """State, timestamps, progress and error of a job."""
    return JobOut.of(_load(settings, job_id))


def _result_of(job: Job) -> ResultDocument:
    if job.result is None:
        if JobState(job.state).terminal:
            raise NotFound(f"job {job.id} is {job.state} without a result", state=job.state)
        raise Conflict(f"job {job.id} is {job.state}; no result yet", state=job.state)
    return ResultDocument.of(job.result.document)


@router.get(
    "/{job_id}/result",
    summary="Get the result",
    response_model=ResultDocument,
    responses={
        200: {"description": "The solver's result document (as ``armopt solve`` writes it)."}
    },
)
def get_result(job_id: str, settings: SettingsDep) -> ResultDocument:
    """The full result document of the solver."""
    return _result_of(_load(settings, job_id, with_document=True))


@router.get(
    "/{job_id}/trajectory.csv",
    summary="Get the trajectory as CSV",
    response_class=PlainTextResponse,
    responses={200: {"content": {"text/csv": {"schema": {"type": "string"}}}}},
)
def get_trajectory_csv(job_id: str, settings: SettingsDep) -> PlainTextResponse:
    """The trajectory, one row per sample: ``t, q1, ..., qn``."""
    trajectory = _result_of(_load(settings, job_id, with_document=True)).trajectory
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    n = len(trajectory.q[0]) if trajectory.q else 0
    writer.writerow(["t", *(f"q{i + 1}" for i in range(n))])
    writer.writerows([t, *q] for t, q in zip(trajectory.t, trajectory.q, strict=True))
    return PlainTextResponse(
        out.getvalue(),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="{job_id}-trajectory.csv"'},
    )


@router.post(
    "/{job_id}:cancel",
    status_code=202,
    response_model=JobOut,
    summary="Cancel a job",
    responses={409: {"description": "The job already succeeded or failed."}},
)
def cancel_job(job_id: str, settings: SettingsDep) -> JobOut:
    """Cancel a queued job at once; a running solve stops at its next iteration check."""
    with session_scope(settings.database_url) as session:
        job = jobs.request_cancel(session, job_id)
    if job is None:
        raise NotFound(f"no job {job_id!r}")
    if job.state in (JobState.succeeded.value, JobState.failed.value):
        raise Conflict(f"job {job_id} already {job.state}", state=job.state)
    log.info("job %s: cancel requested, now %s", job_id, job.state, extra={"job_id": job_id})
    return JobOut.of(job)
