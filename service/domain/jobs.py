"""The job life cycle in SQL: every state transition of a job, each one conditional.

The ``jobs`` table is the source of truth (docs/design.md section 5). Each transition is an
``UPDATE ... WHERE`` on the state it leaves (and, for a running job, on the claim token of
the run that owns it), so a task delivered twice, a worker presumed dead that comes back,
and the reaper racing a worker all resolve to exactly one winner.

The functions take a session inside a transaction (see :func:`service.core.db.session_scope`)
and never commit themselves.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import json
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any, cast

import numpy as np
from sqlalchemy import CursorResult, Update, and_, func, or_, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, aliased, joinedload, undefer

import solver
from service.core.config import Settings
from service.core.tables import Job, JobState, Result, new_id, utcnow
from service.domain.features import extract_features
from service.domain.search_keys import feature_row, store_features
from solver.contract.result import ResultDocument, finite
from solver.contract.spec import ProblemSpec, canonical_json, spec_hash

__all__ = [
    "Claim",
    "IdempotencyKeyReused",
    "InvalidCursor",
    "JobFilters",
    "submit",
    "submit_many",
    "get_job",
    "list_jobs",
    "mark_enqueued",
    "request_cancel",
    "claim",
    "heartbeat",
    "finish_with_reuse",
    "finish",
    "cancelled",
    "fail",
    "finite",
    "user_message",
    "reap",
    "release_worker",
    "stale_queued",
]


#: Figures of a solver stage stored as ``results.residuals`` (the rest stays in the document).
RESIDUAL_KEYS = (
    "cost",
    "emax",
    "emax_flow",
    "relative_residual",
    "relative_residual_floor",
    "quadrature_error",
    "defect",
    "boundary_residual",
    "integration_error",
    "cost_error",
    "iterations",
    "order",
    "status",
)


class IdempotencyKeyReused(Exception):
    """An ``Idempotency-Key`` was sent again with a different request body."""

    def __init__(self, job_id: str) -> None:
        super().__init__(job_id)
        self.job_id = job_id


#: Longest cursor accepted (an issued one is about 70 characters).
MAX_CURSOR = 200


class InvalidCursor(ValueError):
    """A pagination cursor that this service did not issue."""


@dataclass(frozen=True)
class Claim:
    """A running job as its worker sees it after claiming it."""

    job_id: str
    token: str
    spec: dict[str, Any]
    spec_hash: str
    fresh: bool
    attempt: int


@dataclass(frozen=True)
class JobFilters:
    """Filters of the job listing; ``None`` means any."""

    state: JobState | None = None
    model: str | None = None
    cost: str | None = None
    label: str | None = None


def _updated(session: Session, statement: Update) -> int:
    """Execute a conditional ``UPDATE``; returns the number of rows it changed."""
    return cast(CursorResult[Any], session.execute(statement)).rowcount


def _request_hash(spec: ProblemSpec, fresh: bool) -> str:
    text = json.dumps([canonical_json(spec), spec.label, fresh])
    return hashlib.sha256(text.encode()).hexdigest()


def _reusable_result(session: Session, hash_: str) -> Result | None:
    return session.scalars(
        select(Result)
        .where(Result.spec_hash == hash_, Result.success.is_(True))
        .order_by(Result.created_at.desc())
        .limit(1)
    ).first()


def submit(
    session: Session,
    spec: ProblemSpec,
    *,
    fresh: bool = False,
    idempotency_key: str | None = None,
) -> tuple[Job, bool]:
    """Create a job for ``spec``, or find the one an idempotency key already made.

    A job whose spec has a stored successful result (same canonical hash and solver
    version) is created already succeeded, sharing that result, unless ``fresh``.
    The job is returned with its ``result`` relationship loaded.

    Returns
    -------
    job : Job
    needs_enqueue : bool
        Whether the job is new and queued: the caller publishes it after the commit (the
        row, with no publication time yet, is the outbox entry the reaper falls back on).

    Raises
    ------
    IdempotencyKeyReused
        If ``idempotency_key`` belongs to a job submitted with a different body.
    """
    request_hash = _request_hash(spec, fresh)
    if idempotency_key is not None:
        existing = _job_by_key(session, idempotency_key, request_hash)
        if existing is not None:
            return existing, False
    tries = 3
    while True:
        job = _new_job(spec, fresh, request_hash, idempotency_key)
        reused = None if fresh else _reusable_result(session, job.spec_hash)
        if reused is None and not fresh:
            # The same spec being solved: this job follows that solve and takes its result.
            job.follows = _solving(session, job.spec_hash).get(job.spec_hash)
            if job.follows is None:
                reused = _reusable_result(session, job.spec_hash)  # a solve that just ended
                if reused is None:
                    job.solve_claim = job.spec_hash
        _settle_reuse(job, reused)
        try:
            with session.begin_nested():
                session.add(job)
        except IntegrityError:
            if idempotency_key is not None:
                # A concurrent retry with the same key won the insert.
                existing = _job_by_key(session, idempotency_key, request_hash)
                if existing is not None:
                    return existing, False
            tries -= 1
            if not tries:
                raise
            continue  # another submission claimed the solve meanwhile: look again
        return job, reused is None and job.follows is None


def _solving(session: Session, *hashes: str) -> dict[str, str]:
    """The ids of the queued or running jobs that solve the specs of these hashes, by hash.

    Their rows are locked (``FOR SHARE``) until the caller commits: a leader cannot end, and
    settle its followers, between this look-up and the commit of the jobs that follow it,
    which its settlement would miss (they would stay queued after it, to be published as
    ordinary jobs). A leader that ended meanwhile is not returned (PostgreSQL re-checks the
    condition on the row it waited for); on SQLite, ``BEGIN IMMEDIATE`` serializes the
    transactions anyway.
    """
    rows = session.execute(
        select(Job.solve_claim, Job.id)
        .where(Job.solve_claim.in_(hashes))
        .with_for_update(read=True)
    )
    return {hash_: job_id for hash_, job_id in rows if hash_ is not None}


def _settle_followers(session: Session, job_id: str, result_id: str | None) -> None:
    """The job ``job_id`` ended (its solve claim is cleared): the queued jobs that follow it
    succeed with its result, or, without one, become ordinary unpublished jobs that the
    reaper publishes."""
    followers = and_(Job.follows == job_id, Job.state == JobState.queued.value)
    if result_id is not None:
        values: dict[str, Any] = {
            "state": JobState.succeeded.value,
            "result_id": result_id,
            "result_reused": True,
            "finished_at": utcnow(),
        }
    else:
        values = {"enqueued_at": None}
    session.execute(update(Job).where(followers).values(follows=None, **values))


def _new_job(
    spec: ProblemSpec, fresh: bool, request_hash: str, idempotency_key: str | None = None
) -> Job:
    return Job(
        id=new_id(),
        spec=spec.model_dump(mode="json"),
        spec_hash=spec_hash(spec, solver.__version__),
        solver_version=solver.__version__,
        label=spec.label,
        model=spec.model.type,
        cost=spec.cost.type,
        fresh=fresh,
        idempotency_key=idempotency_key,
        request_hash=request_hash,
        created_at=utcnow(),
    )


def _settle_reuse(job: Job, reused: Result | None) -> None:
    """Create ``job`` succeeded with the stored ``reused`` result, or queued without one."""
    job.result = reused
    if reused is not None:
        job.state = JobState.succeeded.value
        job.result_reused = True
        job.finished_at = job.created_at


def submit_many(
    session: Session, specs: list[ProblemSpec], *, fresh: bool = False
) -> list[tuple[Job, bool]]:
    """:func:`submit` for many specs at once (a sweep): one query for the stored results
    of all of them and one insert, instead of a round trip or three per spec."""
    new = [_new_job(spec, fresh, _request_hash(spec, fresh)) for spec in specs]
    stored: dict[str, Result] = {}
    solving: dict[str, str] = {}
    if not fresh:
        hashes = {job.spec_hash for job in new}
        # the solves first (locked, see _solving), then the results: one that just ended
        solving = _solving(session, *hashes)
        for result in session.scalars(
            select(Result)
            .where(Result.spec_hash.in_(hashes), Result.success.is_(True))
            .order_by(Result.created_at)
        ):
            stored[result.spec_hash] = result  # the newest last
    for job in new:
        _settle_reuse(job, stored.get(job.spec_hash))
        if job.result is None and not fresh:
            if job.spec_hash in solving:
                job.follows = solving[job.spec_hash]
            else:
                job.solve_claim = job.spec_hash
                solving[job.spec_hash] = job.id
    try:
        with session.begin_nested():
            session.add_all(new)
    except IntegrityError:  # another process claimed one of these solves meanwhile
        return [submit(session, spec, fresh=fresh) for spec in specs]
    return [(job, job.result is None and job.follows is None) for job in new]


def _job_by_key(session: Session, key: str, request_hash: str) -> Job | None:
    job = session.scalars(
        select(Job).options(joinedload(Job.result)).where(Job.idempotency_key == key)
    ).first()
    if job is not None and job.request_hash != request_hash:
        raise IdempotencyKeyReused(job.id)
    return job


def get_job(
    session: Session, job_id: str, *, with_result: bool = False, with_document: bool = False
) -> Job | None:
    """The job ``job_id``, or ``None``.

    ``with_result`` loads its result's key figures, ``with_document`` the full result
    document too (the trajectory: large, so only for the routes that return it).
    """
    if with_document:
        options = [joinedload(Job.result).options(undefer(Result.document))]
    else:
        options = [joinedload(Job.result)] if with_result else []
    return session.get(Job, job_id, options=options)


def _encode_cursor(job: Job) -> str:
    raw = json.dumps([job.created_at.isoformat(), job.id]).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


def _decode_cursor(cursor: str) -> tuple[datetime, str]:
    """The (created_at, id) of a cursor of :func:`_encode_cursor`; anything else (tampered,
    naive or out-of-range times, other shapes) is an :class:`InvalidCursor`."""
    try:
        if len(cursor) > MAX_CURSOR:
            raise ValueError("too long")
        raw = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4))
        decoded = json.loads(raw)
        if not (
            isinstance(decoded, list)
            and len(decoded) == 2
            and all(isinstance(part, str) for part in decoded)
        ):
            raise ValueError("not a pair of strings")
        created = datetime.fromisoformat(decoded[0])
        if created.tzinfo is None:
            raise ValueError("naive time")
        return created.astimezone(UTC), decoded[1]
    except (binascii.Error, ValueError, TypeError, OverflowError, RecursionError) as exc:
        raise InvalidCursor(f"invalid cursor {cursor[:80]!r}") from exc


def list_jobs(
    session: Session, filters: JobFilters, *, limit: int, cursor: str | None = None
) -> tuple[list[Job], str | None]:
    """Jobs newest first, ``limit`` per page; returns the page and the next page's cursor."""
    query = select(Job).options(joinedload(Job.result))
    for column, value in (
        (Job.state, filters.state.value if filters.state else None),
        (Job.model, filters.model),
        (Job.cost, filters.cost),
        (Job.label, filters.label),
    ):
        if value is not None:
            query = query.where(column == value)
    if cursor is not None:
        created, job_id = _decode_cursor(cursor)
        query = query.where(
            or_(Job.created_at < created, and_(Job.created_at == created, Job.id < job_id))
        )
    query = query.order_by(Job.created_at.desc(), Job.id.desc()).limit(limit + 1)
    jobs = list(session.scalars(query).unique())
    next_cursor = _encode_cursor(jobs[limit - 1]) if len(jobs) > limit else None
    return jobs[:limit], next_cursor


def mark_enqueued(session: Session, *job_ids: str) -> None:
    """Record that the tasks of these jobs were published to the broker."""
    session.execute(update(Job).where(Job.id.in_(job_ids)).values(enqueued_at=utcnow()))


def request_cancel(session: Session, job_id: str) -> Job | None:
    """Cancel a queued job at once, or ask the worker of a running job to stop.

    Returns the job after the transition (``None`` if there is no such job); a finished
    job is returned unchanged.
    """
    now = utcnow()
    if _updated(
        session,
        update(Job)
        .where(Job.id == job_id, Job.state == JobState.queued.value)
        .values(
            state=JobState.cancelled.value,
            cancel_requested=True,
            finished_at=now,
            solve_claim=None,
            follows=None,
        ),
    ):
        _settle_followers(session, job_id, None)
    session.execute(
        update(Job)
        .where(Job.id == job_id, Job.state == JobState.running.value)
        .values(cancel_requested=True)
    )
    session.expire_all()
    return get_job(session, job_id, with_result=True)


def claim(session: Session, job_id: str, worker: str) -> Claim | None:
    """Move a queued job to running for one run; ``None`` if it is not queued.

    A second delivery of the same task, or the task of a cancelled or finished job, finds
    nothing to claim.
    """
    token = new_id()
    now = utcnow()
    claimed = _updated(
        session,
        update(Job)
        .where(Job.id == job_id, Job.state == JobState.queued.value)
        .values(
            state=JobState.running.value,
            attempts=Job.attempts + 1,
            claim_token=token,
            worker=worker,
            started_at=now,
            heartbeat_at=now,
            progress=None,
        ),
    )
    if not claimed:
        return None
    job = session.execute(
        select(Job.spec, Job.spec_hash, Job.fresh, Job.attempts).where(Job.id == job_id)
    ).one()
    return Claim(job_id, token, job.spec, job.spec_hash, job.fresh, job.attempts)


def _owned(claim_: Claim) -> Any:
    return and_(
        Job.id == claim_.job_id,
        Job.state == JobState.running.value,
        Job.claim_token == claim_.token,
    )


def heartbeat(session: Session, claim_: Claim, progress: dict[str, Any] | None) -> bool | None:
    """Record that the run is alive, with its latest progress.

    Returns whether a cancel was requested, or ``None`` if the run no longer owns the job
    (it was presumed lost and re-queued, or finished elsewhere): the run should stop.
    """
    values: dict[str, Any] = {"heartbeat_at": utcnow()}
    if progress is not None:
        values["progress"] = finite(progress)
    if not _updated(session, update(Job).where(_owned(claim_)).values(**values)):
        return None
    return bool(session.scalar(select(Job.cancel_requested).where(Job.id == claim_.job_id)))


def _close(session: Session, claim_: Claim, **values: Any) -> bool:
    values.setdefault("finished_at", utcnow())
    return bool(
        _updated(session, update(Job).where(_owned(claim_)).values(solve_claim=None, **values))
    )


def finish_with_reuse(session: Session, claim_: Claim) -> bool:
    """Finish the run with a stored result of the same spec, if there is one by now."""
    result = _reusable_result(session, claim_.spec_hash)
    if result is None:
        return False
    closed = _close(
        session, claim_, state=JobState.succeeded.value, result_id=result.id, result_reused=True
    )
    if closed:
        _settle_followers(session, claim_.job_id, result.id)
    return closed


def finish(
    session: Session, claim_: Claim, document: ResultDocument | dict[str, Any]
) -> JobState | None:
    """Store the solver's result document and close the run, in the caller's transaction.

    A converged solve succeeds; any other status fails the job with the solver's message
    (the result is kept for inspection); ``"cancelled"`` cancels it and stores nothing.
    Returns the new state, or ``None`` if the run no longer owned the job (nothing stored).
    """
    document = ResultDocument.of(document)
    if document.status == "cancelled":
        return cancelled(session, claim_)
    stored = document.to_json()
    stages = {"paramopt": document.stages.paramopt, "shooting": document.stages.shooting}
    result = Result(
        id=new_id(),
        spec_hash=claim_.spec_hash,
        solver_version=document.solver_version,
        success=document.success,
        status=document.status,
        message=document.message,
        cost=stored["cost"],
        emax=stored["emax"],
        residuals={
            name: finite({k: getattr(stage, k) for k in RESIDUAL_KEYS if hasattr(stage, k)})
            for name, stage in stages.items()
            if stage is not None
        },
        timings=stored["seconds"],
        document=stored,
        created_at=utcnow(),
    )
    success = document.success
    state = JobState.succeeded if success else JobState.failed
    error = None if success else f"{result.status}: {result.message}"
    if not _close(session, claim_, state=state.value, error=error):
        return None
    session.add(result)
    session.flush()
    session.execute(update(Job).where(Job.id == claim_.job_id).values(result_id=result.id))
    store_features(
        session, [feature_row(f) for f in extract_features(document, result.id, claim_.job_id)]
    )
    _settle_followers(session, claim_.job_id, result.id if success else None)
    return state


def cancelled(session: Session, claim_: Claim) -> JobState | None:
    """Close the run as cancelled (it stopped on the cancel request; nothing is stored);
    ``None`` if the run no longer owned the job."""
    if not _close(session, claim_, state=JobState.cancelled.value):
        return None
    _settle_followers(session, claim_.job_id, None)
    return JobState.cancelled


def fail(
    session: Session, claim_: Claim, message: str, progress: dict[str, Any] | None = None
) -> bool:
    """Fail the run with ``message`` (an unsolvable spec, a time limit, a crash).

    ``progress``, the run's latest progress report (with its residual), is kept on the job.
    """
    values: dict[str, Any] = {"state": JobState.failed.value, "error": message}
    if progress:
        values["progress"] = finite(progress)
    closed = _close(session, claim_, **values)
    if closed:
        _settle_followers(session, claim_.job_id, None)
    return closed


def release_worker(session: Session, worker: str) -> list[str]:
    """Re-queue the running jobs of ``worker``, which is shutting down; returns their ids.

    Their runs lose the claim: at its next heartbeat each solve is stopped through the
    cancel path, and nothing it would store is kept. The interrupted attempt is not
    counted against ``max_attempts``.
    """
    running = and_(Job.worker == worker, Job.state == JobState.running.value)
    job_ids = list(session.scalars(select(Job.id).where(running)).all())
    if job_ids:
        session.execute(
            update(Job)
            .where(running, Job.id.in_(job_ids))
            .values(
                state=JobState.queued.value,
                claim_token=None,
                enqueued_at=None,
                attempts=Job.attempts - 1,
            )
        )
    return job_ids


def stale_queued(session: Session, settings: Settings) -> tuple[list[str], int]:
    """Queued jobs published more than ``requeue_after`` s ago, and the number queued."""
    cutoff = utcnow() - timedelta(seconds=settings.requeue_after)
    suspects = list(
        session.scalars(
            select(Job.id)
            .where(
                Job.state == JobState.queued.value,
                Job.enqueued_at.is_not(None),
                Job.enqueued_at < cutoff,
            )
            .order_by(Job.created_at)
        ).all()
    )
    queued = session.scalar(
        select(func.count())
        .select_from(Job)
        .where(Job.state == JobState.queued.value, Job.follows.is_(None))
    )
    return suspects, int(queued or 0)


def user_message(exc: ValueError) -> str:
    """What a user is told of a spec that cannot be solved: the solver's own message, but
    no library internals (numpy's "Singular matrix"); the log keeps the exception."""
    if isinstance(exc, np.linalg.LinAlgError | FloatingPointError):
        return "numerical failure: a singular or ill-conditioned linear system"
    return str(exc)


def reap(session: Session, settings: Settings, *, settle_running: bool = True) -> list[str]:
    """Settle the jobs whose worker was lost; return the ids to (re-)enqueue.

    A running job without a heartbeat for ``heartbeat_timeout`` lost its worker. It is
    cancelled if a cancel was requested, failed if it ran past the hard time limit or has
    used ``max_attempts`` runs, and re-queued otherwise (not if ``settle_running`` is false:
    right after a database outage, when every heartbeat looks stale). Queued jobs that were
    never published (the broker was down at submission) are returned too.
    """
    now = utcnow()
    # Followers whose job ended before they were committed (a race with its last moment):
    # released like the others; the worker that claims one reuses the stored result.
    leader = aliased(Job)
    session.execute(
        update(Job)
        .where(
            Job.state == JobState.queued.value,
            Job.follows.in_(select(leader.id).where(leader.solve_claim.is_(None))),
        )
        .values(follows=None, enqueued_at=None)
    )
    requeue = list(
        session.scalars(
            select(Job.id).where(
                Job.state == JobState.queued.value,
                Job.enqueued_at.is_(None),
                Job.follows.is_(None),  # a follower waits for the job it follows
                Job.created_at < now - timedelta(seconds=settings.heartbeat_timeout),
            )
        ).all()
    )
    if not settle_running:
        return requeue
    stale = session.execute(
        select(Job.id, Job.claim_token, Job.attempts, Job.cancel_requested, Job.started_at).where(
            Job.state == JobState.running.value,
            Job.heartbeat_at < now - timedelta(seconds=settings.heartbeat_timeout),
        )
    ).all()
    for job in stale:
        values: dict[str, Any] = {"finished_at": now, "solve_claim": None}
        if job.cancel_requested:
            values["state"] = JobState.cancelled.value
        elif job.started_at + timedelta(seconds=settings.time_limit) <= now:
            values.update(
                state=JobState.failed.value,
                error=f"time limit of {settings.time_limit:g} s exceeded",
            )
        elif job.attempts >= settings.max_attempts:
            values.update(
                state=JobState.failed.value,
                error=f"worker lost during each of {job.attempts} attempts",
            )
        else:
            values = {"state": JobState.queued.value, "claim_token": None, "enqueued_at": None}
        settled = _updated(
            session,
            update(Job)
            .where(
                Job.id == job.id,
                Job.state == JobState.running.value,
                Job.claim_token == job.claim_token,
            )
            .values(**values),
        )
        if settled and values["state"] == JobState.queued.value:
            requeue.append(job.id)
        elif settled:
            _settle_followers(session, job.id, None)
    return requeue
