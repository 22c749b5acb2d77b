"""Structured logs: JSON lines with the job id from the API (uvicorn included) and the worker."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from service.core import logs
from service.core.config import ROOT, Settings
from tests.service.conftest import FAST_SPEC, Worker, settings_env
from tests.service.test_cli import _free_port


def _entries(log: Path) -> list[dict[str, Any]]:
    """The JSON lines of a log (Python's warnings, printed by the interpreter, are not)."""
    return [json.loads(line) for line in log.read_text().splitlines() if line.startswith("{")]


def test_json_formatter_fields() -> None:
    record = logging.LogRecord(
        "service.worker.tasks", logging.WARNING, __file__, 1, "job %s: %s", ("abc", "late"), None
    )
    logs.JobIdFilter().filter(record)
    entry = json.loads(logs.JsonFormatter().format(record))
    assert entry["message"] == "job abc: late" and entry["level"] == "warning"
    assert entry["job_id"] == "-" and entry["logger"] == "service.worker.tasks"
    token = logs.job_id.set("job-1")
    try:
        record.job_id = None
        logs.JobIdFilter().filter(record)
    finally:
        logs.job_id.reset(token)
    assert json.loads(logs.JsonFormatter().format(record))["job_id"] == "job-1"

    access = logging.LogRecord(
        "uvicorn.access",
        logging.INFO,
        __file__,
        1,
        '%s - "%s %s HTTP/%s" %d',
        ("127.0.0.1:5000", "POST", "/v1/jobs", "1.1", 202),
        None,
    )
    entry = json.loads(logs.JsonFormatter().format(access))
    assert (entry["method"], entry["path"], entry["status"]) == ("POST", "/v1/jobs", 202)
    assert entry["message"] == '127.0.0.1:5000 - "POST /v1/jobs HTTP/1.1" 202'


@pytest.mark.slow
def test_api_and_worker_write_json_lines_with_the_job_id(
    scratch_settings: Settings, tmp_path: Path
) -> None:
    settings = scratch_settings.model_copy(update={"log_format": "json", "api_workers": 2})
    env = settings_env(settings)
    port = _free_port()
    api_log = tmp_path / "api.log"
    with api_log.open("wb") as out:
        api = subprocess.Popen(
            [sys.executable, "-m", "service", "serve", "--port", str(port)],
            cwd=ROOT,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    worker = None
    try:
        worker = Worker.start(env, tmp_path / "worker.log")
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as client:
            deadline = time.monotonic() + 60
            while True:
                try:
                    if client.get("/healthz").status_code == 200:
                        break
                except httpx.TransportError:
                    assert time.monotonic() < deadline and api.poll() is None, api_log.read_text()
                    time.sleep(0.2)
            while api_log.read_text().count("Started server process") < 2:  # both processes
                assert time.monotonic() < deadline, api_log.read_text()
                time.sleep(0.1)
            job_id = client.post("/v1/jobs", json={**FAST_SPEC, "label": "json logs"}).json()["id"]
            # Celery logs "succeeded" just after the job is stored: wait for that line too.
            worker_log = tmp_path / "worker.log"
            while (
                client.get(f"/v1/jobs/{job_id}").json()["state"] != "succeeded"
                or "celery.app.trace" not in worker_log.read_text()
            ):
                assert time.monotonic() < deadline, worker_log.read_text()[-3000:]
                time.sleep(0.1)
    finally:
        if worker is not None:
            worker.kill()
        os.killpg(api.pid, signal.SIGTERM)
        api.wait(timeout=30)

    api_entries = _entries(api_log)
    submitted = [e for e in api_entries if e["logger"] == "service.api.routes.jobs"]
    assert submitted and submitted[0]["job_id"] == job_id
    assert submitted[0]["message"].startswith(f"job {job_id} submitted: planar2 msd, queued")
    posts = [e for e in api_entries if e.get("path") == "/v1/jobs" and e["method"] == "POST"]
    assert [e["status"] for e in posts] == [202]
    started = {e["process"] for e in api_entries if e["message"].startswith("Started server")}
    assert len(started) == 2, "ARMOPT_API_WORKERS=2: two uvicorn processes"

    worker_entries = _entries(tmp_path / "worker.log")
    about_job = [e for e in worker_entries if e["job_id"] == job_id]
    assert any(e["message"].startswith(f"job {job_id}: attempt 1") for e in about_job)
    # Celery's own lines are JSON too; its line about the solve task names the job.
    assert any(
        e["logger"] == "celery.apps.worker" and e["message"].endswith(" ready.")
        for e in worker_entries
    )
    assert any(e["logger"] == "celery.app.trace" and "succeeded" in e["message"] for e in about_job)
    assert all(e["level"] in ("debug", "info", "warning", "error") for e in worker_entries)
