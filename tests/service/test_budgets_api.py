"""Budgets checked before any work is queued, through the API: expressions too complex to
derive are a 422 within milliseconds, and 40 of them at once leave the reads fast (the
precise figures: bench/budget_bench.py)."""

from __future__ import annotations

import asyncio
import copy
import statistics
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import pytest

from service.api import create_app
from service.core.db import session_scope
from service.core.tables import Job
from tests.heavy_expressions import ARM4_M6, sine_product
from tests.service.conftest import FAST_SPEC, Stack
from tests.service.live_server import serve

PROBLEM = "application/problem+json"


def heavy_specs() -> dict[str, dict[str, Any]]:
    """The issue's two expressions: a product of 100 sines on planar2 (1.6 KB) and the
    sixth hand derivatives on arm4."""
    planar = copy.deepcopy(FAST_SPEC)
    planar["cost"] = {"type": "expression", "lagrangian": sine_product(100), "m": 3}
    arm4 = {
        "model": {"type": "arm4"},
        "cost": {"type": "expression", "lagrangian": ARM4_M6, "m": 6},
        "duration": 1.0,
        "boundary": {
            "type": "discrete",
            "start": {"q": [0.1, 0.2, 0.3, 0.4]},
            "end": {"q": [0.5, 0.6, 0.7, 0.8]},
        },
    }
    return {"sine-product-100": planar, "arm4-m6": arm4}


@pytest.mark.parametrize("name", list(heavy_specs()))
def test_heavy_expressions_are_422_naming_the_field_within_2_s(stack: Stack, name: str) -> None:
    spec = {**heavy_specs()[name], "label": f"heavy {name}"}
    started = time.monotonic()
    response = stack.client.post("/v1/jobs", json=spec)
    seconds = time.monotonic() - started
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == PROBLEM
    fields = {e["field"]: e["message"] for e in response.json()["errors"]}
    assert "too complex" in fields["cost.lagrangian"], fields
    assert seconds < 2.0, seconds
    with session_scope(stack.settings.database_url) as session:
        assert session.query(Job).filter(Job.label == spec["label"]).count() == 0


def test_40_heavy_submissions_at_once_leave_the_job_list_fast(stack: Stack) -> None:
    """40 heavy submissions from 40 threads against a live server, while one client reads
    ``GET /v1/jobs``: each submission is a 422, and the reads' p95 stays under a generous
    bound: 1 s, or five times the p95 of the same reads without the burst, measured just
    before (the machine is shared; bench/budget_bench.py has the figures, interleaved)."""
    specs = list(heavy_specs().values())
    with serve(create_app(stack.settings)) as url, httpx.Client(base_url=url, timeout=30) as client:

        def read() -> float:
            started = time.monotonic()
            assert client.get("/v1/jobs", params={"limit": 20}).status_code == 200
            return time.monotonic() - started

        def submit(i: int) -> int:
            body = {**specs[i % 2], "label": f"burst {i}"}
            return client.post("/v1/jobs", json=body).status_code

        alone = [read() for _ in range(60)]
        reads: list[float] = []
        with ThreadPoolExecutor(40) as pool:
            pending = [pool.submit(submit, i) for i in range(40)]
            while not all(f.done() for f in pending) or len(reads) < 60:
                reads.append(read())
            statuses = [f.result() for f in pending]
    assert statuses == [422] * 40, statuses
    p95, peer = (statistics.quantiles(values, n=20)[-1] for values in (reads, alone))
    print(
        f"{stack.name}: GET /v1/jobs p95 {1000 * p95:.1f} ms during the burst, "
        f"{1000 * peer:.1f} ms alone"
    )
    assert p95 < max(1.0, 5 * peer), (reads, alone)


def test_a_full_validation_queue_is_503_with_retry_after(stack: Stack) -> None:
    """No validation thread free and no place in the queue: refused at once (never waiting
    on a thread), with Retry-After; the submission is not stored."""
    settings = stack.settings.model_copy(update={"validation_workers": 1, "validation_queue": 0})
    app = create_app(settings)
    release = threading.Event()
    holder = threading.Thread(  # holds the one validation thread until released
        target=asyncio.run, args=(app.state.validator.run(lambda: release.wait(10)),)
    )
    with serve(app) as url, httpx.Client(base_url=url, timeout=30) as client:
        holder.start()
        time.sleep(0.2)
        response = client.post("/v1/jobs", json={**FAST_SPEC, "label": "queue full"})
        release.set()
        holder.join(10)
    assert response.status_code == 503, response.text
    assert response.headers["content-type"] == PROBLEM
    assert response.headers["retry-after"] == str(settings.retry_after)
    assert response.json()["type"].endswith("validation-busy")
    with session_scope(stack.settings.database_url) as session:
        assert session.query(Job).filter(Job.label == "queue full").count() == 0


def test_a_job_cancelled_while_its_kernels_are_generated_ends_cancelled(stack: Stack) -> None:
    """A product of 40 sines passes the budgets (its kernels take 20-30 s to generate here);
    the job is cancelled while they are: the generation stops at its next check (each
    derivative of one entry, at most a few seconds) and the job ends cancelled, long before
    the generation would have ended."""
    spec = copy.deepcopy(FAST_SPEC)
    offset = int(time.time() * 1000) % 997 / 1e4  # new coefficients: nothing cached
    text = sine_product(40).replace("*q1+q2)", f"*q1+q2+{offset:.4f})")
    spec.update(
        label=f"kernels {offset}",
        fresh=True,
        cost={"type": "expression", "lagrangian": text, "m": 3},
    )
    job = stack.submit(spec)
    stack.wait(job["id"], ("running",), timeout=60)
    time.sleep(1.0)  # into the generation
    started = time.monotonic()
    cancel = stack.client.post(f"/v1/jobs/{job['id']}:cancel")
    assert cancel.status_code == 202, cancel.text
    done = stack.wait(job["id"], timeout=30)
    assert done["state"] == "cancelled", done
    assert time.monotonic() - started < 10.0, "stopped at a check, not at the end"
