"""Every attack on the API is a 4xx (never a 500), on both backends."""

from __future__ import annotations

import base64
import copy
import json
import math
import signal
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from datetime import timedelta
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select, text, update
from sqlalchemy.exc import DBAPIError

import solver
from service.api import create_app
from service.core.config import Settings
from service.core.db import get_engine, session_scope, unreachable
from service.core.tables import Feature, Job, JobState, utcnow
from service.domain import jobs
from solver.contract.spec import ProblemSpec
from tests.service.conftest import (
    FAST_SPEC,
    MEDIUM_SPEC,
    SLOW_SPEC,
    Stack,
    Worker,
    settings_env,
)
from tests.service.live_server import HungListener, serve

PROBLEM = "application/problem+json"


def _spec(label: str, **changes: Any) -> dict[str, Any]:
    return {**copy.deepcopy(FAST_SPEC), "label": label, **changes}


def _cursor(value: Any) -> str:
    return base64.urlsafe_b64encode(json.dumps(value).encode()).decode().rstrip("=")


def _fields(response: Any) -> set[str]:
    return {error["field"] for error in response.json().get("errors", [])}


@pytest.mark.parametrize(
    ("method", "url", "body", "status", "field"),
    [
        ("POST", "/v1/jobs", _spec("a\u0000b"), 422, "label"),
        ("GET", "/v1/jobs?label=%00", None, 422, "label"),
        ("GET", "/v1/jobs?model=%00", None, 422, "model"),
        ("GET", "/v1/jobs?cost=x%00y", None, 422, "cost"),
        ("GET", "/v1/jobs/%00", None, 404, None),
        ("GET", "/v1/jobs/%00/result", None, 404, None),
        ("GET", "/v1/jobs/%00/trajectory.csv", None, 404, None),
        ("POST", "/v1/jobs/%00:cancel", None, 404, None),
        ("GET", "/v1/sweeps/%00", None, 404, None),
        ("POST", "/v1/search", {"job_id": "\u0000"}, 422, "job_id"),
        (
            "POST",
            "/v1/search",
            {"vector": [0.0], "signature": "s", "label": "\u0000"},
            422,
            "label",
        ),
        (
            "POST",
            "/v1/search",
            {"vector": [0.0], "signature": "s", "model": "x\u0000"},
            422,
            "model",
        ),
        ("POST", "/v1/search", {"vector": [0.0], "signature": "\u0000"}, 422, "signature"),
        (
            "POST",
            "/v1/sweeps",
            {"base": _spec("b\u0000"), "parameters": [{"path": "duration", "values": [1.0]}]},
            422,
            "base.label",
        ),
        (
            "POST",
            "/v1/sweeps",
            {
                "base": _spec("b"),
                "parameters": [{"path": "duration", "values": [1.0], "names": ["\u0000"]}],
            },
            422,
            "parameters[0].names[0]",
        ),
        (
            "POST",
            "/v1/sweeps",
            {
                "base": _spec("b"),
                "label": "\u0000",
                "parameters": [{"path": "duration", "values": [1.0]}],
            },
            422,
            "label",
        ),
    ],
)
def test_nul_is_rejected_at_the_edge(
    stack: Stack, method: str, url: str, body: Any, status: int, field: str | None
) -> None:
    response = stack.client.request(method, url, json=body)
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == PROBLEM
    if field is not None:
        assert field in _fields(response), response.json()


@pytest.mark.parametrize(
    "cursor",
    [
        _cursor(["2020-01-01", "x"]),  # naive datetime
        _cursor(["0001-01-01T00:00:00+14:00", "x"]),  # underflows in UTC
        _cursor(["9999-12-31T23:59:59-14:00", "x"]),  # overflows in UTC
        _cursor(["2020-01-01T00:00:00+00:00"]),
        _cursor({"a": 1}),
        _cursor(["2020-01-01T00:00:00+00:00", ["x"]]),
        base64.urlsafe_b64encode(b"[" * 2000 + b"]" * 2000).decode(),
        "not base64 at all!",
        "%00",
    ],
)
def test_invalid_cursor_is_400(stack: Stack, cursor: str) -> None:
    response = stack.client.get("/v1/jobs", params={"cursor": cursor})
    assert response.status_code == 400, response.text
    assert response.headers["content-type"] == PROBLEM
    assert response.json()["detail"].startswith("invalid cursor")


def _raw(stack: Stack, url: str, text: str) -> Any:
    return stack.client.post(url, content=text, headers={"Content-Type": "application/json"})


SWEEP_PARAMETERS = '[{"path": "duration", "values": [1.0, 1.1]}]'
TRAJECTORY = '"t": [0, 0.25, 0.5, 0.75, 1], "values": [[0, 0.1, 0.2, 0.3, 0.4]]'
VECTOR_QUERY = '"signature": "jacobi/m3/N0/n2/v1", "vector": [0.1, 0.2]'


@pytest.mark.parametrize(
    ("url", "text", "field"),
    [
        # non-finite numbers (Python's json reads NaN, Infinity and 1e400 = inf)
        (
            "/v1/sweeps",
            '{"base": {"label": NaN}, "parameters": ' + SWEEP_PARAMETERS + "}",
            "base.label",
        ),
        (
            "/v1/sweeps",
            '{"base": {}, "parameters": [{"path": "label", "values": [NaN]}]}',
            "parameters[0].values[0]",
        ),
        (
            "/v1/sweeps",
            '{"base": {"label": "' + "x" * 201 + '"}, "parameters": ' + SWEEP_PARAMETERS + "}",
            None,
        ),
        ("/v1/sweeps", '{"base": {"label": 5}, "parameters": ' + SWEEP_PARAMETERS + "}", None),
        ("/v1/search", "{" + VECTOR_QUERY.replace("0.1", "NaN") + "}", "vector[0]"),
        ("/v1/search", "{" + VECTOR_QUERY.replace("0.2", "-Infinity") + "}", "vector[1]"),
        ("/v1/search", "{" + VECTOR_QUERY.replace("0.2", "1e308") + "}", "vector[1]"),
        (
            "/v1/search",
            "{" + VECTOR_QUERY + ', "boundary": {"start": [NaN, 0]}}',
            "boundary.start[0]",
        ),
        (
            "/v1/search",
            "{" + VECTOR_QUERY + ', "boundary": {"end": [' + ", ".join(["0"] * 101) + "]}}",
            "boundary.end",
        ),
        (
            "/v1/search",
            '{"coefficients": {"signature": "jacobi/m3/N1/n2/v1", "values": [[1, 2, 3], [4]]}}',
            "coefficients.values",
        ),
        (
            "/v1/projections",
            '{"trajectory": {' + TRAJECTORY + ', "duration": 1e308}}',
            "trajectory.duration",
        ),
        (
            "/v1/projections",
            '{"trajectory": {"t": [0, 0.25, 0.5, 0.75, 1], '
            '"values": [[0, 1e308, -1e308, 1e308, 0]]}}',
            "trajectory.values[0][1]",
        ),
        (
            "/v1/projections",
            '{"trajectory": {' + TRAJECTORY + ', "start_derivatives": [[NaN], [0]]}}',
            "trajectory.start_derivatives[0][0]",
        ),
        (
            "/v1/projections",
            '{"hand_path": {"x": [0, 1e400, 2], "y": [0, 1, 2]}}',
            "hand_path.x[1]",
        ),
        # strict types: no strings or booleans for numbers, no strings for booleans
        ("/v1/jobs", json.dumps(_spec("strict", duration="1.0")), "duration"),
        ("/v1/jobs", json.dumps(_spec("strict", duration=True)), "duration"),
        ("/v1/jobs", json.dumps(_spec("strict", fresh="yes")), "fresh"),
        ("/v1/search", '{"k": "5", ' + VECTOR_QUERY + "}", "k"),
    ],
)
def test_non_finite_huge_and_loose_values_are_422(
    stack: Stack, url: str, text: str, field: str | None
) -> None:
    response = _raw(stack, url, text)
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == PROBLEM
    if field is not None:
        assert field in _fields(response), response.json()


@pytest.mark.parametrize("limit", ["5.0", " 5", "+5", "5_0", "1e1", "NaN", "true", ""])
def test_numeric_query_parameters_are_strict(stack: Stack, limit: str) -> None:
    response = stack.client.get("/v1/jobs", params={"limit": limit})
    assert response.status_code == 422, response.text
    assert "query.limit" in _fields(response)
    assert stack.client.get("/v1/jobs", params={"limit": "5"}).status_code == 200


def test_a_tiny_duration_projection_is_422_not_nulls(stack: Stack) -> None:
    response = _raw(
        stack,
        "/v1/projections",
        '{"trajectory": {' + TRAJECTORY + ', "duration": 1e-300, "order": 4}}',
    )
    assert response.status_code == 422, response.text
    assert response.json()["field"] == "trajectory"


def test_strict_mode_still_takes_integers_for_floats_and_every_example() -> None:
    from pydantic import TypeAdapter

    from service.api.schemas.jobs import JobRequest
    from service.core.config import ROOT

    adapter = TypeAdapter(JobRequest)
    examples = sorted((ROOT / "examples").glob("*.json"))
    assert len(examples) >= 30
    for path in examples:
        adapter.validate_json(path.read_text(), strict=True)
    spec = adapter.validate_json(json.dumps(_spec("ints", duration=1)), strict=True)
    assert spec.duration == 1.0 and isinstance(spec.duration, float)


def test_integer_json_numbers_are_accepted_for_float_fields(stack: Stack) -> None:
    response = stack.client.post(
        "/v1/projections",
        json={"trajectory": {"t": [0, 1, 2, 3, 4], "values": [[0, 1, 2, 3, 4]], "order": 1}},
    )
    assert response.status_code == 200, response.text
    # q(t) = t on [0, 4] is exactly the boundary polynomial: the remainder is zero.
    assert response.json()["rms_residual"] < 1e-9


def test_link_keeps_every_filter(stack: Stack) -> None:
    label = f"link-{stack.name}"
    for _ in range(3):
        stack.wait(stack.submit(_spec(label))["id"])
    response = stack.client.get(
        "/v1/jobs",
        params={
            "state": "succeeded",
            "label": label,
            "model": "planar2",
            "cost": "msd",
            "limit": 2,
        },
    )
    link = response.headers["link"]
    assert link.endswith('>; rel="next"')
    target = link[1 : link.index(">")]
    for part in (
        "state=succeeded",
        f"label={label}",
        "model=planar2",
        "cost=msd",
        "limit=2",
        "cursor=",
    ):
        assert part in target, target
    rest = stack.client.get(target).json()["items"]
    assert len(rest) == 1 and rest[0]["label"] == label and rest[0]["state"] == "succeeded"


def test_unknown_actions_are_404(stack: Stack) -> None:
    job = stack.submit(_spec("actions"))
    for action in ("CANCEL", "cancel2", "retry"):
        response = stack.client.post(f"/v1/jobs/{job['id']}:{action}")
        assert response.status_code == 404, (action, response.text)
        assert response.headers["content-type"] == PROBLEM


def test_security_headers_on_every_response(stack: Stack) -> None:
    for method, url in [
        ("GET", "/healthz"),
        ("GET", "/v1/jobs/nope"),
        ("GET", "/openapi.json"),
        ("POST", "/v1/jobs"),
    ]:
        headers = stack.client.request(method, url).headers
        assert headers["x-content-type-options"] == "nosniff", url
        assert headers["x-frame-options"] == "DENY"
        assert "frame-ancestors 'none'" in headers["content-security-policy"]
        assert headers["referrer-policy"] == "no-referrer"


@pytest.fixture()
def hung_broker() -> Iterator[HungListener]:
    listener = HungListener()
    try:
        yield listener
    finally:
        listener.close()


@pytest.mark.slow
def test_a_hung_broker_never_blocks_a_request(
    stack: Stack, scratch_settings: Settings, hung_broker: HungListener
) -> None:
    # A database that no worker watches: the jobs stay unpublished.
    settings = scratch_settings.model_copy(
        update={"broker_url": f"redis://127.0.0.1:{hung_broker.port}/0"}
    )
    app = create_app(settings)
    with serve(app) as url, httpx.Client(base_url=url, timeout=30) as client:
        label = f"hung broker {stack.name}"
        seconds = []
        for i in range(5):
            started = time.monotonic()
            response = client.post("/v1/jobs", json=_spec(label, duration=1.0 + i / 100))
            seconds.append(time.monotonic() - started)
            assert response.status_code == 202, response.text
        assert sorted(seconds)[2] < 0.5, seconds

        # 16 submissions at once (as many as the route handlers' limiter): none waits for
        # the broker, and the liveness probe does not wait for them.
        def submit(i: int) -> int:
            spec = _spec(label, duration=1.1 + i / 100)
            return client.post("/v1/jobs", json=spec).status_code

        with ThreadPoolExecutor(16) as pool:
            pending = [pool.submit(submit, i) for i in range(16)]
            probes = []
            for _ in range(5):
                started = time.monotonic()
                assert client.get("/healthz").status_code == 200
                probes.append(time.monotonic() - started)
            assert [f.result() for f in pending] == [202] * 16
        assert min(probes) < 0.05, probes

        # A 400-point sweep: stored in one transaction, published in bulk, off the request.
        started = time.monotonic()
        response = client.post(
            "/v1/sweeps",
            json={
                "base": _spec(f"{label} sweep"),
                "parameters": [
                    {"path": "duration", "values": [1.0 + i / 1000 for i in range(400)]}
                ],
            },
        )
        sweep_seconds = time.monotonic() - started
        assert response.status_code == 202, response.text
        assert response.json()["total"] == 400
        # 0.4 s on a quiet machine (the bound is 2 s); 5 s here because the machine
        # is shared: a publish per point against this broker would take minutes.
        assert sweep_seconds < 5.0, sweep_seconds
        print(f"{stack.name}: submissions {seconds}, healthz {probes}, sweep {sweep_seconds:.2f} s")
        assert hung_broker.connections >= 1, "the publisher did try the broker"
    with session_scope(settings.database_url) as session:
        unpublished = session.scalar(
            select(func.count())
            .select_from(Job)
            .where(Job.label.startswith(label), Job.enqueued_at.is_(None))
        )
    assert unpublished == 5 + 16 + 400, "nothing was published: the reaper will publish them"


def test_an_api_error_keeps_the_connection_open(stack: Stack) -> None:
    app = create_app(stack.settings)

    @app.get("/boom", include_in_schema=False)
    def boom() -> None:
        raise RuntimeError("a bug")

    with serve(app) as url, httpx.Client(base_url=url, timeout=30) as client:
        for _ in range(3):
            response = client.get("/boom")
            assert response.status_code == 500
            assert response.headers["content-type"] == PROBLEM
            assert "a bug" not in response.text
            assert response.headers.get("connection") != "close"
        # The same keep-alive connection still answers (no "connection reset").
        assert client.get("/healthz").status_code == 200
        assert client.get("/v1/jobs/%00").status_code == 404
        assert client.get("/v1/jobs", params={"label": "\u0000"}).status_code == 422
        assert client.get("/healthz").status_code == 200


def _no_constant(name: str) -> None:
    raise AssertionError(f"{name} in a JSON document")


def _diverging(kind: str) -> dict[str, Any]:
    spec = _spec(f"diverges by {kind}", fresh=True)
    if kind == "end":
        spec["boundary"]["end"]["q"] = [1e150, -1e150]
    elif kind == "duration":
        spec["duration"] = 1e-300
    else:
        spec["cost"] = {"type": "msd", "m": 3}
        spec["boundary"]["start"]["dq"] = [1e300, -1e300]
    return spec


def test_a_start_velocity_too_large_to_evaluate_is_refused(stack: Stack) -> None:
    """dq = +-1e300 makes the cost's Hessian overflow at the start: a 422 before queueing."""
    response = stack.client.post("/v1/jobs", json=_diverging("start-velocity"))
    assert response.status_code == 422, response.text
    assert response.json()["detail"].startswith("boundary.start: d^2F/d(q^(3))^2 is not finite")


@pytest.mark.parametrize("kind", ["end", "duration"])
def test_a_diverged_solve_keeps_its_result_and_reason(stack: Stack, kind: str) -> None:
    job = stack.wait(stack.submit(_diverging(kind))["id"])
    assert job["state"] == "failed", job
    status, message = job["result"]["status"], job["result"]["message"]
    assert job["error"] == f"{status}: {message}"
    assert status != "internal" and "Error" not in job["error"], job["error"]
    document = stack.client.get(f"/v1/jobs/{job['id']}/result")
    assert document.status_code == 200
    assert document.json()["success"] is False and document.json()["status"] == status
    json.loads(document.text, parse_constant=_no_constant)  # non-finite numbers are null
    with session_scope(stack.settings.database_url) as session:
        count = session.scalar(
            select(func.count()).select_from(Feature).where(Feature.job_id == job["id"])
        )
        stored = session.scalar(select(Feature.vector).where(Feature.job_id == job["id"]))
    assert count == 0 or all(math.isfinite(v) for v in stored), "no non-finite feature"


def test_docs_follow_protect_reads(scratch_settings: Settings) -> None:
    open_reads = TestClient(
        create_app(
            scratch_settings.model_copy(update={"api_tokens": "writer", "read_tokens": "reader"})
        )
    )
    for path in ("/docs", "/redoc", "/openapi.json"):
        assert open_reads.get(path).status_code == 200, path
    closed = TestClient(
        create_app(
            scratch_settings.model_copy(
                update={"api_tokens": "writer", "read_tokens": "reader", "protect_reads": True}
            )
        )
    )
    for path in ("/docs", "/redoc", "/openapi.json"):
        response = closed.get(path)
        assert response.status_code == 401, path
        assert response.headers["content-type"] == PROBLEM
        assert response.headers["www-authenticate"].startswith("Bearer")
        assert closed.get(path, headers={"Authorization": "Bearer nope"}).status_code == 401
        for token in ("reader", "writer"):
            allowed = closed.get(path, headers={"Authorization": f"Bearer {token}"})
            assert allowed.status_code == 200, (path, token)
    assert closed.get("/healthz").status_code == 200


def test_a_refused_cors_preflight_is_a_problem(scratch_settings: Settings) -> None:
    client = TestClient(
        create_app(
            scratch_settings.model_copy(update={"cors_origins": "https://dashboard.example"})
        )
    )
    response = client.options(
        "/v1/jobs",
        headers={"Origin": "https://elsewhere.example", "Access-Control-Request-Method": "POST"},
    )
    assert response.status_code == 400
    assert response.headers["content-type"] == PROBLEM
    problem = response.json()
    assert problem["status"] == 400 and "origin" in problem["detail"].lower()
    allowed = client.options(
        "/v1/jobs",
        headers={"Origin": "https://dashboard.example", "Access-Control-Request-Method": "POST"},
    )
    assert allowed.status_code == 200
    assert allowed.headers["access-control-allow-origin"] == "https://dashboard.example"


def test_readyz_503_is_a_problem_with_retry_after(scratch_settings: Settings) -> None:
    client = TestClient(
        create_app(scratch_settings.model_copy(update={"broker_url": "redis://127.0.0.1:9/0"}))
    )
    response = client.get("/readyz")
    assert response.status_code == 503
    assert response.headers["content-type"] == PROBLEM
    assert response.headers["retry-after"] == str(scratch_settings.retry_after)
    assert response.json()["checks"]["database"] == "ok"
    assert response.json()["checks"]["broker"].startswith("error")


def test_database_errors_are_classified(stack: Stack) -> None:
    engine = get_engine(stack.settings.database_url)
    statement = (
        "SELECT cube(array_fill(0::float8, ARRAY[101]))"  # cube's limit: 100 dimensions
        if stack.name == "production"
        else "SELECT * FROM no_such_table"
    )
    with pytest.raises(DBAPIError) as caught, engine.connect() as connection:
        connection.execute(text(statement))
    assert not unreachable(caught.value), "an input or statement error is not an outage"
    down = "postgresql+psycopg://armopt@127.0.0.1:9/none"
    with pytest.raises(DBAPIError) as caught:
        get_engine(down).connect()
    assert unreachable(caught.value)


def _wait_state(
    client: TestClient, job_id: str, states: tuple[str, ...], timeout: float = 120.0
) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while (job := client.get(f"/v1/jobs/{job_id}").json())["state"] not in states:
        assert time.monotonic() < deadline, job
        time.sleep(0.05)
    return job


def _sigterm_mid_solve(
    settings: Settings, log: Any, spec: dict[str, Any]
) -> tuple[dict[str, Any], float, str]:
    """Run ``spec`` on a worker, SIGTERM the worker once the job runs, wait for it to exit;
    returns the job after the exit, the seconds from the signal to the exit, the log."""
    client = TestClient(create_app(settings))
    worker = Worker.start(settings_env(settings), log)
    try:
        job_id = client.post("/v1/jobs", json={**spec, "fresh": True}).json()["id"]
        _wait_state(client, job_id, ("running",))
        started = time.monotonic()
        worker.process.send_signal(signal.SIGTERM)
        worker.process.wait(120)
        seconds = time.monotonic() - started
    finally:
        worker.kill()
    return client.get(f"/v1/jobs/{job_id}").json(), seconds, log.read_text()


@pytest.mark.slow
def test_sigterm_honours_the_shutdown_timeout(scratch_settings: Settings, tmp_path: Any) -> None:
    settings = scratch_settings.model_copy(update={"shutdown_timeout": 1.0})
    job, seconds, log = _sigterm_mid_solve(
        settings, tmp_path / "worker.log", {**SLOW_SPEC, "label": "sigterm"}
    )
    # The timeout, a heartbeat interval (0.2 s), an iteration check and Celery's own
    # shutdown; the state shows that the solve did not run to its end.
    assert seconds < settings.shutdown_timeout + 15, (seconds, log[-3000:])
    assert "re-queued" in log
    assert job["state"] == "queued" and job["attempts"] == 0, job
    assert job["result"] is None
    # Left for the reaper of the next worker, which publishes it at once (it is old enough).
    with session_scope(settings.database_url) as session:
        assert session.get(Job, job["id"]).enqueued_at is None
        assert job["id"] in jobs.reap(session, settings)


@pytest.mark.slow
def test_sigterm_lets_a_solve_that_ends_in_time_finish(
    scratch_settings: Settings, tmp_path: Any
) -> None:
    settings = scratch_settings.model_copy(update={"shutdown_timeout": 60.0})
    job, _, _ = _sigterm_mid_solve(
        settings, tmp_path / "worker.log", {**MEDIUM_SPEC, "label": "sigterm in time"}
    )
    assert job["state"] == "succeeded" and job["attempts"] == 1, job


def test_concurrent_identical_submissions_solve_once(stack: Stack) -> None:
    spec = _spec("twenty at once", duration=1.2345)
    # Two API "processes" (apps) on the same database, ten submissions each, all at once.
    with serve(create_app(stack.settings)) as one, serve(create_app(stack.settings)) as two:

        def submit(i: int) -> dict[str, Any]:
            url = (one, two)[i % 2]
            response = httpx.post(f"{url}/v1/jobs", json={**spec, "label": f"twin {i}"}, timeout=60)
            assert response.status_code == 202, response.text
            return response.json()

        with ThreadPoolExecutor(20) as pool:
            submitted = list(pool.map(submit, range(20)))
    ids = [job["id"] for job in submitted]
    assert len(set(ids)) == 20, "each submission is its own job"
    done = [stack.wait(job_id) for job_id in ids]
    assert {job["state"] for job in done} == {"succeeded"}
    assert {job["label"] for job in done} == {f"twin {i}" for i in range(20)}
    assert len({job["result"]["id"] for job in done}) == 1, "one solve, one result"
    assert sum(not job["result"]["reused"] for job in done) == 1
    # Only one job ever reached a worker (the others followed its solve, never claimed).
    assert sorted(job["attempts"] for job in done) == [0] * 19 + [1]
    with session_scope(stack.settings.database_url) as session:
        result_id = done[0]["result"]["id"]
        features = session.scalar(
            select(func.count())
            .select_from(Feature)
            .where(Feature.result_id == result_id, Feature.kind == "joint")
        )
        claims = session.scalar(
            select(func.count())
            .select_from(Job)
            .where(Job.solve_claim.is_not(None), Job.id.in_(ids))
        )
    assert features == 1 and claims == 0
    hits = stack.client.post("/v1/search", json={"job_id": ids[0], "k": 5}).json()["items"]
    assert all(hit["distance"] > 0 for hit in hits), "the movement is not found twice"


def test_a_leader_ending_while_a_follower_commits_still_settles_it(
    scratch_settings: Settings,
) -> None:
    """The race of the concurrent submissions: a follower looks up the solve, the leader ends
    before the follower commits. The leader's end waits for that commit (its row is locked
    by the look-up) and then settles the follower, which never becomes an ordinary job."""
    spec = ProblemSpec.model_validate(_spec("leader ends meanwhile"))
    url = scratch_settings.database_url
    with session_scope(url) as session:
        leader, _ = jobs.submit(session, spec)
    with session_scope(url) as session:
        claim = jobs.claim(session, leader.id, "w")
    assert claim is not None
    document = solver.solve_spec(FAST_SPEC)

    def finish() -> float:
        with session_scope(url) as session:
            assert jobs.finish(session, claim, document) is JobState.succeeded
        return time.monotonic()

    with ThreadPoolExecutor(1) as pool, session_scope(url) as session:
        follower, queued = jobs.submit(session, spec)
        assert follower.follows == leader.id and not queued
        ended = pool.submit(finish)
        time.sleep(0.5)  # the leader's end is under way, blocked until this commit
        assert not ended.done()
        committed = time.monotonic()
    assert ended.result() >= committed
    with session_scope(url) as session:
        after = session.get(Job, follower.id)
        assert (after.state, after.follows, after.attempts) == ("succeeded", None, 0)
        assert after.result_id == session.get(Job, leader.id).result_id


@pytest.mark.parametrize("ending", ["fails", "cancelled while queued", "succeeds"])
def test_followers_take_the_result_or_are_released(scratch_settings: Settings, ending: str) -> None:
    spec = ProblemSpec.model_validate(_spec(f"leader {ending}"))
    url = scratch_settings.database_url
    with session_scope(url) as session:
        leader, leader_queued = jobs.submit(session, spec)
        follower, follower_queued = jobs.submit(session, spec)
    assert (leader_queued, follower_queued) == (True, False)
    with session_scope(url) as session:
        assert session.get(Job, follower.id).follows == leader.id
        if ending == "cancelled while queued":
            jobs.request_cancel(session, leader.id)
        else:
            claim = jobs.claim(session, leader.id, "w")
            assert claim is not None
            if ending == "fails":
                assert jobs.fail(session, claim, "numerical failure")
            else:
                document = solver.solve_spec(FAST_SPEC)
                assert jobs.finish(session, claim, document) is JobState.succeeded
    with session_scope(url) as session:
        after = session.get(Job, follower.id)
        assert after.follows is None and session.get(Job, leader.id).solve_claim is None
        if ending == "succeeds":
            assert after.state == "succeeded" and after.result_reused
            assert after.result_id == session.get(Job, leader.id).result_id
        else:
            assert after.state == "queued" and after.enqueued_at is None
            session.execute(
                update(Job)
                .where(Job.id == follower.id)
                .values(created_at=utcnow() - timedelta(hours=1))
            )
            assert jobs.reap(session, scratch_settings) == [follower.id]
        # A new identical submission now claims the solve itself (or reuses the result).
        third, queued = jobs.submit(session, spec)
        assert third.follows is None and queued == (ending != "succeeds")
