"""Cancelling a running solve and killing a worker mid-solve, with real worker processes."""

from __future__ import annotations

import time

import pytest

from tests.service.conftest import MEDIUM_SPEC, SLOW_SPEC, Stack


def _wait_progress(stack: Stack, job_id: str, timeout: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = stack.client.get(f"/v1/jobs/{job_id}").json()
        if job["state"] == "running" and job["progress"]:
            return job
        assert job["state"] in ("queued", "running"), job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} shows no progress")


def test_cancel_queued_and_running_jobs(stack: Stack) -> None:
    running = stack.submit({**SLOW_SPEC, "label": "cancel running", "fresh": True})
    queued = stack.submit({**SLOW_SPEC, "label": "cancel queued", "fresh": True})
    job = _wait_progress(stack, running["id"])
    assert job["progress"]["stage"] in ("paramopt", "shooting")
    assert stack.client.get(f"/v1/jobs/{queued['id']}").json()["state"] == "queued"

    response = stack.client.post(f"/v1/jobs/{queued['id']}:cancel")
    assert response.status_code == 202
    assert response.json()["state"] == "cancelled"

    started = time.monotonic()
    response = stack.client.post(f"/v1/jobs/{running['id']}:cancel")
    assert response.status_code == 202
    assert response.json()["cancel_requested"] is True
    done = stack.wait(running["id"], timeout=30)
    assert done["state"] == "cancelled"
    assert time.monotonic() - started < 10, "a running solve stops at its next iteration check"
    assert stack.client.get(f"/v1/jobs/{running['id']}/result").status_code == 404

    # Cancelling again is harmless; the queued job's task, when delivered, finds nothing to do.
    assert stack.client.post(f"/v1/jobs/{queued['id']}:cancel").status_code == 202
    assert stack.client.get(f"/v1/jobs/{queued['id']}").json()["attempts"] == 0


@pytest.mark.slow
def test_worker_killed_mid_solve_is_rerun(stack: Stack) -> None:
    job = stack.submit({**MEDIUM_SPEC, "label": "killed", "fresh": True})
    _wait_progress(stack, job["id"])
    stack.workers[-1].kill()  # SIGKILL the worker and its pool: no shutdown, no ack, no goodbye
    assert stack.client.get(f"/v1/jobs/{job['id']}").json()["state"] == "running"

    stack.start_worker()
    done = stack.wait(job["id"], timeout=120)
    assert done["state"] == "succeeded", done
    assert done["attempts"] == 2
    assert done["result"]["success"]
