"""The job state machine in SQL, driven in-process on a scratch database (no worker)."""

from __future__ import annotations

from datetime import timedelta

import numpy as np
import pytest
from celery.exceptions import SoftTimeLimitExceeded
from sqlalchemy import func, select, update

import solver
from service.core.config import Settings
from service.core.db import session_scope
from service.core.tables import Job, JobState, Result, utcnow
from service.domain import jobs
from service.domain.features import FEATURE_ORDER, extract_features
from service.worker.tasks import run_job
from solver.contract.spec import ProblemSpec
from tests.service.conftest import FAST_SPEC


def _submit(settings: Settings, *, fresh: bool = False, **changes: object) -> str:
    with session_scope(settings.database_url) as session:
        spec = ProblemSpec.model_validate({**FAST_SPEC, **changes})
        job, _ = jobs.submit(session, spec, fresh=fresh)
        return job.id


def _job(settings: Settings, job_id: str) -> Job:
    with session_scope(settings.database_url) as session:
        return jobs.get_job(session, job_id)


def _age_heartbeat(settings: Settings, job_id: str, seconds: float) -> None:
    with session_scope(settings.database_url) as session:
        session.execute(
            update(Job)
            .where(Job.id == job_id)
            .values(heartbeat_at=utcnow() - timedelta(seconds=seconds))
        )


def test_a_task_delivered_twice_runs_once(scratch_settings: Settings) -> None:
    job_id = _submit(scratch_settings, fresh=True)
    assert run_job(scratch_settings, job_id, "w1") is JobState.succeeded
    assert run_job(scratch_settings, job_id, "w2") is None
    job = _job(scratch_settings, job_id)
    assert (job.state, job.attempts, job.worker) == ("succeeded", 1, "w1")
    with session_scope(scratch_settings.database_url) as session:
        assert session.scalar(select(func.count()).select_from(Result)) == 1


def test_a_presumed_dead_run_cannot_overwrite_its_successor(scratch_settings: Settings) -> None:
    job_id = _submit(scratch_settings)
    url = scratch_settings.database_url
    with session_scope(url) as session:
        zombie = jobs.claim(session, job_id, "zombie")
    _age_heartbeat(scratch_settings, job_id, 60)
    with session_scope(url) as session:
        assert jobs.reap(session, scratch_settings) == [job_id]
    with session_scope(url) as session:
        successor = jobs.claim(session, job_id, "successor")
    document = solver.solve_spec(FAST_SPEC)
    with session_scope(url) as session:
        assert jobs.heartbeat(session, zombie, None) is None
        assert jobs.finish(session, zombie, document) is None
    with session_scope(url) as session:
        assert jobs.heartbeat(session, successor, {"stage": "shooting"}) is False
        assert jobs.finish(session, successor, document) is JobState.succeeded
    job = _job(scratch_settings, job_id)
    assert (job.state, job.attempts, job.worker) == ("succeeded", 2, "successor")


@pytest.mark.parametrize(
    ("attempts", "cancel", "started_ago", "state", "error"),
    [
        (1, False, 10, "queued", None),
        (2, False, 10, "failed", "worker lost during each of 2 attempts"),
        (1, True, 10, "cancelled", None),
        (1, False, 1000, "failed", "time limit of 150 s exceeded"),
    ],
)
def test_the_reaper_settles_jobs_of_lost_workers(
    scratch_settings: Settings,
    attempts: int,
    cancel: bool,
    started_ago: float,
    state: str,
    error: str | None,
) -> None:
    job_id = _submit(scratch_settings)
    url = scratch_settings.database_url
    with session_scope(url) as session:
        jobs.claim(session, job_id, "lost")
        session.execute(
            update(Job)
            .where(Job.id == job_id)
            .values(
                attempts=attempts,
                cancel_requested=cancel,
                started_at=utcnow() - timedelta(seconds=started_ago),
            )
        )
    with session_scope(url) as session:
        assert jobs.reap(session, scratch_settings) == [], "a fresh heartbeat is left alone"
    _age_heartbeat(scratch_settings, job_id, scratch_settings.heartbeat_timeout + 1)
    with session_scope(url) as session:
        assert jobs.reap(session, scratch_settings, settle_running=False) == []
        assert session.get(Job, job_id).state == "running", "left alone after an outage"
    with session_scope(url) as session:
        requeued = jobs.reap(session, scratch_settings)
    assert requeued == ([job_id] if state == "queued" else [])
    job = _job(scratch_settings, job_id)
    assert (job.state, job.error) == (state, error)


def test_unpublished_jobs_are_published_by_the_reaper(scratch_settings: Settings) -> None:
    job_id = _submit(scratch_settings)  # the broker "was down": never marked enqueued
    with session_scope(scratch_settings.database_url) as session:
        assert jobs.reap(session, scratch_settings) == [], "too young: maybe being published"
        session.execute(
            update(Job).where(Job.id == job_id).values(created_at=utcnow() - timedelta(hours=1))
        )
        assert jobs.reap(session, scratch_settings) == [job_id]
        jobs.mark_enqueued(session, job_id)
        assert jobs.reap(session, scratch_settings) == []


@pytest.mark.parametrize(
    ("exception", "message"),
    [
        (SoftTimeLimitExceeded(), "time limit of 120 s exceeded"),
        (ValueError("boundary.end.hand: out of reach"), "boundary.end.hand: out of reach"),
        (
            RuntimeError("boom"),
            "internal error (the worker's log has the details, under this job's id)",
        ),
        (
            np.linalg.LinAlgError("Singular matrix"),
            "numerical failure: a singular or ill-conditioned linear system",
        ),
        (OverflowError("math range error"), "numerical failure: overflow or division by zero"),
    ],
)
def test_a_solve_that_raises_fails_its_job(
    scratch_settings: Settings,
    monkeypatch: pytest.MonkeyPatch,
    exception: Exception,
    message: str,
) -> None:
    def solve_spec(*args: object, **kwargs: object) -> dict:
        raise exception

    monkeypatch.setattr(solver, "solve_spec", solve_spec)
    job_id = _submit(scratch_settings)
    assert run_job(scratch_settings, job_id, "w") is JobState.failed
    job = _job(scratch_settings, job_id)
    assert (job.state, job.error, job.result_id) == ("failed", message, None)


def test_a_solve_that_does_not_converge_fails_and_keeps_its_result(
    scratch_settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    document = solver.solve_spec(FAST_SPEC)
    document = document.model_copy(
        update={"success": False, "status": "max_iterations", "message": "too many iterations"}
    )
    monkeypatch.setattr(solver, "solve_spec", lambda *a, **k: document)
    job_id = _submit(scratch_settings)
    assert run_job(scratch_settings, job_id, "w") is JobState.failed
    job = _job(scratch_settings, job_id)
    assert job.error == "max_iterations: too many iterations"
    assert job.result_id is not None
    # A failed result is never reused.
    second = _submit(scratch_settings, label="again")
    assert _job(scratch_settings, second).state == "queued"


def test_features_carry_the_solvers_signature() -> None:
    document = solver.solve_spec(FAST_SPEC)
    rows = {row.kind: row for row in extract_features(document, "r", "j")}
    joint = rows["joint"]
    block = document["coefficients"]
    assert joint.signature == f"jacobi/m{block['m']}/n2/v1"
    assert block["signature"] == f"jacobi/m{block['m']}/N{block['order']}/n2/v1"
    # stored at the fixed feature order; its leading coefficients are the output order's
    # (projections on an orthogonal basis, computed here by two different quadratures)
    assert joint.order == FEATURE_ORDER == 20 and len(joint.vector) == 2 * 21
    leading = np.asarray(joint.vector).reshape(2, 21)[:, : block["order"] + 1]
    np.testing.assert_allclose(leading, block["values"], rtol=0, atol=1e-8)  # quadrature
    assert np.max(np.abs(np.asarray(joint.vector).reshape(2, 21)[:, 11:])) > 1e-8
    assert joint.boundary == document["boundary"].to_json()
    # the hand paths too: order 20, whose leading coefficients are the analysis' (eq. 13 as
    # a Gauss-Legendre integral along the path at either order)
    hand = rows["hand_path"]
    assert hand.signature.startswith("jacobi/m1/") and not hand.signature.endswith("/chord")
    chord = rows["hand_chord"]
    assert chord.signature == hand.signature + "/chord"
    for row, key in ((hand, "hand_path"), (chord, "hand_chord")):
        analysed = document["analysis"][key]["coefficients"]
        assert row.order == FEATURE_ORDER and len(row.vector) == 21 != len(analysed)
        assert row.vector == document["features"][key]["values"][0]
        np.testing.assert_allclose(row.vector[: len(analysed)], analysed, rtol=0, atol=1e-9)
