"""The toy model and basis of tests/toys.py through the service: submitted, solved by a worker
that imports them (``ARMOPT_EXTENSIONS``), stored and found by POST /v1/search, with no line
of ``service`` naming them."""

from __future__ import annotations

import copy
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from fastapi.testclient import TestClient

from service.api import create_app
from service.core.config import ROOT
from service.core.db import migrate
from tests.service.conftest import Backend, Worker, make_settings, settings_env
from tests.solver.test_extending import SPEC


def _wait(client: TestClient, job_id: str, timeout: float = 300.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        job = client.get(f"/v1/jobs/{job_id}").json()
        if job["state"] in ("succeeded", "failed", "cancelled"):
            return job
        assert time.monotonic() < deadline, job
        time.sleep(0.2)


def test_toy_movements_are_solved_stored_and_found(
    scratch_backend: Backend, tmp_path: Path
) -> None:
    settings = make_settings(scratch_backend, tmp_path, extensions="tests.toys")
    migrate(settings.database_url)
    worker = Worker.start(settings_env(settings), tmp_path / "worker.log")
    other = copy.deepcopy(SPEC)
    other["boundary"]["end"]["hand"] = [0.05, 0.3]
    try:
        with TestClient(create_app(settings)) as client:
            catalog = client.get("/v1/catalog").json()
            assert "polar" in [m["type"] for m in catalog["models"]]
            assert "sine" in [b["type"] for b in catalog["bases"]]
            ids = []
            for spec in (SPEC, other):
                response = client.post("/v1/jobs", json=spec)
                assert response.status_code == 202, response.text
                ids.append(response.json()["id"])
            for job_id in ids:
                assert _wait(client, job_id)["state"] == "succeeded", worker.log.read_text()
            results = [client.get(f"/v1/jobs/{i}/result").json() for i in ids]
            assert [r["coefficients"]["signature"] for r in results] == ["sine/m1/N10/n2/v1"] * 2
            vectors = [np.ravel(r["features"]["joint"]["values"]) for r in results]
            answer = client.post("/v1/search", json={"job_id": ids[0], "k": 5})
            assert answer.status_code == 200, answer.text
            found = answer.json()
            assert found["space"] == "sine/m1/n2/v1"
            assert [hit["job_id"] for hit in found["items"]] == ids[1:]  # the query's own left out
            distance = found["items"][0]["distance"]
            np.testing.assert_allclose(
                distance, np.linalg.norm(vectors[0] - vectors[1]), rtol=1e-12
            )
            assert distance > 1e-2  # two distinct movements
            by_coefficients = client.post(
                "/v1/search", json={"coefficients": results[1]["coefficients"], "k": 1}
            ).json()
            assert [hit["job_id"] for hit in by_coefficients["items"]] == [ids[1]]
            assert by_coefficients["items"][0]["distance"] < 1e-12
    finally:
        worker.kill()


def test_an_extension_that_does_not_import_stops_the_start() -> None:
    """A wrong module name in ARMOPT_EXTENSIONS fails at start, naming the setting."""
    code = "from service.core.config import Settings; Settings().import_extensions()"
    env = {"ARMOPT_EXTENSIONS": "tests.toys, no_such_extension", "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=False
    )
    assert out.returncode != 0
    assert "ARMOPT_EXTENSIONS: cannot import 'no_such_extension'" in out.stderr
