"""Reliability and security: limits, tokens, CORS, a lost database, lost broker messages,
failing solvers, metrics. The long drills (Redis restart, load) are in ``bench/``."""

from __future__ import annotations

import copy
import time
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
from celery.exceptions import SoftTimeLimitExceeded
from fastapi.testclient import TestClient
from sqlalchemy import update
from sqlalchemy.engine import make_url

import solver
from service.api import create_app
from service.core.config import Settings
from service.core.db import migrate, session_scope
from service.core.tables import Job, utcnow
from service.domain import jobs
from service.worker import tasks
from solver.contract.spec import ProblemSpec
from tests.service.conftest import (
    FAST_SPEC,
    MEDIUM_SPEC,
    SLOW_SPEC,
    TERMINAL,
    Stack,
    Worker,
    backends,
    make_backend,
    make_settings,
    settings_env,
)
from tests.service.tcp_proxy import TcpProxy

PROBLEM = "application/problem+json"


def _spec(**changes: Any) -> dict[str, Any]:
    spec = copy.deepcopy(FAST_SPEC)
    for path, value in changes.items():
        node = spec
        *parents, last = path.split("__")
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = value
    return spec


@pytest.mark.parametrize(
    ("changes", "field", "limit"),
    [
        ({"solver__order_max": 81}, "solver.order_max", "80"),
        ({"solver__intervals": 401}, "solver.intervals", "400"),
        ({"duration": 101.0}, "duration", "100"),
        ({"output__samples": 20002}, "output.samples", "20001"),
        ({"boundary__start__q": [0.0] * 9}, "boundary.start.q", "8"),
    ],
)
def test_hard_limits_are_422_naming_the_limit(
    stack: Stack, changes: dict[str, Any], field: str, limit: str
) -> None:
    response = stack.client.post("/v1/jobs", json=_spec(**changes))
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == PROBLEM
    errors = {e["field"]: e["message"] for e in response.json()["errors"]}
    assert field in errors, errors
    assert limit in errors[field], errors


def test_sweep_size_limit_is_422_naming_the_limit(scratch_settings: Settings) -> None:
    client = _client(scratch_settings)
    durations = [round(0.5 + 0.05 * i, 2) for i in range(21)]
    response = client.post(
        "/v1/sweeps",
        json={
            "base": {**FAST_SPEC, "label": "too big"},
            "parameters": [
                {"path": "duration", "values": durations},
                {"path": "solver.order_max", "values": list(range(5, 25))},
            ],
        },
    )
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == PROBLEM
    assert response.json()["detail"] == "the grid has 420 points; at most 400 are allowed"
    assert client.get("/v1/jobs").json()["items"] == [], "no job of a refused sweep"


def test_body_size_limit_is_413(stack: Stack) -> None:
    big = {**FAST_SPEC, "label": "x" * (stack.settings.max_body_bytes + 10)}
    response = stack.client.post("/v1/jobs", json=big)
    assert response.status_code == 413
    assert response.headers["content-type"] == PROBLEM
    assert "max_body_bytes" in response.json()["detail"]


def _client(settings: Settings, **changes: Any) -> TestClient:
    return TestClient(create_app(settings.model_copy(update=changes)))


def test_tokens_401_403_and_open_reads(scratch_settings: Settings) -> None:
    client = _client(scratch_settings, api_tokens="writer-1,writer-2", read_tokens="reader")
    spec = {**FAST_SPEC, "label": "token"}
    assert client.get("/healthz").status_code == 200
    assert client.get("/v1/jobs").status_code == 200  # reads open by default

    response = client.post("/v1/jobs", json=spec)
    assert response.status_code == 401
    assert response.headers["content-type"] == PROBLEM
    assert response.headers["www-authenticate"].startswith("Bearer")
    bad = client.post("/v1/jobs", json=spec, headers={"Authorization": "Bearer nope"})
    assert bad.status_code == 401
    reader = client.post("/v1/jobs", json=spec, headers={"Authorization": "Bearer reader"})
    assert reader.status_code == 403
    assert reader.headers["content-type"] == PROBLEM
    writer = client.post("/v1/jobs", json=spec, headers={"Authorization": "Bearer writer-2"})
    assert writer.status_code == 202, writer.text
    job_id = writer.json()["id"]
    assert client.post(f"/v1/jobs/{job_id}:cancel").status_code == 401
    cancel = client.post(f"/v1/jobs/{job_id}:cancel", headers={"Authorization": "Bearer writer-1"})
    assert cancel.status_code == 202

    closed = _client(
        scratch_settings, api_tokens="writer-1", read_tokens="reader", protect_reads=True
    )
    assert closed.get("/healthz").status_code == 200
    assert closed.get(f"/v1/jobs/{job_id}").status_code == 401
    ok = closed.get(f"/v1/jobs/{job_id}", headers={"Authorization": "Bearer reader"})
    assert ok.status_code == 200
    assert ok.json()["state"] == "cancelled"


def test_cors_off_by_default(scratch_settings: Settings) -> None:
    preflight = {"Origin": "https://elsewhere.example", "Access-Control-Request-Method": "POST"}
    plain = _client(scratch_settings)
    response = plain.options("/v1/jobs", headers=preflight)
    assert "access-control-allow-origin" not in response.headers
    allowed = _client(scratch_settings, cors_origins="https://elsewhere.example")
    response = allowed.options("/v1/jobs", headers=preflight)
    assert response.headers["access-control-allow-origin"] == "https://elsewhere.example"


def test_database_unreachable_is_503_with_retry_after(scratch_settings: Settings) -> None:
    client = _client(scratch_settings, database_url="postgresql+psycopg://armopt@127.0.0.1:9/none")
    for method, path, body in (
        ("GET", "/v1/jobs", None),
        ("GET", "/v1/jobs/some-id", None),
        ("POST", "/v1/jobs", {**FAST_SPEC, "label": "db down"}),
        ("GET", "/metrics", None),
    ):
        response = client.request(method, path, json=body)
        assert response.status_code == 503, (path, response.text)
        assert response.headers["content-type"] == PROBLEM
        assert response.headers["retry-after"] == str(scratch_settings.retry_after)
        assert response.json()["type"].endswith("database-unavailable")


@pytest.fixture()
def postgres_settings(tmp_path: Path) -> Iterator[Settings]:
    """Settings on a migrated scratch database of the PostgreSQL server (a server to lose).

    Only the production backend has one: ``.ci/run`` sets ``ARMOPT_TEST_DATABASE_URL``, so CI
    always runs these tests; a local run on the embedded backend alone skips them.
    """
    if "production" not in backends():
        pytest.skip("needs PostgreSQL: set ARMOPT_TEST_DATABASE_URL and ARMOPT_TEST_BROKER_URL")
    backend = make_backend("production", tmp_path)
    try:
        settings = make_settings(backend, tmp_path)
        migrate(settings.database_url)
        yield settings
    finally:
        backend.close()


@pytest.fixture()
def database_proxy(postgres_settings: Settings) -> Iterator[tuple[TcpProxy, str]]:
    """A cuttable TCP proxy to the PostgreSQL server, and the database URL through it."""
    url = make_url(postgres_settings.database_url)
    proxy = TcpProxy(url.host or "127.0.0.1", url.port or 5432)
    try:
        yield proxy, url.set(host="127.0.0.1", port=proxy.port).render_as_string(False)
    finally:
        proxy.close()


def _assert_database_down(response: Any, settings: Settings) -> None:
    assert response.status_code == 503, response.text
    assert response.headers["content-type"] == PROBLEM
    assert response.headers["retry-after"] == str(settings.retry_after)
    assert response.json()["type"].endswith("database-unavailable")


def test_api_recovers_by_itself_when_the_database_comes_back(
    postgres_settings: Settings, database_proxy: tuple[TcpProxy, str]
) -> None:
    proxy, url = database_proxy
    client = _client(postgres_settings, database_url=url)
    before = client.post("/v1/jobs", json={**FAST_SPEC, "label": "before the outage"})
    assert before.status_code == 202, before.text
    job_id = before.json()["id"]

    proxy.cut()  # every pooled connection is dropped, new ones are refused
    for method, path, body in (
        ("GET", f"/v1/jobs/{job_id}", None),
        ("POST", "/v1/jobs", {**FAST_SPEC, "label": "during the outage"}),
        ("GET", "/v1/jobs", None),
    ):
        _assert_database_down(client.request(method, path, json=body), postgres_settings)
    ready = client.get("/readyz")
    assert ready.status_code == 503
    assert ready.json()["checks"]["database"].startswith("error")

    proxy.restore()  # the same application, not restarted
    again = client.get(f"/v1/jobs/{job_id}")
    assert again.status_code == 200, again.text
    assert again.json()["state"] == "queued"
    after = client.post("/v1/jobs", json={**FAST_SPEC, "label": "after the outage"})
    assert after.status_code == 202, after.text
    labels = [j["label"] for j in client.get("/v1/jobs").json()["items"]]
    assert labels == ["after the outage", "before the outage"], "nothing lost, nothing extra"
    assert client.get("/readyz").status_code == 200


@pytest.mark.slow
def test_a_solve_survives_a_database_outage_in_its_worker(
    postgres_settings: Settings, database_proxy: tuple[TcpProxy, str], tmp_path: Path
) -> None:
    proxy, url = database_proxy
    through_proxy = postgres_settings.model_copy(update={"database_url": url})
    log = tmp_path / "worker.log"
    worker = Worker.start(settings_env(through_proxy), log)
    try:
        client = _client(postgres_settings)  # the API keeps its own path to the database
        job_id = client.post(
            "/v1/jobs", json={**MEDIUM_SPEC, "label": "outage mid-solve", "fresh": True}
        ).json()["id"]
        _wait_for(client, job_id, ("running",))
        proxy.cut()
        # The solve ends during the outage: its worker keeps retrying to store it, for longer
        # than the heartbeat timeout, so that every heartbeat looks stale when the database
        # is back (the worker's own reaper must not re-queue the job then).
        deadline = time.monotonic() + 60
        while b"database unavailable" not in log.read_bytes():
            assert time.monotonic() < deadline, log.read_text()[-3000:]
            time.sleep(0.05)
        time.sleep(postgres_settings.heartbeat_timeout + 1)
        proxy.restore()
        job = _wait_for(client, job_id, TERMINAL)
        assert job["state"] == "succeeded", job
        assert job["attempts"] == 1, "the finished solve was stored, not run again"
        document = client.get(f"/v1/jobs/{job_id}/result").json()
        assert document["stages"]["shooting"]["emax_flow"] < 1e-6
        assert b"heartbeat of job" in log.read_bytes(), "the heartbeats failed meanwhile"
        assert worker.process.poll() is None
    finally:
        worker.kill()


def _wait_for(
    client: TestClient, job_id: str, states: tuple[str, ...], timeout: float = 90.0
) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while (job := client.get(f"/v1/jobs/{job_id}").json())["state"] not in states:
        assert time.monotonic() < deadline, job
        time.sleep(0.05)
    return job


def test_an_unreachable_broker_leaves_the_job_to_the_reaper(scratch_settings: Settings) -> None:
    client = _client(scratch_settings, broker_url="redis://127.0.0.1:9/0")
    started = time.monotonic()
    response = client.post("/v1/jobs", json={**FAST_SPEC, "label": "broker down"})
    assert response.status_code == 202, response.text
    assert time.monotonic() - started < 2, "a submission does not hang on a broker that is down"
    job_id = response.json()["id"]
    with session_scope(scratch_settings.database_url) as session:
        job = session.get(Job, job_id)
        assert job is not None and job.state == "queued"
        assert job.enqueued_at is None, "not published: the reaper's to publish"
        session.execute(
            update(Job).where(Job.id == job_id).values(created_at=utcnow() - timedelta(hours=1))
        )
    with session_scope(scratch_settings.database_url) as session:
        assert jobs.reap(session, scratch_settings) == [job_id]


def test_a_submission_is_published_off_the_request_path(scratch_settings: Settings) -> None:
    client = _client(scratch_settings)
    response = client.post("/v1/jobs", json={**FAST_SPEC, "label": "published"})
    assert response.status_code == 202
    deadline = time.monotonic() + 30
    while True:  # the publisher thread publishes and records it
        with session_scope(scratch_settings.database_url) as session:
            job = session.get(Job, response.json()["id"])
            assert job is not None
            if job.enqueued_at is not None:
                break
        assert time.monotonic() < deadline, "never published"
        time.sleep(0.05)
    assert job.enqueued_at >= job.created_at


def _queued_job(settings: Settings, label: str, **spec_changes: Any) -> str:
    spec = ProblemSpec.model_validate({**FAST_SPEC, "label": label, **spec_changes})
    with session_scope(settings.database_url) as session:
        job, _ = jobs.submit(session, spec, fresh=True)
    return job.id


def test_messages_lost_by_the_broker_are_published_again(stack: Stack) -> None:
    # A job the broker "lost": published (enqueued_at set) long ago, no message anywhere.
    job_id = _queued_job(stack.settings, "lost message")
    with session_scope(stack.settings.database_url) as session:
        session.execute(
            update(Job).where(Job.id == job_id).values(enqueued_at=utcnow() - timedelta(hours=1))
        )
    settings = stack.settings.model_copy(update={"requeue_after": 1.0})
    published = tasks.republish_lost(stack.client.app.state.celery, settings)
    assert job_id in published
    done = stack.wait(job_id, timeout=60)
    assert done["state"] == "succeeded", done
    assert done["attempts"] == 1


def _run_with(monkeypatch: pytest.MonkeyPatch, settings: Settings, outcome: Any) -> dict[str, Any]:
    def fake_solve(spec: Any, control: Any = None, **_: Any) -> dict[str, Any]:
        control.report(stage="shooting", order=6, iteration=3, residual=float("nan"))
        if isinstance(outcome, BaseException):
            raise outcome
        return outcome

    monkeypatch.setattr(solver, "solve_spec", fake_solve)
    job_id = _queued_job(settings, f"fails {type(outcome).__name__}")
    tasks.run_job(settings, job_id, "test")
    client = TestClient(create_app(settings))
    return client.get(f"/v1/jobs/{job_id}").json() | {"_client": client}


def test_solver_failures_end_failed_with_reason_and_residuals(
    scratch_settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a real document, turned into a diverged solve with non-finite figures
    solved = solver.solve_spec(FAST_SPEC)
    assert solved.stages.shooting is not None
    shooting = solved.stages.shooting.model_copy(
        update={"defect": float("nan"), "iterations": 7, "status": "diverged"}
    )
    trajectory = solved.trajectory.model_copy(update={"q": [[float("nan"), 0.0]], "t": [0.0]})
    diverged = solved.model_copy(
        update={
            "success": False,
            "status": "diverged",
            "message": "not converged: the Newton iteration diverged",
            "cost": float("nan"),
            "emax": float("inf"),
            "stages": solved.stages.model_copy(update={"shooting": shooting}),
            "trajectory": trajectory,
        }
    )
    job = _run_with(monkeypatch, scratch_settings, diverged)
    assert job["state"] == "failed"
    assert job["error"].startswith("diverged: not converged")
    assert job["result"]["success"] is False and job["result"]["cost"] is None
    result = job["_client"].get(f"/v1/jobs/{job['id']}/result")
    assert result.status_code == 200
    stage = result.json()["stages"]["shooting"]
    assert (stage["defect"], stage["iterations"], stage["status"]) == (None, 7, "diverged")
    assert result.json()["trajectory"]["q"] == [[None, 0.0]]

    job = _run_with(monkeypatch, scratch_settings, FloatingPointError("overflow in exp"))
    assert job["state"] == "failed"
    assert job["error"].startswith("numerical failure: overflow or division by zero")
    assert "FloatingPointError" not in job["error"], "no exception text for users"
    assert "iteration=3" in job["error"]
    assert job["progress"]["iteration"] == 3 and job["progress"]["residual"] is None

    job = _run_with(monkeypatch, scratch_settings, SoftTimeLimitExceeded())
    assert job["state"] == "failed"
    assert job["error"].startswith(f"time limit of {scratch_settings.soft_time_limit:g} s")


@pytest.mark.slow
def test_time_limit_fails_the_job_and_the_worker_lives_on(
    scratch_settings: Settings, tmp_path: Any
) -> None:
    settings = scratch_settings.model_copy(update={"soft_time_limit": 1.0, "time_limit": 4.0})
    worker = Worker.start(settings_env(settings), tmp_path / "worker.log")
    try:
        client = TestClient(create_app(settings))
        slow = client.post("/v1/jobs", json={**SLOW_SPEC, "label": "too slow", "fresh": True})
        fast = client.post("/v1/jobs", json={**FAST_SPEC, "label": "after", "fresh": True})
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            states = [client.get(f"/v1/jobs/{r.json()['id']}").json() for r in (slow, fast)]
            if all(s["state"] in ("succeeded", "failed") for s in states):
                break
            time.sleep(0.2)
        assert states[0]["state"] == "failed", states[0]
        assert states[0]["error"].startswith("time limit of 1 s exceeded")
        assert states[0]["progress"], "the last progress (with its residual) is kept"
        assert states[1]["state"] == "succeeded", states[1]
        assert worker.process.poll() is None
    finally:
        worker.kill()


def test_metrics_in_prometheus_text_format(stack: Stack) -> None:
    job = stack.submit({**FAST_SPEC, "label": "metrics", "fresh": True})
    stack.wait(job["id"])
    response = stack.client.get("/metrics")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/plain")
    text = response.text
    for state in ("queued", "running", "succeeded", "failed", "cancelled"):
        assert f'armopt_jobs{{state="{state}"}}' in text
    assert 'armopt_solve_seconds_bucket{le="+Inf",state="succeeded"}' in text
    assert "armopt_solve_seconds_count" in text and "armopt_solve_seconds_sum" in text
    assert "armopt_queue_depth" in text and "armopt_broker_queue_messages" in text
